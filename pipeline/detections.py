"""The ``collabviz.detections`` v1 format: load, validate, hold as dense arrays.

Every later stage is vectorised over frames, so the loader turns the
frame-by-frame JSON into arrays indexed ``[frame, slot]`` once: one slot per
(person, side) hand and one per object track, NaN where a slot is absent in a
frame (a missing frame is simply a frame where every slot is absent).

Validation collects *every* problem, each naming the file, frame and field,
so a person fixing a hand-written file sees the whole list at once.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .types import GRASP_TYPES, Hand, Side

FORMAT = "collabviz.detections"
VERSION = 1
PROB_SUM_TOLERANCE = 0.01


class DetectionsError(ValueError):
    """Raised with one human-readable line per problem found in a file."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


@dataclass(frozen=True)
class Clip:
    name: str
    fps: float
    width: int
    height: int
    num_frames: int
    video: str | None = None

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)


@dataclass(frozen=True, eq=False)
class Detections:
    """All detections of one clip as arrays; absent entries are NaN.

    ``hand_box[f, h]`` is hand slot ``hands[h]`` in frame ``f``;
    ``object_box[f, t]`` is track ``tracks[t]``. ``object_probs[f, t]`` is the
    belief over ``labels``. ``hand_grasp`` is None unless some hand carries a
    grasp distribution over ``GRASP_TYPES``.
    """

    clip: Clip
    labels: tuple[str, ...]
    hands: tuple[Hand, ...]
    tracks: tuple[int, ...]
    hand_box: np.ndarray
    hand_score: np.ndarray
    object_box: np.ndarray
    object_score: np.ndarray
    object_probs: np.ndarray
    hand_grasp: np.ndarray | None = None
    listed_frames: np.ndarray | None = None
    source: str = "<memory>"
    #: optional person boxes (``frames[].persons``, as ``collabviz detect`` writes them)
    person_ids: tuple[int, ...] = ()
    person_box: np.ndarray | None = None
    person_score: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return self.clip.num_frames

    @property
    def persons(self) -> tuple[int, ...]:
        return tuple(sorted({h.person for h in self.hands}))

    @property
    def hand_present(self) -> np.ndarray:
        return ~np.isnan(self.hand_score)

    @property
    def object_present(self) -> np.ndarray:
        return ~np.isnan(self.object_score)

    @cached_property
    def object_probs_filled(self) -> np.ndarray:
        """``object_probs`` with absent entries as 0 (computed once per clip)."""
        return np.nan_to_num(self.object_probs, nan=0.0)

    def to_dict(self) -> dict[str, Any]:
        """The v1 JSON document; frames with no detections are left out."""
        clip = {"name": self.clip.name, "fps": self.clip.fps, "width": self.clip.width,
                "height": self.clip.height, "num_frames": self.clip.num_frames}
        if self.clip.video is not None:
            clip["video"] = self.clip.video
        hp, op = self.hand_present, self.object_present
        frames = []
        for f in range(self.num_frames):
            hands = []
            for h in np.flatnonzero(hp[f]):
                hand = self.hands[h]
                entry = {"person": hand.person, "side": hand.side.value,
                         "box": [round(float(v), 3) for v in self.hand_box[f, h]],
                         "score": round(float(self.hand_score[f, h]), 4)}
                if self.hand_grasp is not None and not np.isnan(self.hand_grasp[f, h, 0]):
                    entry["grasp"] = {g: round(float(p), 5)
                                      for g, p in zip(GRASP_TYPES, self.hand_grasp[f, h])}
                hands.append(entry)
            objects = [{"track": int(self.tracks[t]),
                        "box": [round(float(v), 3) for v in self.object_box[f, t]],
                        "score": round(float(self.object_score[f, t]), 4),
                        "probs": [round(float(p), 6) for p in self.object_probs[f, t]]}
                       for t in np.flatnonzero(op[f])]
            entry = {"index": f, "hands": hands, "objects": objects}
            if self.person_box is not None:
                entry["persons"] = [{"id": pid, "box": [round(float(v), 3) for v in self.person_box[f, p]],
                                     "score": round(float(self.person_score[f, p]), 4)}
                                    for p, pid in enumerate(self.person_ids)
                                    if not np.isnan(self.person_score[f, p])]
            if hands or objects or entry.get("persons"):
                frames.append(entry)
        return document(clip, list(self.labels), frames)


