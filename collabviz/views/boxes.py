"""``scene/hands``, ``scene/objects``, ``scene/persons`` and ``scene/labels``: the
detected boxes, the same for every run, their short names placed so that none
covers another (Rerun would put every label under its box's centre)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pyarrow as pa
import rerun as rr

from pipeline.boxes import centres, half_sizes
from pipeline.detections import Detections

from ..video import frame_index
from .base import Content, View, layer
from .style import OBJECT_COLOUR, person_colour


def boxes_columns(boxes: np.ndarray, present: np.ndarray, labels: np.ndarray, colours: np.ndarray):
    """Boxes of all slots, frame by frame: ``boxes[f, slot]``, kept where ``present``."""
    f_idx, s_idx = np.nonzero(present)
    b = boxes[f_idx, s_idx]
    cols = rr.Boxes2D.columns(centers=centres(b), half_sizes=half_sizes(b),
                              labels=pa.array(labels[f_idx, s_idx], type=pa.string()),  # C, not a Python loop
                              colors=colours[s_idx])
    return cols.partition(present.sum(axis=1))


@dataclass(frozen=True)
class BoxLayer:
    """One kind of box in the scene: ``boxes[f, slot]`` where ``present``, a short
    name per (frame, slot) drawn beside the box and the full text for hover."""

    path: str
    boxes: np.ndarray
    present: np.ndarray
    short: np.ndarray      # [F, slots] object: "P1 RH", "spoon #2"
    full: np.ndarray       # [F, slots] object: "P1 RH 0.84", "spoon 0.56 #2"
    colours: np.ndarray    # [slots, 3] uint8


def box_layers(det: Detections) -> list[BoxLayer]:
    """The scene's boxes, hands first (their labels get the first places)."""
    F, out = det.num_frames, []
    if det.hands:
        tokens = np.array([f"P{h.person + 1} {h.side.letter}H" for h in det.hands], dtype=object)
        scores = np.char.mod("%.2f", np.nan_to_num(det.hand_score)).astype(object)
        short = np.tile(tokens, (F, 1))
        out.append(BoxLayer("scene/hands", det.hand_box, det.hand_present, short, short + " " + scores,
                            np.array([person_colour(h.person) for h in det.hands], dtype=np.uint8)))
    if det.tracks:
        probs = det.object_probs_filled
        top = probs.argmax(axis=2)
        names = np.array(det.labels, dtype=object)[top]
        p = np.char.mod("%.2f", np.take_along_axis(probs, top[..., None], axis=2)[..., 0]).astype(object)
        track = np.array([f" #{t}" for t in det.tracks], dtype=object)[None, :]
        out.append(BoxLayer("scene/objects", det.object_box, det.object_present, names + track,
                            names + " " + p + track,
                            np.tile(np.array(OBJECT_COLOUR, dtype=np.uint8), (len(det.tracks), 1))))
    if det.person_box is not None:
        names = np.array([f"P{pid + 1}" for pid in det.person_ids], dtype=object)
        scores = np.char.mod("%.2f", np.nan_to_num(det.person_score)).astype(object)
        short = np.tile(names, (F, 1))
        out.append(BoxLayer("scene/persons", det.person_box, ~np.isnan(det.person_score), short,
                            short + " " + scores,
                            np.array([person_colour(pid) for pid in det.person_ids], dtype=np.uint8)))
    return out


def log_detections(rec: rr.RecordingStream, det: Detections) -> None:
    """The boxes, their labels off (Rerun puts every label under its box's centre, where
    a hand's and its tool's pile up); the full text stays on the box for hover and
    selection, and ``scene/labels`` draws the short names where ``place_labels`` put them."""
    F = det.num_frames
    layers = box_layers(det)
    for kind in layers:
        rec.send_columns(kind.path, indexes=frame_index(F),
                         columns=boxes_columns(kind.boxes, kind.present, kind.full, kind.colours))
        rec.log(kind.path, rr.Boxes2D.from_fields(show_labels=False), static=True)
    if det.person_box is not None:
        rec.log("scene/persons", rr.Boxes2D.from_fields(radii=0.5, draw_order=5.0, show_labels=False), static=True)
    if layers:
        log_box_labels(rec, det, layers)


# --- box labels: placed so that none covers another ------------------------------

#: How Rerun 0.41 draws a label (re_view_spatial ui.rs): a single-line galley, its top
#: 5 px below the anchor, centred, on a background 6 px wider each side and 4 px taller.
LABEL_CHAR_PX = 7.0      # an upper bound of the viewer's label font (12 px Inter) per character
LABEL_LINE_PX = 16.0
LABEL_PAD_PX = (6.0, 4.0)
LABEL_OFFSET_PX = 5.0
#: The scene view's size in the 1280 x 800 window (pixels): labels keep apart from this size up
LABEL_VIEW_PX = (470.0, 264.0)
LABEL_GAP_PX = 2.0


def label_scale(width: float, height: float) -> float:
    """Screen pixels per video pixel in the smallest scene view the layout is made for."""
    return min(LABEL_VIEW_PX[0] / width, LABEL_VIEW_PX[1] / height)


