"""What a threshold or K change leaves alone, kept across ``pair`` calls on one clip.

A panel user drags a distance threshold or a K over a long clip. Every such
change runs Alg. 1 again, but most of its work does not depend on them:

* round 1's candidates (every hand's distance to every object, and the
  nearest: ``candidates.hand_candidates``) depend only on the boxes, the
  score filters and the distance measure;
* a windowed cue's value at a (frame, anchor, object) cell depends only on
  the boxes and the cue's own knobs, and successive runs measure mostly the
  same cells (round 1 reports the same nearest objects whatever the threshold).

``PairingMemo`` keeps both; ``pair(det, params, memo)`` asks it instead of
recomputing. The answers are the same values computed the same way, so a
memoised run equals a fresh one bit for bit (``tests/test_incremental.py``).
Memory is bounded: two candidate sets, and at most ``max_cells`` remembered
cue values per cue and configuration, a few configurations at a time. One
lock guards it: a result's cue values are measured when first read, perhaps
in another thread (the window's explanation, an export) while the next run
pairs.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import threading

import numpy as np

from .candidates import Candidates, hand_candidates, held_tools, tool_rows
from .cues import Cells, Cue, Pairs
from .detections import Detections
from .lru import LRU
from .params import Overridden, Params, ignored_by

#: knobs no cue's ``measure`` reads (thresholds and K decide admission and runs,
#: q and the grammar come later: ``params.knob(first_read_by=...)``); every other knob keys the cue values
MEASURE_IGNORES = ignored_by("measure")


def measured_knobs(params) -> tuple:
    """``params.key(MEASURE_IGNORES)``, each knob read by ``getattr`` on ``params``
    itself, so that a caller recording which knobs a stage read (the sweep's memo
    hands ``pair`` such a stand-in) sees the knobs remembered cue values depend
    on even when no cue is measured again."""
    return tuple((f.name, getattr(params, f.name)) for f in dataclasses.fields(Params)
                 if f.name not in MEASURE_IGNORES)


def _digest(*arrays: np.ndarray) -> bytes:
    h = hashlib.sha1(usedforsecurity=False)  # the fastest digest here (2x blake2b)
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.digest()


class SortedStore:
    """Arrays of rows under sorted int64 keys: lookup by ``searchsorted``, bounded size."""

    def __init__(self, max_rows: int):
        self.max_rows = max_rows
        self.keys = np.empty(0, dtype=np.int64)
        self.columns: tuple[np.ndarray, ...] = ()

    def __len__(self) -> int:
        return len(self.keys)

    def find(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which ``keys`` are stored, and where (valid where found)."""
        if not len(self.keys):
            return np.zeros(len(keys), dtype=bool), np.zeros(len(keys), dtype=np.intp)
        at = np.minimum(np.searchsorted(self.keys, keys), len(self.keys) - 1)
        return self.keys[at] == keys, at

    def add(self, keys: np.ndarray, *columns: np.ndarray) -> None:
        """Store rows under new ``keys`` (unique, not yet stored)."""
        order = np.argsort(keys, kind="stable")
        keys, columns = keys[order], tuple(c[order] for c in columns)
        if len(self.keys) + len(keys) > self.max_rows:  # full: start again from what is needed now
            self.keys, self.columns = keys[-self.max_rows:], tuple(c[-self.max_rows:] for c in columns)
            return
        if not self.columns:
            self.keys, self.columns = keys, columns
            return
        at = np.searchsorted(self.keys, keys)
        self.keys = np.insert(self.keys, at, keys)
        self.columns = tuple(np.insert(old, at, new, axis=0) for old, new in zip(self.columns, columns))


class CellValues:
    """One cue's values at the (frame, anchor, object) cells measured so far."""

    def __init__(self, anchors: int, objects: int, max_cells: int):
        self.anchors, self.objects = max(anchors, 1), max(objects, 1)
        self.store = SortedStore(max_cells)

    def keys_of(self, cells: Cells) -> np.ndarray:
        return (cells.f.astype(np.int64) * self.anchors + cells.a) * self.objects + cells.t

    def has(self, keys: np.ndarray) -> bool:
        return bool(self.store.find(keys)[0].all())

    def remember(self, keys: np.ndarray, values: np.ndarray) -> None:
        """Values measured elsewhere (``Cue.along``) at the cells of ``keys``."""
        found, _ = self.store.find(keys)
        new, first = np.unique(keys[~found], return_index=True)
        if len(new):
            self.store.add(new, values[~found][first])

    def get(self, cue: Cue, cells: Cells, params) -> np.ndarray:
        keys = self.keys_of(cells)
        found, at = self.store.find(keys)
        out = np.empty(len(keys))
        if found.any():
            out[found] = self.store.columns[0][at[found]]
        missing = np.flatnonzero(~found)
        if len(missing):
            out[missing] = np.asarray(cue.measure(cells.subset(missing), params), dtype=float)
            new, first = np.unique(keys[missing], return_index=True)  # a tool in both hands: one cell twice
            self.store.add(new, out[missing][first])
        return out