def document(clip: dict[str, Any], labels: list[str], frames: list[dict[str, Any]],
             **extra: Any) -> dict[str, Any]:
    """A v1 document: the one place its header is written, for every writer."""
    return {"format": FORMAT, "version": VERSION, "clip": clip, "labels": list(labels),
            "frames": frames, **extra}


def load_detections(path: str | Path) -> Detections:
    """Read and validate a detections file; raises DetectionsError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DetectionsError([f"{path}: cannot read: {exc.strerror or exc}"]) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DetectionsError(
            [f"{path}: not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"]) from None
    return parse_detections(doc, source=str(path))


def parse_detections(doc: Any, source: str = "<memory>") -> Detections:
    """Validate a decoded v1 document and build the dense arrays."""
    v = _Validator(source)
    if not isinstance(doc, dict):
        v.fail("top level", "expected a JSON object")
        v.raise_if_any()
    if doc.get("format") != FORMAT:
        v.fail("format", f"expected {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        v.fail("version", f"expected {VERSION}, got {doc.get('version')!r}")
    clip = _parse_clip(v, doc.get("clip"))
    labels = _parse_labels(v, doc.get("labels"))
    frames = doc.get("frames")
    if not isinstance(frames, list):
        v.fail("frames", "expected a list of frames")
    v.raise_if_any()

    hand_rows: list[tuple[int, Hand, list[float], float, list[float] | None]] = []
    object_rows: list[tuple[int, int, list[float], float, list[float]]] = []
    person_rows: list[tuple[int, int, list[float], float]] = []
    seen_frames: set[int] = set()
    for i, frame in enumerate(frames):
        where = f"frames[{i}]"
        if not isinstance(frame, dict):
            v.fail(where, "expected an object")
            continue
        index = frame.get("index")
        if not _is_int(index):
            v.fail(f"{where}.index", f"expected an integer, got {index!r}")
            continue
        where = f"frame {index}"
        if not 0 <= index < clip.num_frames:
            v.fail(f"{where}: index", f"out of range 0..{clip.num_frames - 1}")
            continue
        if index in seen_frames:
            v.fail(f"{where}: index", "frame listed twice")
            continue
        seen_frames.add(index)
        _parse_hands(v, where, index, frame.get("hands", []), hand_rows)
        _parse_objects(v, where, index, frame.get("objects", []), len(labels), object_rows)
        if "persons" in frame:
            _parse_persons(v, where, index, frame["persons"], person_rows)
    v.raise_if_any()
    det = _to_arrays(clip, labels, hand_rows, object_rows, sorted(seen_frames), source)
    return _with_persons(det, person_rows) if person_rows else det


class _Validator:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def fail(self, field: str, message: str) -> None:
        self.problems.append(f"{self.source}: {field}: {message}")

    def raise_if_any(self) -> None:
        if self.problems:
            raise DetectionsError(self.problems)


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _parse_clip(v: _Validator, clip: Any) -> Clip:
    if not isinstance(clip, dict):
        v.fail("clip", "expected an object with name, fps, width, height, num_frames")
        v.raise_if_any()
    name = clip.get("name")
    if not isinstance(name, str):
        v.fail("clip.name", f"expected a string, got {name!r}")
    fps = clip.get("fps")
    if not _is_number(fps) or fps <= 0:
        v.fail("clip.fps", f"expected a positive number, got {fps!r}")
    for key in ("width", "height", "num_frames"):
        value = clip.get(key)
        if not _is_int(value) or value <= 0:
            v.fail(f"clip.{key}", f"expected a positive integer, got {value!r}")
    video = clip.get("video")
    if video is not None and not isinstance(video, str):
        v.fail("clip.video", f"expected a relative path string, got {video!r}")
    v.raise_if_any()
    return Clip(name, float(fps), clip["width"], clip["height"], clip["num_frames"], video)


def _parse_labels(v: _Validator, labels: Any) -> tuple[str, ...]:
    if not isinstance(labels, list) or not labels or not all(isinstance(x, str) for x in labels):
        v.fail("labels", "expected a non-empty list of label strings")
        return ()
    dupes = sorted({x for x in labels if labels.count(x) > 1})
    if dupes:
        v.fail("labels", f"duplicate labels {dupes}")
    return tuple(labels)


def _check_box(v: _Validator, field: str, box: Any) -> bool:
    if not isinstance(box, list) or len(box) != 4:
        v.fail(field, f"expected [x1, y1, x2, y2], got {box!r}")
        return False
    if not all(_is_number(c) for c in box):
        v.fail(field, f"coordinates must be finite numbers, got {box!r}")
        return False
    if box[2] < box[0] or box[3] < box[1]:
        v.fail(field, f"inverted box {box!r} (needs x1 <= x2 and y1 <= y2)")
        return False
    return True


def _check_score(v: _Validator, field: str, score: Any) -> bool:
    if not _is_number(score) or score < 0:
        v.fail(field, f"expected a non-negative number, got {score!r}")
        return False
    return True


def _check_distribution(v: _Validator, field: str, probs: Any, length: int) -> bool:
    if not isinstance(probs, list) or len(probs) != length:
        got = len(probs) if isinstance(probs, list) else type(probs).__name__
        v.fail(field, f"expected {length} probabilities (one per label), got {got}")
        return False
    if not all(_is_number(p) and p >= 0 for p in probs):
        v.fail(field, "probabilities must be finite and non-negative")
        return False
    total = math.fsum(probs)
    if abs(total - 1.0) > PROB_SUM_TOLERANCE:
        v.fail(field, f"probabilities sum to {total:.4f}, expected 1")
        return False
    return True


def _entries(v: _Validator, where: str, name: str, items: Any):
    """(field name, entry) for each object in a frame's list ``name``; the rest reported."""
    if not isinstance(items, list):
        v.fail(f"{where}: {name}", "expected a list")
        return
    for j, item in enumerate(items):
        field = f"{where}: {name}[{j}]"
        if isinstance(item, dict):
            yield field, item
        else:
            v.fail(field, "expected an object")