def label_rects(anchors: np.ndarray, chars: np.ndarray, scale: float) -> np.ndarray:
    """``[..., 4]`` (x0, y0, x1, y1) in video pixels of labels of ``chars`` characters
    anchored at ``anchors`` ``[..., 2]``, as the viewer draws them at ``scale``."""
    half = (chars * LABEL_CHAR_PX / 2 + LABEL_PAD_PX[0]) / scale
    top = (LABEL_OFFSET_PX - LABEL_PAD_PX[1]) / scale
    bottom = (LABEL_OFFSET_PX + LABEL_LINE_PX + LABEL_PAD_PX[1]) / scale
    x, y = anchors[..., 0], anchors[..., 1]
    return np.stack([x - half, y + top, x + half, y + bottom], axis=-1)


def _overlaps(a: np.ndarray, b: np.ndarray, gap: float) -> np.ndarray:
    return ((a[..., 0] < b[..., 2] + gap) & (b[..., 0] < a[..., 2] + gap)
            & (a[..., 1] < b[..., 3] + gap) & (b[..., 1] < a[..., 3] + gap))


def place_labels(boxes: np.ndarray, present: np.ndarray, chars: np.ndarray, width: float, height: float,
                 scale: float) -> np.ndarray:
    """``[F, n, 2]`` label anchors for ``n`` boxes ``[F, n, 4]`` (NaN where absent): each
    label, in order, takes the first place that keeps it clear of the labels placed before
    it in its frame and inside the picture: under its box, above it, inside its top, beside
    it, then further down or up a line at a time. All frames at once (numpy), a label at a time."""
    F, n = present.shape
    anchors = np.full((F, n, 2), np.nan)
    placed = np.full((F, n, 4), np.nan)
    line = (LABEL_OFFSET_PX + LABEL_LINE_PX + LABEL_PAD_PX[1] + LABEL_GAP_PX) / scale
    gap = LABEL_GAP_PX / scale
    for i in range(n):
        b = boxes[:, i]
        cx, cy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2 - line / 2
        half = (chars[:, i] * LABEL_CHAR_PX / 2 + LABEL_PAD_PX[0] + LABEL_GAP_PX) / scale
        below, above = b[:, 3], b[:, 1] - line
        places = [(cx, below), (cx, above), (cx, b[:, 1]), (b[:, 2] + half, cy), (b[:, 0] - half, cy)]
        places += [(cx, y) for k in range(1, 8) for y in (below + k * line, above - k * line)]
        chosen = np.full(F, np.nan)
        for x, y in places:
            rect = label_rects(np.stack([x, y], axis=1), chars[:, i], scale)
            inside = (rect[:, 1] >= 0) & (rect[:, 3] <= height)
            # stay in the picture sideways by sliding, not by skipping the place
            shift = np.clip(-rect[:, 0], 0, None) - np.clip(rect[:, 2] - width, 0, None)
            rect = rect + np.stack([shift, np.zeros(F), shift, np.zeros(F)], axis=1)
            free = inside & ~_overlaps(rect[:, None], placed[:, :i], gap).any(axis=1)
            take = free & np.isnan(chosen) & present[:, i]
            chosen = np.where(take, y, chosen)
            anchors[take, i] = np.stack([x + shift, y], axis=1)[take]
            placed[take, i] = rect[take]
        crowded = present[:, i] & np.isnan(chosen)     # no free place: under its box, as Rerun would
        anchors[crowded, i] = np.stack([cx, below], axis=1)[crowded]
        placed[crowded, i] = label_rects(anchors[crowded, i], chars[crowded, i], scale)
    return anchors


def box_label_texts(layers: Sequence[BoxLayer]) -> tuple[np.ndarray, np.ndarray]:
    """``[F, n]`` label texts of every box layer side by side, and their first lines'
    lengths (the viewer shows the first line, with "…" when there are more)."""
    texts = np.concatenate([layer.short + "\n" + layer.full for layer in layers], axis=1)
    chars = np.concatenate([np.vectorize(len, otypes=[float])(layer.short) + 1 for layer in layers], axis=1)
    return texts, chars


def log_box_labels(rec: rr.RecordingStream, det: Detections, layers: Sequence[BoxLayer]) -> None:
    """``scene/labels``: each box's short name at its placed anchor (an invisible point);
    the hover shows the full text (its second line)."""
    boxes = np.concatenate([layer.boxes for layer in layers], axis=1)
    present = np.concatenate([layer.present for layer in layers], axis=1)
    colours = np.concatenate([layer.colours for layer in layers], axis=0)
    texts, chars = box_label_texts(layers)
    w, h = det.clip.width, det.clip.height
    anchors = place_labels(np.where(present[..., None], boxes, np.nan), present, chars, w, h, label_scale(w, h))
    f_idx, s_idx = np.nonzero(present)
    cols = rr.Points2D.columns(positions=anchors[f_idx, s_idx],
                               labels=pa.array(texts[f_idx, s_idx], type=pa.string()), colors=colours[s_idx])
    rec.send_columns("scene/labels", indexes=frame_index(det.num_frames), columns=cols.partition(present.sum(axis=1)))
    rec.log("scene/labels", rr.Points2D.from_fields(radii=0.0, show_labels=True, draw_order=40.0), static=True)




def _layers(content: Content):
    return [layer("boxes", None, lambda rec, det, root: log_detections(rec, det), content.result.detections)]


# no blueprint item: the scene view shows everything under scene/
VIEW = View("boxes", _layers, live="clip")
