"""The ``collabviz.detections`` v1 format: load, validate, hold as dense arrays.

Every later stage is vectorised over frames, so the loader turns the
frame-by-frame JSON into arrays indexed ``[frame, slot]`` once: one slot per
(person, side) hand and one per object track, NaN where a slot is absent in a
frame (a missing frame is simply a frame where every slot is absent).

Validation collects *every* problem, each naming the file, frame and field,
so a person fixing a hand-written file sees the whole list at once.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from . import bulk
from .boxes import centres
from .inputfile import InputFileError, decode_json, read_bytes
from .types import ACTIONS, CONTACT_STATES, GRASP_TYPES, HAND_KEYPOINTS, HAND_OWNER_RULES, Hand, Side

FORMAT = "collabviz.detections"
VERSION = 1
PROB_SUM_TOLERANCE = 0.01

# Limits: a small file must not be able to claim more than this machine can hold.
#: The dense arrays ([frame, slot]) and the run's per-frame intermediates, estimated.
MAX_ARRAY_BYTES = 2 << 30
#: Box coordinates (pixels): far beyond any frame, and squares stay exact in float64.
MAX_COORDINATE = 1e9
#: Frame width and height (pixels).
MAX_SIDE = 1_000_000
#: Hand slots (person, side) in one clip: Alg. 2 visits every pair of persons.
MAX_HANDS = 512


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
    grasp distribution over ``GRASP_TYPES``; ``hand_contact`` is None unless
    some hand carries a detector's contact state (``hands[].contact``), else
    ``[frame, hand]`` indices into ``CONTACT_STATES``, NaN where a hand has none.
    ``hand_keypoints`` (``[frame, hand, 21, 2]`` pixels) is None unless some hand
    carries a hand detector's landmarks; ``hand_assigned`` (``[frame, hand]``
    indices into ``HAND_OWNER_RULES``, NaN: not said) is None unless some hand
    says which rule gave it its person and side.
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
    #: a hand-object detector's contact state per hand (``frames[].hands[].contact``)
    hand_contact: np.ndarray | None = None
    #: a hand detector's 21 landmarks per hand (``frames[].hands[].keypoints``)
    hand_keypoints: np.ndarray | None = None
    #: which rule gave a detected hand its person and side (``frames[].hands[].assigned``)
    hand_assigned: np.ndarray | None = None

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
    def hand_centre(self) -> np.ndarray:
        """``[frame, hand, 2]`` box centres (computed once per clip: every link drawn starts here)."""
        return centres(self.hand_box)

    @cached_property
    def object_centre(self) -> np.ndarray:
        """``[frame, track, 2]`` box centres."""
        return centres(self.object_box)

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
                if self.hand_contact is not None and not np.isnan(self.hand_contact[f, h]):
                    entry["contact"] = CONTACT_STATES[int(self.hand_contact[f, h])]
                if self.hand_keypoints is not None and not np.isnan(self.hand_keypoints[f, h, 0, 0]):
                    entry["keypoints"] = [round(float(v), 3) for v in self.hand_keypoints[f, h].reshape(-1)]
                if self.hand_assigned is not None and not np.isnan(self.hand_assigned[f, h]):
                    entry["assigned"] = HAND_OWNER_RULES[int(self.hand_assigned[f, h])]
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
    try:
        data = read_bytes(path)
    except InputFileError as exc:
        raise DetectionsError([str(exc)]) from None
    return detections_from_bytes(data, path)


def detections_from_bytes(data: bytes, path: str | Path) -> Detections:
    """Validate a detections file's bytes (read once by the caller).

    A well-formed file is read by Arrow's JSON reader and checked in bulk
    (``bulk.py``: 18,000 frames in about a second, where decoding to Python
    objects and checking value by value took five); anything unusual is
    decoded and checked value by value, which names every problem."""
    path = Path(path)
    try:
        fast = bulk.read_json(data)
        if fast is not None:
            header, frames = fast
            det = _bulk_checked(header, lambda limits: bulk.gather_arrow(frames, limits), str(path))
            if det is not None:
                return det
        doc = decode_json(data, path)
    except InputFileError as exc:
        raise DetectionsError([str(exc)]) from None
    return parse_detections(doc, source=str(path))


def detections_from_columns(header: dict[str, Any], columns: bulk.Bulk, source: str) -> Detections | None:
    """The fast path's checks on a document that its writer holds as columns (the header
    as in the file, every entry as ``bulk.Bulk``), without writing and re-reading it:
    ``collabviz import`` checks an 18,000-frame clip this way before it lands. None when
    the bulk checks are in doubt (read the written file then: the careful path names
    the problem); DetectionsError as the loader raises it (a header or size limit)."""
    def gather(limits):
        try:
            return bulk.checked(columns, limits)
        except (bulk.Doubt, TypeError, ValueError, OverflowError):
            return None
    return _bulk_checked(header, gather, source)


def _bulk_checked(header: dict[str, Any], gather, source: str) -> Detections | None:
    """Header checked, then the entries ``gather(limits)`` checks in bulk, placed; None if in doubt."""
    v = _Validator(source)
    clip, labels = _parse_header(v, header)
    v.raise_if_any()
    checked = gather(_limits(clip, labels))
    return None if checked is None else _placed(v, checked, clip, labels, source)


def parse_detections(doc: Any, source: str = "<memory>") -> Detections:
    """Validate a decoded v1 document and build the dense arrays."""
    v = _Validator(source)
    if not isinstance(doc, dict):
        v.fail("top level", "expected a JSON object")
        v.raise_if_any()
    clip, labels = _parse_header(v, doc)
    frames = doc.get("frames")
    if not isinstance(frames, list):
        v.fail("frames", "expected a list of frames")
    v.raise_if_any()
    fast = bulk.gather(frames, _limits(clip, labels))
    if fast is not None:  # a valid document, checked in bulk; else the careful path names every problem
        return _placed(v, fast, clip, labels, source)

    # (frame, hand, box, score, grasp, contact, keypoints, assigned)
    hand_rows: list[tuple[int, Hand, list[float], float, list[float] | None, int | None,
                          list[float] | None, int | None]] = []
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
            v.fail(f"{where}.index", f"expected an integer, got {show_value(index)}")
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
    _check_size(v, clip, labels, len({r[1] for r in hand_rows}), len({r[1] for r in object_rows}),
                len({r[1] for r in person_rows}), any(r[4] is not None for r in hand_rows),
                max(seen_frames, default=None), any(r[6] is not None for r in hand_rows))
    det = _to_arrays(clip, labels, hand_rows, object_rows, sorted(seen_frames), source)
    return _with_persons(det, person_rows) if person_rows else det


def _parse_header(v: _Validator, doc: dict) -> tuple[Clip, tuple[str, ...]]:
    """Format, version, clip and labels (a broken clip raises at once: the rest is
    measured against it)."""
    if doc.get("format") != FORMAT:
        v.fail("format", f"expected {FORMAT!r}, got {show_value(doc.get('format'))}")
    if doc.get("version") != VERSION:
        v.fail("version", f"expected {VERSION}, got {show_value(doc.get('version'))}")
    clip = _parse_clip(v, doc.get("clip"))
    labels = _parse_labels(v, doc.get("labels"))
    return clip, labels


def _limits(clip: Clip, labels: tuple[str, ...]) -> bulk.Limits:
    return bulk.Limits(clip.num_frames, len(labels), MAX_COORDINATE, PROB_SUM_TOLERANCE)


def _placed(v: _Validator, checked: bulk.Bulk, clip: Clip, labels: tuple[str, ...], source: str) -> Detections:
    """Bulk-checked entries as dense arrays, once the clip's size is within the limits."""
    _check_size(v, clip, labels, len(checked.hands), len(checked.tracks), len(checked.persons), False,
                int(checked.listed[-1]) if len(checked.listed) else None)
    return checked.place(Detections, clip, labels, source)