def _parse_hands(v, where, index, hands, rows) -> None:
    seen: set[Hand] = set()
    for field, hand in _entries(v, where, "hands", hands):
        person, side = hand.get("person"), hand.get("side")
        ok = True
        if not _is_int(person) or person < 0:
            v.fail(f"{field}.person", f"expected a non-negative integer, got {person!r}")
            ok = False
        if side not in ("left", "right"):
            v.fail(f"{field}.side", f"unknown side {side!r} (expected 'left' or 'right')")
            ok = False
        ok &= _check_box(v, f"{field}.box", hand.get("box"))
        ok &= _check_score(v, f"{field}.score", hand.get("score"))
        grasp = hand.get("grasp")
        grasp_vec = None
        if grasp is not None:
            if not isinstance(grasp, dict) or not set(grasp) <= set(GRASP_TYPES):
                v.fail(f"{field}.grasp", f"expected a mapping over {list(GRASP_TYPES)}")
                ok = False
            else:
                grasp_vec = [grasp.get(g, 0.0) for g in GRASP_TYPES]
                ok &= _check_distribution(v, f"{field}.grasp", grasp_vec, len(GRASP_TYPES))
        if not ok:
            continue
        key = Hand(person, Side(side))
        if key in seen:
            v.fail(field, f"duplicate hand person={person} side={side!r} in one frame")
            continue
        seen.add(key)
        rows.append((index, key, hand["box"], hand["score"], grasp_vec))


