"""The v1 loader's fast path: a valid document checked and placed in bulk.

Checking an 18,000-frame file value by value (a Python call per number) takes
seconds; here each field of every frame is gathered into one numpy array and
checked at once. Any doubt — a value of the wrong type, a box out of order, a
sum close to the tolerance, a field only the careful path reads (grasp
types, a hand detector's keypoints and owner rule) — gives up and returns None, and the per-value path
(``detections.parse_detections``) runs instead and names the file, frame and
field of every problem. So this path accepts exactly what that path accepts,
and its arrays are the same (``tests/test_bulk.py`` checks both on valid
and broken documents).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .inputfile import text_problem
from .perception.settings import CACHE_STAMP_TYPES, SETTING_TYPES
from .types import CONTACT_STATES, Hand, Side

_EMPTY: list = []
_OBJECT_FIRST = re.compile(rb"[ \t\r\n]*\{")
_NUMBERS = {int, float}  # exact types: a JSON true is a bool, which the format refuses


class Doubt(Exception):
    """Something the careful path must look at."""


@dataclass(frozen=True)
class Bulk:
    """Every entry of a document as columns, checked; ``arrays`` places them."""

    listed: np.ndarray         # frame indices listed, sorted
    hand_frame: np.ndarray
    hand_person: np.ndarray
    hand_right: np.ndarray     # bool: side is right
    hand_box: np.ndarray
    hand_score: np.ndarray
    object_frame: np.ndarray
    object_track: np.ndarray
    object_box: np.ndarray
    object_score: np.ndarray
    object_probs: np.ndarray
    person_frame: np.ndarray
    person_id: np.ndarray
    person_box: np.ndarray
    person_score: np.ndarray
    hand_contact: np.ndarray   # index into CONTACT_STATES, NaN: no state (absent or null)

    @cached_property  # the size check and ``place`` both read it
    def hands(self) -> tuple[Hand, ...]:
        pairs = {(int(p), bool(r)) for p, r in zip(self.hand_person, self.hand_right)}
        return tuple(sorted((Hand(p, Side.RIGHT if r else Side.LEFT) for p, r in pairs), key=Hand.sort_key))

    @cached_property
    def tracks(self) -> tuple[int, ...]:
        return tuple(np.unique(self.object_track).tolist())

    @cached_property
    def persons(self) -> tuple[int, ...]:
        return tuple(np.unique(self.person_id).tolist())

    def place(self, det_cls, clip, labels: tuple[str, ...], source: str):
        """The dense ``[frame, slot]`` arrays, as the careful path builds them."""
        F, L = clip.num_frames, len(labels)
        hands, tracks, persons = self.hands, self.tracks, self.persons
        slot = {(h.person, h.side is Side.RIGHT): i for i, h in enumerate(hands)}
        hs = np.fromiter((slot[int(p), bool(r)] for p, r in zip(self.hand_person, self.hand_right)),
                         dtype=np.intp, count=len(self.hand_person))
        hand_box, hand_score = np.full((F, len(hands), 4), np.nan), np.full((F, len(hands)), np.nan)
        hand_box[self.hand_frame, hs], hand_score[self.hand_frame, hs] = self.hand_box, self.hand_score
        ts = np.searchsorted(np.array(tracks, dtype=np.int64), self.object_track)
        object_box, object_score = np.full((F, len(tracks), 4), np.nan), np.full((F, len(tracks)), np.nan)
        object_probs = np.full((F, len(tracks), L), np.nan)
        object_box[self.object_frame, ts], object_score[self.object_frame, ts] = self.object_box, self.object_score
        object_probs[self.object_frame, ts] = self.object_probs
        hand_contact = None
        if not np.isnan(self.hand_contact).all():  # as the careful path: None unless some hand has a state
            hand_contact = np.full((F, len(hands)), np.nan)
            hand_contact[self.hand_frame, hs] = self.hand_contact
        det = det_cls(clip, labels, hands, tracks, hand_box, hand_score, object_box, object_score,
                      object_probs, None, self.listed, source, hand_contact=hand_contact)
        if not persons:
            return det
        ps = np.searchsorted(np.array(persons, dtype=np.int64), self.person_id)
        box, score = np.full((F, len(persons), 4), np.nan), np.full((F, len(persons)), np.nan)
        box[self.person_frame, ps], score[self.person_frame, ps] = self.person_box, self.person_score
        return dataclasses.replace(det, person_ids=persons, person_box=box, person_score=score)


class Limits(NamedTuple):
    num_frames: int
    num_labels: int
    coordinate: float       # |coordinate| at most this
    sum_tolerance: float    # |sum of probabilities - 1| at most this


def gather(frames: list, limits: Limits) -> Bulk | None:
    """A decoded document's frames as checked columns, or None when the careful path must look."""
    try:
        return checked(_python_columns(frames, limits.num_labels), limits)
    except (Doubt, TypeError, ValueError, OverflowError):
        return None