def _locked(method):
    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)
    return locked


class PairingMemo:
    def __init__(self, det: Detections, candidate_sets: int = 2, cue_configs: int = 8,
                 max_cells: int = 2_000_000):
        self.det = det
        self.max_cells = max_cells
        self._candidates = LRU(candidate_sets)   # round 1 per measure and masks
        self._tool_rows = LRU(candidate_sets)    # round 2's (frame, tool) rows, per measure and mask
        self._pairs = LRU(2 * candidate_sets)    # the Pairs (and their padded boxes) per masks
        self._cells = LRU(cue_configs)           # windowed cue values, per cue and configuration
        self._lock = threading.Lock()

    @_locked
    def hand_candidates(self, measure: str, hand_ok: np.ndarray, object_ok: np.ndarray) -> Candidates:
        return self._candidates.get_or_make((measure, _digest(hand_ok, object_ok)),
                                            lambda: hand_candidates(self.det, measure, hand_ok, object_ok))

    @_locked
    def pairs(self, anchor: np.ndarray, anchor_ok: np.ndarray, other: np.ndarray, other_ok: np.ndarray,
              diagonal: float, fps: float, anchor_contact: np.ndarray | None = None) -> Pairs:
        """The same ``Pairs`` for the same boxes and masks, so its padded copies
        (what windowed cues index into) are built once, not once per run."""
        return self._pairs.get_or_make(
            (id(anchor), id(other), id(anchor_contact), _digest(anchor_ok, other_ok)),
            lambda: Pairs(anchor, anchor_ok, other, other_ok, diagonal, fps, anchor_contact))

    @_locked
    def tool_candidates(self, measure: str, object_ok: np.ndarray, kept_object: np.ndarray) -> Candidates:
        """Round 2's rows: a held tool's distances at a frame are the same whichever
        hand holds it and whatever the thresholds, so each (frame, tool) row is
        measured once."""
        f, h, tool = held_tools(kept_object)
        if not len(f):
            return tool_rows(self.det, measure, object_ok, f, h, tool)
        store = self._tool_rows.get_or_make(
            (measure, _digest(object_ok)), lambda: SortedStore(max(self.max_cells // max(len(self.det.tracks), 1), 1)))
        keys = f.astype(np.int64) * max(len(self.det.tracks), 1) + tool
        found, at = store.find(keys)
        if not found.all():
            new, first = np.unique(keys[~found], return_index=True)
            rows = np.flatnonzero(~found)[first]
            fresh = tool_rows(self.det, measure, object_ok, f[rows], h[rows], tool[rows])
            store.add(new, fresh.primary, fresh.tiebreak, fresh.closest, fresh.distance)
            found, at = store.find(keys)
            if not found.all():  # more rows than the store holds: measure this run's directly
                return tool_rows(self.det, measure, object_ok, f, h, tool)
        primary, tiebreak, closest, distance = (c[at] for c in store.columns)
        return Candidates(f, tool, h, primary, tiebreak, closest, distance)

    @_locked
    def measure_along(self, cue: Cue, cells: Cells, params, name: str, values) -> list[np.ndarray]:
        """``measure`` at each of ``values`` of the cue's knob ``name`` (the others at
        ``params``), in the cue's one pass (``Cue.along``) when it has one; remembered
        like ``measure``'s, so that a run at one of the values measures nothing again."""
        at = [Overridden(params, name, v) for v in values]
        if not cue.windowed or cue.along is None or not at:
            return [self._measure(cue, cells, p) for p in at]
        stores = [self._store(cue, cells, p) for p in at]
        keys = stores[0].keys_of(cells)
        missing = [i for i, store in enumerate(stores) if not store.has(keys)]
        fresh = cue.along(cells, params, name, [values[i] for i in missing]) if missing else []
        if fresh is None:  # no one pass for this knob: value by value
            return [self._measure(cue, cells, p) for p in at]
        for i, out in zip(missing, fresh):
            stores[i].remember(keys, np.asarray(out, dtype=float))
        return [store.get(cue, cells, p) for store, p in zip(stores, at)]

    @_locked
    def measure(self, cue: Cue, cells: Cells, params) -> np.ndarray:
        return self._measure(cue, cells, params)

    def _store(self, cue: Cue, cells: Cells, params) -> CellValues:
        anchors, objects = cells.pairs.anchor.shape[1], cells.pairs.other.shape[1]
        return self._cells.get_or_make((cue.name, measured_knobs(params)),
                                       lambda: CellValues(anchors, objects, self.max_cells))

    def _measure(self, cue: Cue, cells: Cells, params) -> np.ndarray:
        """``cue.measure(cells, params)``, measuring only the cells not seen before
        (windowed cues; the others are quicker measured again)."""
        if not cue.windowed:
            return cue.measure(cells, params)
        return self._store(cue, cells, params).get(cue, cells, params)
