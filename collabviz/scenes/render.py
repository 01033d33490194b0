"""Draw a scene: simple but legible graphics, encoded as H.264 MP4.

H.264 because Rerun's ``AssetVideo`` plays nothing else; and without B-frames
(decode order = display order), so the web viewer shows the file as it is:
``collabviz/video.py`` re-encodes any video with B-frames on its first recording.

The same scene gives the same bytes on any machine with the same PyAV: nothing on
the way from the drawing to the file takes a CPU-dependent path. OpenCV draws in
plain C; RGB becomes YUV 4:2:0 here, in integer arithmetic (libswscale picks SIMD
code by CPU, and its rounding differs between them); libx264 runs one thread at a
constant quantiser, without B-frames, scene-cut detection or macroblock-tree rate
control (float work whose SIMD versions differ between CPUs); and the muxer leaves
out its version string (bitexact). Before, clip (j) made elsewhere differed from
the same code's output here by 20 bytes, in one group of pictures (frames 30-59):
a decision flipped by such a CPU-dependent path.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from .model import FPS, HEIGHT, TABLE_TOP, WIDTH, HandTrack, Person, Scene, Thing

WALL, TABLE, TABLE_EDGE, SKIN, INK = (232, 226, 214), (168, 128, 92), (120, 88, 60), (236, 196, 164), (40, 40, 40)


def render_frame(scene: Scene, f: int) -> np.ndarray:
    img = np.empty((HEIGHT, WIDTH, 3), np.uint8)
    img[:] = WALL
    cv2.rectangle(img, (0, HEIGHT - 70), (WIDTH, HEIGHT), (200, 192, 178), -1)
    people = {p.index: p for p in scene.people}
    for person in scene.people:
        _body(img, person)
    cv2.rectangle(img, (20, TABLE_TOP), (WIDTH - 20, HEIGHT - 20), TABLE, -1)
    cv2.rectangle(img, (20, TABLE_TOP), (WIDTH - 20, HEIGHT - 20), TABLE_EDGE, 2)
    for hand in scene.hands:
        if hand.behind:
            _arm(img, people[hand.person], hand, f)
    for thing in scene.things:
        _thing(img, thing, f)
    for hand in scene.hands:
        if not hand.behind:
            _arm(img, people[hand.person], hand, f)
    for i, line in enumerate(_wrap(f"({scene.key}) {scene.caption}", 80)):
        cv2.putText(img, line, (10, 18 + 16 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.42, INK, 1, cv2.LINE_AA)
    cv2.putText(img, f"frame {f}", (WIDTH - 90, HEIGHT - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                INK, 1, cv2.LINE_AA)
    return img


def _wrap(text: str, width: int) -> list[str]:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + [line]


def _pt(p) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def _body(img, person: Person) -> None:
    s = person.scale
    hx, hy = person.head
    top = TABLE_TOP - 110 * s
    cv2.rectangle(img, _pt((person.x - 42 * s, top)), _pt((person.x + 42 * s, TABLE_TOP + 5)),
                  person.colour, -1)
    cv2.circle(img, _pt((hx, hy)), int(28 * s), SKIN, -1)
    cv2.circle(img, _pt((hx, hy)), int(28 * s), INK, 1, cv2.LINE_AA)
    for i, text in enumerate((f"P{person.index + 1}", person.name)):
        (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
        cv2.putText(img, text, _pt((person.x - tw / 2, top + 20 + 17 * i)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)


def _arm(img, person: Person, hand: HandTrack, f: int) -> None:
    sx, sy = person.shoulder(hand.side)
    hx, hy = hand.at(f)
    outward = -1 if hand.side == "right" else 1
    ex, ey = (sx + hx) / 2 + 18 * outward * person.scale, (sy + hy) / 2 + 12
    width = max(6, int(12 * person.scale))
    cv2.line(img, _pt((sx, sy)), _pt((ex, ey)), person.colour, width, cv2.LINE_AA)
    cv2.line(img, _pt((ex, ey)), _pt((hx, hy)), SKIN, width - 2, cv2.LINE_AA)
    r = int(11 * person.scale)
    cv2.circle(img, _pt((hx, hy)), r, SKIN, -1, cv2.LINE_AA)
    cv2.circle(img, _pt((hx, hy)), r, INK, 1, cv2.LINE_AA)
    cv2.putText(img, "L" if hand.side == "left" else "R", _pt((hx - 4, hy + 4)),
                cv2.FONT_HERSHEY_SIMPLEX, 0.35, INK, 1, cv2.LINE_AA)


def _thing(img, thing: Thing, f: int) -> None:
    (cx, cy), (w, h) = thing.at(f), thing.size
    angle = thing.tilt(f)
    c = thing.colour
    if thing.shape == "ellipse":
        cv2.ellipse(img, _pt((cx, cy)), _pt((w / 2, h / 2)), angle, 0, 360, c, -1, cv2.LINE_AA)
        cv2.ellipse(img, _pt((cx, cy)), _pt((w / 2, h / 2)), angle, 0, 360, INK, 1, cv2.LINE_AA)
    elif thing.shape == "pot":
        cv2.rectangle(img, _pt((cx - w / 2 + 6, cy - h / 2)), _pt((cx + w / 2 - 6, cy + h / 2)), c, -1)
        cv2.rectangle(img, _pt((cx - w / 2, cy - h / 2 + 8)), _pt((cx + w / 2, cy - h / 2 + 14)), c, -1)
        cv2.ellipse(img, _pt((cx, cy - h / 2)), _pt((w / 2 - 6, 6)), 0, 0, 360, (90, 90, 100), -1)
    elif thing.shape == "bowl":
        _rotated(img, (cx, cy), (w, h), angle, c, half=True)
    else:  # utensil, bottle, rect: a (possibly tilted) rectangle
        _rotated(img, (cx, cy), (w, h), angle, c)
    if thing.shape == "utensil":  # beside the handle, clear of what it touches
        at = (cx + w / 2 + 3, cy - h / 2 + 22)
    else:
        at = (cx - 4 * len(thing.label), cy + h / 2 + 12)
    cv2.putText(img, thing.label, _pt(at), cv2.FONT_HERSHEY_SIMPLEX, 0.38, INK, 1, cv2.LINE_AA)


def _rotated(img, centre, size, angle, colour, half=False) -> None:
    (cx, cy), (w, h) = centre, size
    a = math.radians(angle)
    if half:
        pts = [(w / 2 * math.cos(t), h / 2 * math.sin(t) * 2 - h / 2)
               for t in np.linspace(0, math.pi, 16)]
    else:
        pts = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    rot = [(cx + x * math.cos(a) - y * math.sin(a), cy + x * math.sin(a) + y * math.cos(a)) for x, y in pts]
    poly = np.array([_pt(p) for p in rot], np.int32)
    cv2.fillPoly(img, [poly], colour, cv2.LINE_AA)
    cv2.polylines(img, [poly], True, INK, 1, cv2.LINE_AA)


def rgb_to_yuv420p(frame: np.ndarray) -> np.ndarray:
    """An RGB frame as planar YUV 4:2:0 (BT.601, limited range: what players assume for
    untagged SD video), in PyAV's layout: Y rows, then U, then V, ``(H * 3 // 2, W)``.
    Integer arithmetic only, so the result is the same on every machine; chroma is the
    rounded mean of each 2×2 block."""
    h, w = frame.shape[:2]
    rgb = frame.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    y = ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16
    blocks = rgb.reshape(h // 2, 2, w // 2, 2, 3).sum(axis=(1, 3))  # 4 × the block's mean
    r, g, b = blocks[..., 0], blocks[..., 1], blocks[..., 2]
    u = ((-38 * r - 74 * g + 112 * b + 512) >> 10) + 128
    v = ((112 * r - 94 * g - 18 * b + 512) >> 10) + 128
    return np.concatenate([y.ravel(), u.ravel(), v.ravel()]).astype(np.uint8).reshape(h * 3 // 2, w)


#: libx264 settings that make the same frames the same bytes on any CPU (module docstring)
X264_PARAMS = "bframes=0:scenecut=0:mbtree=0"


def encode_h264(frames, path: Path, fps: float = FPS) -> None:
    """Write RGB frames as H.264 MP4 (yuv420p, no B-frames, a keyframe every second),
    deterministically (see the module docstring)."""
    import av
    container = av.open(str(path), "w", format="mp4", options={"fflags": "+bitexact"})
    try:
        stream = container.add_stream("libx264", rate=int(fps))
        stream.width, stream.height, stream.pix_fmt = WIDTH, HEIGHT, "yuv420p"
        stream.options = {"qp": "26", "preset": "medium", "threads": "1", "g": str(int(fps)),
                          "x264-params": X264_PARAMS}
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb_to_yuv420p(frame), format="yuv420p")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()