def read_json(data: bytes) -> tuple[dict, object] | None:
    """A v1 file's bytes through Arrow's JSON reader (C++, no Python object per
    number): its header as Python values and its frames as an Arrow array, or
    None when anything about it is unusual (the careful path reads it then).

    The reader is given the format's schema and stops at the first field it
    does not know or value of the wrong kind: left to infer the schema, it
    recurses through whatever nesting a file holds and overflows the C stack
    (a segfault) at a depth of about 20,000."""
    import pyarrow as pa
    import pyarrow.json as pj
    if not _OBJECT_FIRST.match(data) or text_problem(data) is not None:
        return None  # pyarrow 26 segfaults on a file that starts with null, and passes bad UTF-8 on
    options = pj.ParseOptions(explicit_schema=_schema(), unexpected_field_behavior="error", newlines_in_values=True)
    try:
        table = pj.read_json(pa.BufferReader(data), parse_options=options,
                             read_options=pj.ReadOptions(block_size=len(data) + 1, use_threads=False))
    except (pa.ArrowException, ValueError, OverflowError):
        return None
    if table.num_rows != 1 or table.column("frames").num_chunks != 1:
        return None
    frames = table.column("frames").chunk(0)
    if b'"persons"' in data and _no_persons(frames):
        return None  # every frame's persons null: named and null, or absent? only the careful path can tell
    header = {name: table.column(name)[0].as_py() for name in table.schema.names if name != "frames"}
    return {k: v for k, v in header.items() if v is not None}, frames


def _no_persons(frames) -> bool:
    import pyarrow as pa
    import pyarrow.compute as pc
    if not pa.types.is_list(frames.type) or frames.null_count:
        return False
    persons = pc.list_flatten(frames).field("persons")
    return persons.null_count == len(persons)


def _schema():
    """The v1 format as Arrow types (grasp types, read by the careful path only, are left out);
    the header's notes too, or the reader would stop at them: ``detector``'s fields are
    ``DetectSettings``' own and ``cache``'s the entry stamp's (``perception.settings``), so a
    setting added there is read here without a second list."""
    import pyarrow as pa
    number, boxes = pa.float64(), pa.list_(pa.float64())
    entry = lambda *fields: pa.list_(pa.struct(list(fields)))  # noqa: E731
    frame = pa.struct([
        ("index", pa.int64()),
        ("hands", entry(("person", pa.int64()), ("side", pa.string()), ("box", boxes), ("score", number),
                        ("contact", pa.string()))),
        ("objects", entry(("track", pa.int64()), ("box", boxes), ("score", number), ("probs", pa.list_(number)))),
        ("persons", entry(("id", pa.int64()), ("box", boxes), ("score", number)))])
    clip = pa.struct([("name", pa.string()), ("fps", number), ("width", pa.int64()), ("height", pa.int64()),
                      ("num_frames", pa.int64()), ("video", pa.string())])
    arrow = {str: pa.string(), int: pa.int64(), float: number, bool: pa.bool_()}
    detector, cache = (pa.struct([(name, arrow[kind]) for name, kind in types.items()])
                       for types in (SETTING_TYPES, CACHE_STAMP_TYPES))
    return pa.schema([("format", pa.string()), ("version", pa.int64()), ("clip", clip),
                      ("labels", pa.list_(pa.string())), ("frames", pa.list_(frame)),
                      ("source", pa.string()),    # what ``collabviz import`` read (a note; the careful path skips it)
                      ("detector", detector),     # ``collabviz detect``'s settings (a note, as ``source``)
                      ("cache", cache)])          # a detect cache entry's stamp (the careful path skips it too)