def _parse_objects(v, where, index, objects, num_labels, rows) -> None:
    seen: set[int] = set()
    for field, obj in _entries(v, where, "objects", objects):
        track = obj.get("track")
        ok = True
        if not _is_int(track):
            v.fail(f"{field}.track", f"expected an integer track id, got {track!r}")
            ok = False
        ok &= _check_box(v, f"{field}.box", obj.get("box"))
        ok &= _check_score(v, f"{field}.score", obj.get("score"))
        ok &= _check_distribution(v, f"{field}.probs", obj.get("probs"), num_labels)
        if not ok:
            continue
        if track in seen:
            v.fail(f"{field}.track", f"track {track} appears twice in one frame")
            continue
        seen.add(track)
        rows.append((index, track, obj["box"], obj["score"], obj["probs"]))


def _parse_persons(v, where, index, persons, rows) -> None:
    seen: set[int] = set()
    for field, person in _entries(v, where, "persons", persons):
        pid = person.get("id")
        ok = _is_int(pid) and pid >= 0
        if not ok:
            v.fail(f"{field}.id", f"expected a non-negative integer, got {pid!r}")
        ok &= _check_box(v, f"{field}.box", person.get("box"))
        ok &= _check_score(v, f"{field}.score", person.get("score"))
        if ok and pid in seen:
            v.fail(f"{field}.id", f"person {pid} appears twice in one frame")
            continue
        if ok:
            seen.add(pid)
            rows.append((index, pid, person["box"], person["score"]))


def _with_persons(det: Detections, rows) -> Detections:
    import dataclasses
    ids = tuple(sorted({r[1] for r in rows}))
    slot = {pid: i for i, pid in enumerate(ids)}
    box = np.full((det.num_frames, len(ids), 4), np.nan)
    score = np.full((det.num_frames, len(ids)), np.nan)
    for f, pid, b, sc in rows:
        box[f, slot[pid]] = b
        score[f, slot[pid]] = sc
    return dataclasses.replace(det, person_ids=ids, person_box=box, person_score=score)


def _to_arrays(clip, labels, hand_rows, object_rows, listed, source) -> Detections:
    hands = tuple(sorted({r[1] for r in hand_rows}, key=Hand.sort_key))
    tracks = tuple(sorted({r[1] for r in object_rows}))
    hand_slot = {h: i for i, h in enumerate(hands)}
    track_slot = {t: i for i, t in enumerate(tracks)}
    F, H, T, L = clip.num_frames, len(hands), len(tracks), len(labels)
    hand_box = np.full((F, H, 4), np.nan)
    hand_score = np.full((F, H), np.nan)
    any_grasp = any(r[4] is not None for r in hand_rows)
    hand_grasp = np.full((F, H, len(GRASP_TYPES)), np.nan) if any_grasp else None
    for f, hand, box, score, grasp in hand_rows:
        h = hand_slot[hand]
        hand_box[f, h] = box
        hand_score[f, h] = score
        if grasp is not None:
            hand_grasp[f, h] = grasp
    object_box = np.full((F, T, 4), np.nan)
    object_score = np.full((F, T), np.nan)
    object_probs = np.full((F, T, L), np.nan)
    if object_rows:
        fs = np.fromiter((r[0] for r in object_rows), int, len(object_rows))
        ts = np.fromiter((track_slot[r[1]] for r in object_rows), int, len(object_rows))
        object_box[fs, ts] = np.array([r[2] for r in object_rows], dtype=float)
        object_score[fs, ts] = [r[3] for r in object_rows]
        object_probs[fs, ts] = np.array([r[4] for r in object_rows], dtype=float)
    return Detections(clip, labels, hands, tracks, hand_box, hand_score, object_box,
                      object_score, object_probs, hand_grasp,
                      np.array(listed, dtype=int), source)