class _Validator:
    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def fail(self, field: str, message: str) -> None:
        self.problems.append(f"{self.source}: {field}: {message}")

    def raise_if_any(self) -> None:
        if self.problems:
            raise DetectionsError(_alike_once(self.problems))


def _alike_once(problems: list[str]) -> list[str]:
    """One line per kind of problem: the same problem in many frames (a label
    list one short makes every ``probs`` wrong) is its first line plus a count."""
    first: dict[str, int] = {}
    more: dict[str, int] = {}
    for i, line in enumerate(problems):
        key = _DIGITS.sub("#", line)
        if key in first:
            more[key] = more.get(key, 0) + 1
        else:
            first[key] = i
    return [problems[i] + (f" (and {more[k]} more like it)" if k in more else "") for k, i in first.items()]


_DIGITS = re.compile(r"-?\d+(\.\d+)?(e[-+]?\d+)?")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: Any) -> bool:
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer beyond float range
        return False


def show_value(x: Any, limit: int = 60) -> str:
    """``repr(x)`` cut to one short line: a message names a value, it does not dump it."""
    try:
        text = repr(x)
    except (RecursionError, ValueError):
        text = f"<{type(x).__name__}>"
    return text if len(text) <= limit else text[: limit - 4] + " ..."


def estimated_bytes(num_frames: int, hands: int, tracks: int, labels: int, persons: int = 0,
                    grasps: bool = False, keypoints: bool = False) -> int:
    """Memory a run on such a clip needs, roughly (measured peaks are about half
    of it): the dense detection arrays (box, score, label beliefs, grasp per slot
    and frame), Alg. 1's [frame, hand, object] distance tensors with their
    temporaries, Alg. 2's per-frame arrays for every pair of hands (counted here as
    work: a thousand persons in a long clip would run for hours), and the action
    table aligned to the labels."""
    per_frame = (hands * (4 + 1 + (len(GRASP_TYPES) if grasps else 0) + (2 * HAND_KEYPOINTS if keypoints else 0) + 8)
                 + 2 * tracks * (4 + 1 + labels) + persons * 5 + 16 * hands * tracks + hands * hands)
    return 8 * (num_frames * per_frame + labels * labels * len(ACTIONS) * 2)