def gather_arrow(frames, limits: Limits) -> Bulk | None:
    """``read_json``'s frames as checked columns, or None."""
    try:
        return checked(_arrow_columns(frames, limits.num_labels), limits)
    except (Doubt, TypeError, ValueError, OverflowError, KeyError, NotImplementedError):
        return None


def checked(c: Bulk, limits: Limits) -> Bulk:
    """Every rule of the format that one entry can break, on all entries at once."""
    if len(c.listed) and (c.listed.min() < 0 or c.listed.max() >= limits.num_frames
                          or len(np.unique(c.listed)) != len(c.listed)):
        raise Doubt
    for ids in (c.hand_person, c.person_id):
        if len(ids) and ids.min() < 0:
            raise Doubt
    for boxes in (c.hand_box, c.object_box, c.person_box):
        if (not np.isfinite(boxes).all() or np.any(np.abs(boxes) > limits.coordinate)
                or np.any(boxes[:, 2] < boxes[:, 0]) or np.any(boxes[:, 3] < boxes[:, 1])):
            raise Doubt
    for scores in (c.hand_score, c.object_score, c.person_score):
        if not np.isfinite(scores).all() or np.any(scores < 0):
            raise Doubt
    probs = c.object_probs
    if not np.isfinite(probs).all() or (probs.size and probs.min() < 0):
        raise Doubt
    if np.any(np.abs(probs.sum(axis=1) - 1.0) > limits.sum_tolerance - 1e-9):  # too close to call without fsum
        raise Doubt
    if len(c.hand_contact) != len(c.hand_frame):
        raise Doubt
    _unique(c.hand_frame, c.hand_person, c.hand_right)
    _unique(c.object_frame, c.object_track)
    _unique(c.person_frame, c.person_id)
    return dataclasses.replace(c, listed=np.sort(c.listed))


# --- decoded JSON (Python objects) -------------------------------------------

def _python_columns(frames: list, num_labels: int) -> Bulk:
    if not all(type(f) is dict for f in frames):
        raise Doubt
    index = _ints([f.get("index") for f in frames])
    h_frame, hands = _entries(frames, index, "hands")
    if any(h.get("grasp") is not None for h in hands):
        raise Doubt
    sides = [h.get("side") for h in hands]
    if not set(sides) <= {"left", "right"}:
        raise Doubt
    contacts = [h.get("contact") for h in hands]
    if not set(contacts) <= _CONTACT_CODES.keys():
        raise Doubt
    if any(h.get("keypoints") is not None or h.get("assigned") is not None for h in hands):
        raise Doubt  # a hand detector's landmarks and owner rule: read by the careful path only
    o_frame, objects = _entries(frames, index, "objects")
    with_persons = [f for f in frames if "persons" in f]
    p_frame, persons = _entries(with_persons, _ints([f["index"] for f in with_persons]), "persons")
    return Bulk(index, h_frame, _ints([h.get("person") for h in hands]),
                np.array([s == "right" for s in sides], dtype=bool),
                _numbers([h.get("box") for h in hands], 4), _scores(hands),
                o_frame, _ints([o.get("track") for o in objects]),
                _numbers([o.get("box") for o in objects], 4), _scores(objects),
                _numbers([o.get("probs") for o in objects], num_labels),
                p_frame, _ints([p.get("id") for p in persons]),
                _numbers([p.get("box") for p in persons], 4), _scores(persons),
                np.array([_CONTACT_CODES[c] for c in contacts], dtype=float))


