"""Identities over frames for imported boxes that carry none (persons, objects).

``collabviz detect``'s IoU tracker (``pipeline/perception/tracking.py``)
predicts each box at constant velocity and needs the new box to overlap the
prediction. Imported boxes break both: a spoon 10 px wide stirring back and
forth, missed for two frames, comes back beside its predicted box, not over
it; a person's box from OpenPose keypoints stretches and shrinks as an arm
reaches out and back. Either becomes two tracks, and one stirring or one
handover becomes two. Matching each box to the nearest last box, by centre distance relative to the box's size, keeps them, and the
optimal assignment (the same ``tracking.assign``) keeps two neighbours apart.

``track`` runs the tracker over a whole clip at once. Most frames of a clip
are easy: the same boxes as the frame before, each nearest to its own last
box. For those the optimal assignment is known without solving it (below),
so they are decided for all frames in one numpy pass. A frame after a gap
(a box missed for a frame or two) is decided on its own, still without the
solver when each box is plainly nearest its own track (``update_easy``); only
the rest (a box appears, or two are near each other) is solved. The ids are
the same as frame-by-frame ``update`` (tests/test_import_fast.py).
"""

from __future__ import annotations

import numpy as np

#: how much nearer a box's own last box must be than any other, and than ``max_shift``, for the
#: solver's answer to be known without solving (guards against floating-point ties)
_MARGIN = 1e-9