def _check_size(v, clip, labels, hands: int, tracks: int, persons: int, grasps: bool,
                last: int | None, keypoints: bool = False) -> None:
    if hands > MAX_HANDS:
        v.fail("hands", f"{hands} distinct (person, side) hands, more than the limit of {MAX_HANDS} "
                        f"({MAX_HANDS // 2} persons): every pair of persons is searched for interactions")
        v.raise_if_any()
    need = estimated_bytes(clip.num_frames, hands, tracks, len(labels), persons, grasps, keypoints)
    if need > MAX_ARRAY_BYTES:
        listed = f"the file lists frames up to {last}" if last is not None else "the file lists no frame"
        v.fail("clip.num_frames",
               f"{clip.num_frames} frames x ({hands} hands, {tracks} object tracks, {len(labels)} labels) "
               f"need ~{_gib(need)} of memory, over the limit of {_gib(MAX_ARRAY_BYTES)} ({listed})")
        v.raise_if_any()


def _gib(n: int) -> str:
    return f"{n / (1 << 30):.1f} GiB" if n < 1 << 50 else f"{n / (1 << 30):.2e} GiB"


def _parse_clip(v: _Validator, clip: Any) -> Clip:
    if not isinstance(clip, dict):
        v.fail("clip", "expected an object with name, fps, width, height, num_frames")
        v.raise_if_any()
    name = clip.get("name")
    if not isinstance(name, str):
        v.fail("clip.name", f"expected a string, got {show_value(name)}")
    fps = clip.get("fps")
    if not _is_number(fps) or fps <= 0:
        v.fail("clip.fps", f"expected a positive number, got {show_value(fps)}")
    for key in ("width", "height"):
        value = clip.get(key)
        if not _is_int(value) or not 0 < value <= MAX_SIDE:
            v.fail(f"clip.{key}", f"expected a positive integer up to {MAX_SIDE}, got {show_value(value)}")
    num_frames = clip.get("num_frames")
    if not _is_int(num_frames) or num_frames <= 0:
        v.fail("clip.num_frames", f"expected a positive integer, got {show_value(num_frames)}")
    video = clip.get("video")
    if video is not None and (not isinstance(video, str) or not video or "\x00" in video):
        v.fail("clip.video", f"expected a relative path string, got {show_value(video)}")
    v.raise_if_any()
    return Clip(name, float(fps), clip["width"], clip["height"], clip["num_frames"], video)


def _parse_labels(v: _Validator, labels: Any) -> tuple[str, ...]:
    if not isinstance(labels, list) or not labels or not all(isinstance(x, str) for x in labels):
        v.fail("labels", "expected a non-empty list of label strings")
        return ()
    for i, label in enumerate(labels):
        if not label.strip() or not label.isprintable():
            v.fail(f"labels[{i}]", f"expected a printable, non-empty label, got {show_value(label)}")
    dupes = sorted(x for x, n in Counter(labels).items() if n > 1)
    if dupes:
        v.fail("labels", f"duplicate labels {show_value(dupes)}")
    return tuple(labels)