#: a hand's ``contact`` as its code: a state's index, NaN for none (absent or null)
_CONTACT_CODES = {None: np.nan, **{state: float(i) for i, state in enumerate(CONTACT_STATES)}}


def _entries(frames: list, index: np.ndarray, name: str) -> tuple[np.ndarray, list]:
    """Every frame's list ``name`` flattened, and the frame index of each entry."""
    lists = [f.get(name, _EMPTY) for f in frames]
    if not all(type(x) is list for x in lists):
        raise Doubt
    items = [e for x in lists for e in x]
    if not all(type(e) is dict for e in items):
        raise Doubt
    return np.repeat(index, [len(x) for x in lists]), items


def _ints(values: list) -> np.ndarray:
    if not set(map(type, values)) <= {int}:
        raise Doubt
    return np.array(values, dtype=np.int64)  # beyond int64: OverflowError, the careful path


def _numbers(rows: list, width: int) -> np.ndarray:
    """Lists of ``width`` numbers as an ``[N, width]`` float array."""
    if not all(type(r) is list and len(r) == width for r in rows):
        raise Doubt
    flat = [x for r in rows for x in r]
    if not set(map(type, flat)) <= _NUMBERS:
        raise Doubt
    return np.array(flat, dtype=float).reshape(len(rows), width)


def _scores(entries: list) -> np.ndarray:
    scores = [e.get("score") for e in entries]
    if not set(map(type, scores)) <= _NUMBERS:
        raise Doubt
    return np.array(scores, dtype=float)


# --- Arrow's reading of the file ----------------------------------------------

#: integers a double holds exactly; Arrow reads a larger integer literal as a double
#: that may differ from Python's in the last bit, so such values go the careful way
_EXACT = 2.0 ** 53


def _arrow_columns(frames, num_labels: int) -> Bulk:
    import pyarrow as pa
    import pyarrow.compute as pc
    if not pa.types.is_list(frames.type) or not pa.types.is_struct(frames.type.value_type) or frames.null_count:
        raise Doubt
    frame = _fields(pc.list_flatten(frames))
    index = _arrow_ints(_column(frame, "index"))
    hands, h_frame = _arrow_entries(frame, index, "hands")
    objects, o_frame = _arrow_entries(frame, index, "objects")
    persons, p_frame = _arrow_entries(frame, index, "persons", optional=True)
    if "grasp" in hands and hands["grasp"].null_count != len(hands["grasp"]):
        raise Doubt
    sides = _column(hands, "side", pa.types.is_string)
    if sides is None:
        sides = pa.array([], pa.string())
    if len(sides) and not pc.all(pc.or_(pc.equal(sides, "left"), pc.equal(sides, "right"))).as_py():
        raise Doubt
    right = np.asarray(pc.equal(sides, "right").to_numpy(zero_copy_only=False), dtype=bool)
    contact = _arrow_contact(hands.get("contact"), len(sides))
    return Bulk(index, h_frame, _arrow_ints(_column(hands, "person")), right,
                _arrow_numbers(_column(hands, "box"), 4), _arrow_numbers(_column(hands, "score")),
                o_frame, _arrow_ints(_column(objects, "track")),
                _arrow_numbers(_column(objects, "box"), 4), _arrow_numbers(_column(objects, "score")),
                _arrow_numbers(_column(objects, "probs"), num_labels),
                p_frame, _arrow_ints(_column(persons, "id")),
                _arrow_numbers(_column(persons, "box"), 4), _arrow_numbers(_column(persons, "score")),
                contact)