def _cost(boxes: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Centre distance relative to the larger box's diagonal; ``[..., n, m]`` for ``[..., n, 4]`` × ``[..., m, 4]``."""
    from pipeline.geometry import centre_distance
    diag = lambda b: np.hypot(b[..., 2] - b[..., 0], b[..., 3] - b[..., 1])  # noqa: E731
    shift = centre_distance(boxes[..., :, None, :], last[..., None, :, :])
    scale = np.maximum(np.maximum(diag(boxes)[..., :, None], diag(last)[..., None, :]), 1e-9)
    return shift / scale


class NearestTracker:
    """Track ids for boxes that carry none, frame by frame: the live track whose last box is nearest, centre to centre, within ``max_shift`` of the
    larger box's diagonal (the optimal assignment per frame, ``tracking.assign``);
    a track lives ``max_age`` frames unseen. ``update`` returns ids in the boxes' order."""

    def __init__(self, max_shift: float = 1.0, max_age: int = 15):
        self.max_shift, self.max_age = max_shift, max_age
        self.boxes = np.zeros((0, 4))
        self.ids = np.zeros(0, dtype=int)
        self.missed = np.zeros(0, dtype=int)
        self.next_id = 0

    def update(self, boxes: np.ndarray) -> list[int]:
        from pipeline.perception.tracking import assign
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        cost = _cost(boxes, self.boxes)
        ids = np.full(len(boxes), -1)
        for d, t in assign(cost, self.max_shift):
            ids[d] = self.ids[t]
            self.boxes[t], self.missed[t] = boxes[d], -1
        self.missed += 1
        alive = self.missed <= self.max_age
        new = ids < 0
        ids[new] = np.arange(self.next_id, self.next_id + new.sum())
        self.next_id += int(new.sum())
        self.boxes = np.concatenate([self.boxes[alive], boxes[new]])
        self.ids = np.concatenate([self.ids[alive], ids[new]])
        self.missed = np.concatenate([self.missed[alive], np.zeros(int(new.sum()), dtype=int)])
        return ids.tolist()

    def update_easy(self, boxes: np.ndarray) -> list[int] | None:
        """``update``'s answer without the solver when every box's nearest track is a different
        one, nearer than any other by ``_MARGIN`` and within ``max_shift`` (``easy_matches``
        says why that is the optimal assignment), else None and nothing changed."""
        n, m = len(boxes), len(self.ids)
        if not 0 < n <= m:
            return None
        cost = _cost(boxes, self.boxes)
        t = cost.argmin(axis=1)
        best = cost[np.arange(n), t]
        if m > 1:
            second = np.partition(cost, 1, axis=1)[:, 1]
            if (second - best <= _MARGIN).any():
                return None
        if (best >= self.max_shift - _MARGIN).any() or np.bincount(t, minlength=m).max() > 1:
            return None
        ids = self.ids[t]
        self.boxes[t], self.missed[t] = boxes, -1
        self.missed += 1
        alive = self.missed <= self.max_age
        self.boxes, self.ids, self.missed = self.boxes[alive], self.ids[alive], self.missed[alive]
        return ids.tolist()

    def carry(self, boxes: np.ndarray, ids: np.ndarray) -> None:
        """The state ``update`` leaves after a frame whose every box matched a track and every
        track a box: exactly these boxes, none missed."""
        self.boxes, self.ids = boxes.copy(), ids.copy()   # ``update`` writes into its own
        self.missed = np.zeros(len(ids), dtype=int)


def easy_matches(boxes: np.ndarray, starts: np.ndarray, max_shift: float) -> np.ndarray:
    """For each frame (boxes ``starts[f]:starts[f + 1]`` of ``boxes``), the index within the
    previous frame of each box's match when the frame is easy, else -1 for the whole frame.

    Easy: as many boxes as the frame before, and the nearest previous box of each box
    (``_cost``) is a different one, nearer than every other by ``_MARGIN`` and within
    ``max_shift``. Then that matching is the one optimal assignment: its cost is the sum
    of every row's minimum, which no other matching reaches (each differs in some row,
    at a higher cost, and leaving a pair unmatched costs ``max_shift``, more than any
    row's minimum). So ``tracking.assign`` would return it, if the tracks are exactly
    the previous frame's boxes (``track`` checks that)."""
    counts = np.diff(starts)
    out = np.full(len(boxes), -1, dtype=np.intp)
    same = np.flatnonzero((counts[1:] == counts[:-1]) & (counts[1:] > 0)) + 1   # frames like the one before
    for n in np.unique(counts[same]):
        frames = same[counts[same] == n]
        rows = starts[frames][:, None] + np.arange(n)              # [k, n] box indices of each frame
        cur, prev = boxes[rows], boxes[rows - n]                   # the previous frame has n boxes too
        cost = _cost(cur, prev)                                    # [k, n, n]
        order = np.argsort(cost, axis=2, kind="stable")
        best = np.take_along_axis(cost, order[..., :1], axis=2)[..., 0]
        second = (np.take_along_axis(cost, order[..., 1:2], axis=2)[..., 0] if n > 1
                  else np.full(best.shape, np.inf))
        match = order[..., 0]
        distinct = (np.sort(match, axis=1) == np.arange(n)).all(axis=1)
        easy = distinct & (best < max_shift - _MARGIN).all(axis=1) & (second - best > _MARGIN).all(axis=1)
        out[rows[easy]] = match[easy]
    return out


def track(boxes: np.ndarray, starts: np.ndarray, tracker: NearestTracker | None = None) -> np.ndarray:
    """``tracker.update`` over every frame (boxes ``starts[f]:starts[f + 1]``), in order: the
    same ids, with the easy frames (``easy_matches``) decided without the solver."""
    tracker = tracker or NearestTracker()
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    easy = easy_matches(boxes, starts, tracker.max_shift)
    ids = np.empty(len(boxes), dtype=int)
    clean = False   # the tracker holds exactly the previous frame's boxes, none missed
    for f in range(len(starts) - 1):
        a, b = int(starts[f]), int(starts[f + 1])
        if clean and b > a and easy[a] >= 0:
            ids[a:b] = ids[a - (b - a) + easy[a:b]]
            tracker.carry(boxes[a:b], ids[a:b])
            continue
        found = tracker.update_easy(boxes[a:b])
        ids[a:b] = tracker.update(boxes[a:b]) if found is None else found
        clean = not tracker.missed.any() and len(tracker.ids) == b - a
    return ids