def _check_box(v: _Validator, field: str, box: Any) -> bool:
    if not isinstance(box, list) or len(box) != 4:
        v.fail(field, f"expected [x1, y1, x2, y2], got {show_value(box)}")
        return False
    if not all(_is_number(c) for c in box):
        v.fail(field, f"coordinates must be finite numbers, got {show_value(box)}")
        return False
    if not all(abs(c) <= MAX_COORDINATE for c in box):
        v.fail(field, f"coordinates must lie within ±{MAX_COORDINATE:.0e} px, got {show_value(box)}")
        return False
    if box[2] < box[0] or box[3] < box[1]:
        v.fail(field, f"inverted box {show_value(box)} (needs x1 <= x2 and y1 <= y2)")
        return False
    return True


def _check_score(v: _Validator, field: str, score: Any) -> bool:
    if not _is_number(score) or score < 0:
        v.fail(field, f"expected a non-negative number, got {show_value(score)}")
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
            v.fail(f"{field}.person", f"expected a non-negative integer, got {show_value(person)}")
            ok = False
        if side not in ("left", "right"):
            v.fail(f"{field}.side", f"unknown side {show_value(side)} (expected 'left' or 'right')")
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
        contact = hand.get("contact")  # absent or null: the detector gave no state
        if contact is not None and (not isinstance(contact, str) or contact not in CONTACT_STATES):
            v.fail(f"{field}.contact", f"expected one of {', '.join(CONTACT_STATES)} (a detector's contact "
                                       f"state), got {show_value(contact)}")
            ok = False
        keypoints = hand.get("keypoints")  # absent or null: no landmarks
        if keypoints is not None:
            ok &= _check_keypoints(v, f"{field}.keypoints", keypoints)
        assigned = hand.get("assigned")  # absent or null: the file does not say
        if assigned is not None and (not isinstance(assigned, str) or assigned not in HAND_OWNER_RULES):
            v.fail(f"{field}.assigned", f"expected one of {', '.join(HAND_OWNER_RULES)} (the rule that "
                                        f"gave the hand its person), got {show_value(assigned)}")
            ok = False
        if not ok:
            continue
        key = Hand(person, Side(side))
        if key in seen:
            v.fail(field, f"duplicate hand person={person} side={side!r} in one frame")
            continue
        seen.add(key)
        rows.append((index, key, hand["box"], hand["score"], grasp_vec,
                     None if contact is None else CONTACT_STATES.index(contact), keypoints,
                     None if assigned is None else HAND_OWNER_RULES.index(assigned)))


def _check_keypoints(v: _Validator, field: str, keypoints: Any) -> bool:
    n = 2 * HAND_KEYPOINTS
    if not isinstance(keypoints, list) or len(keypoints) != n:
        length = f"{len(keypoints)} values" if isinstance(keypoints, list) else show_value(keypoints)
        v.fail(field, f"expected {n} numbers ({HAND_KEYPOINTS} landmarks as x, y pixels), got {length}")
        return False
    if not all(_is_number(c) and abs(c) <= MAX_COORDINATE for c in keypoints):
        bad = next(c for c in keypoints if not (_is_number(c) and abs(c) <= MAX_COORDINATE))
        v.fail(field, f"coordinates must be finite numbers within ±{MAX_COORDINATE:.0e} px, got {show_value(bad)}")
        return False
    return True


def _parse_objects(v, where, index, objects, num_labels, rows) -> None:
    seen: set[int] = set()
    for field, obj in _entries(v, where, "objects", objects):
        track = obj.get("track")
        ok = True
        if not _is_int(track):
            v.fail(f"{field}.track", f"expected an integer track id, got {show_value(track)}")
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
            v.fail(f"{field}.id", f"expected a non-negative integer, got {show_value(pid)}")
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
    any_contact = any(r[5] is not None for r in hand_rows)
    hand_contact = np.full((F, H), np.nan) if any_contact else None
    any_keypoints = any(r[6] is not None for r in hand_rows)
    hand_keypoints = np.full((F, H, HAND_KEYPOINTS, 2), np.nan) if any_keypoints else None
    any_assigned = any(r[7] is not None for r in hand_rows)
    hand_assigned = np.full((F, H), np.nan) if any_assigned else None
    for f, hand, box, score, grasp, contact, keypoints, assigned in hand_rows:
        h = hand_slot[hand]
        hand_box[f, h] = box
        hand_score[f, h] = score
        if grasp is not None:
            hand_grasp[f, h] = grasp
        if contact is not None:
            hand_contact[f, h] = contact
        if keypoints is not None:
            hand_keypoints[f, h] = np.reshape(keypoints, (HAND_KEYPOINTS, 2))
        if assigned is not None:
            hand_assigned[f, h] = assigned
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
                      np.array(listed, dtype=int), source, hand_contact=hand_contact,
                      hand_keypoints=hand_keypoints, hand_assigned=hand_assigned)