def _arrow_contact(column, count: int) -> np.ndarray:
    """The hands' ``contact`` field as codes (null: absent or null, no state)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    if column is None or column.null_count == len(column):
        return np.full(count, np.nan)
    if not pa.types.is_string(column.type):
        raise Doubt
    codes = pc.index_in(column, value_set=pa.array(CONTACT_STATES))
    if codes.null_count != column.null_count:  # a string that is no state
        raise Doubt
    return codes.to_numpy(zero_copy_only=False).astype(float)  # nulls become NaN


def _fields(struct) -> dict:
    """A struct array's fields by name, each with the struct's own nulls and offset applied."""
    if struct.null_count:
        raise Doubt
    return {struct.type.field(i).name: column for i, column in enumerate(struct.flatten())}


def _arrow_entries(frame: dict, index: np.ndarray, name: str, optional: bool = False):
    """The fields of every frame's entries in list ``name``, and each entry's frame
    index; no fields when no frame has the list (allowed for ``persons`` only)."""
    import pyarrow.compute as pc
    lists = frame[name]
    if optional and lists.null_count == len(lists):
        return {}, np.empty(0, dtype=np.int64)
    if lists.null_count:  # a missing key or an explicit null, which only the careful path tells apart
        raise Doubt
    return _fields(pc.list_flatten(lists)), np.repeat(index, pc.list_value_length(lists).to_numpy())


def _column(entries: dict, name: str, check=None):
    """Field ``name`` of every entry; None when there are no entries."""
    if name not in entries:
        if entries and len(next(iter(entries.values()))):
            raise Doubt  # every entry lacks it
        return None
    column = entries[name]
    if column.null_count or (check is not None and not check(column.type)):
        raise Doubt
    return column


def _arrow_ints(column) -> np.ndarray:
    import pyarrow as pa
    if column is None:
        return np.empty(0, dtype=np.int64)
    if not pa.types.is_int64(column.type) or column.null_count:
        raise Doubt
    return column.to_numpy()


def _arrow_numbers(column, width: int | None = None) -> np.ndarray:
    """Numbers (``width`` None) or lists of ``width`` numbers as float arrays."""
    import pyarrow as pa
    import pyarrow.compute as pc
    if column is None:
        return np.empty((0, width) if width else 0)
    if width is not None:
        if not pa.types.is_list(column.type) or column.null_count:
            raise Doubt
        if len(column) and not pc.all(pc.equal(pc.list_value_length(column), width)).as_py():
            raise Doubt
        values = pc.list_flatten(column)
    else:
        values = column
    if values.null_count or not (pa.types.is_int64(values.type) or pa.types.is_float64(values.type)):
        raise Doubt
    out = values.to_numpy(zero_copy_only=False).astype(float)
    if out.size and np.abs(out).max() >= _EXACT:  # finite or not: big literals read as Python does, carefully
        raise Doubt
    return out.reshape(-1, width) if width else out


def _unique(*columns: np.ndarray) -> None:
    """No two entries share these columns (a hand, track or person twice in a frame).

    The columns become one integer key where their ranges fit in 62 bits (always, for
    frames, ids and sides a loader accepts): sorting it is ~30x faster than numpy's
    row-wise ``unique(axis=0)``, which is kept for the rest."""
    if not len(columns[0]):
        return
    ints = [c.astype(np.int64) for c in columns]
    low = [int(c.min()) for c in ints]
    spans = [int(c.max()) - lo + 1 for c, lo in zip(ints, low)]
    if math.prod(spans) < 2 ** 62:
        key = np.zeros(len(ints[0]), dtype=np.int64)
        for c, lo, span in zip(ints, low, spans):
            key = key * span + (c - lo)
        key.sort()
        if (key[1:] == key[:-1]).any():
            raise Doubt
    elif len(np.unique(np.stack(ints, axis=1), axis=0)) != len(ints[0]):
        raise Doubt
