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
are easy: each box plainly nearest its own track's last box. For those the
optimal assignment is known without solving it (``easy_matches`` says why).
Frames with the same boxes as the frame before are decided for the whole clip
in one numpy pass; a run of frames with a box missed here and there (a track's
last box then comes from a few frames back) in one pass of numpy per window
(``_easy_prefix``: 18,000 frames of 12 objects took 1.8 s with only the first,
0.25 s with both). Only the rest (a box appears, or two are near each other) is
solved, with the tracker's rows in ``update``'s order, since the solver breaks an
exact tie by it. The ids are the same as frame-by-frame ``update``
(tests/test_import_fast.py).
"""

from __future__ import annotations

import numpy as np

#: how much nearer a box's own last box must be than any other, and than ``max_shift``, for the
#: solver's answer to be known without solving (guards against floating-point ties)
_MARGIN = 1e-9


def _cost(boxes: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Centre distance relative to the larger box's diagonal; ``[..., n, m]`` for ``[..., n, 4]`` × ``[..., m, 4]``."""
    return _cost_of(*_shape(boxes), *_shape(last))


def _shape(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What ``_cost`` reads of boxes: their centres and diagonals."""
    from pipeline.boxes import centres, diagonals
    return centres(boxes), diagonals(boxes)


def _cost_of(centre: np.ndarray, diagonal: np.ndarray, last_centre: np.ndarray,
             last_diagonal: np.ndarray) -> np.ndarray:
    """``_cost`` from ``_shape``s (``[..., n, 2]``, ``[..., n]`` × ``[..., m, 2]``, ``[..., m]``): a
    window works out each state's once, not once for every box compared with it."""
    dx = centre[..., :, None, 0] - last_centre[..., None, :, 0]
    dy = centre[..., :, None, 1] - last_centre[..., None, :, 1]
    scale = np.maximum(np.maximum(diagonal[..., :, None], last_diagonal[..., None, :]), 1e-9)
    return np.sqrt(dx * dx + dy * dy) / scale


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

    def carry(self, boxes: np.ndarray, rows: np.ndarray) -> None:
        """The state ``update`` leaves after a frame whose every box matched a track and every
        track a box, from one where none was missed: box ``i`` in row ``rows[i]`` (its
        track's). The rows keep their order, as ``update``'s do: the solver breaks an exact
        tie by it."""
        self.boxes[rows] = boxes          # the tracker's own array (``update`` makes a new one)

    def rows_of(self, ids: np.ndarray) -> np.ndarray:
        """The row of each of these tracks (every one of them alive)."""
        order = np.argsort(self.ids)
        return order[np.searchsorted(self.ids, ids, sorter=order)]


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


#: frames a window of ``track`` starts with after a frame it could not decide, and at most
#: (a window doubles while its frames are all easy); boxes x tracks it holds at once at most
_FIRST_WINDOW, _MOST_WINDOW, _MOST_CELLS = 16, 1024, 1 << 19
#: rounds of the guess a window's ids start from (``_easy_prefix``)
_ROUNDS = 4


def _states(tracker: NearestTracker, mine: np.ndarray, frame: np.ndarray, track_of: np.ndarray,
            frames: int) -> tuple[np.ndarray, np.ndarray]:
    """The state ``update_easy`` would hold before each of ``frames`` frames and after the
    last (``[frames + 1, K, 4]`` each track's last box, ``[frames + 1, K]`` its frames
    missed), were box ``i`` (of window frame ``frame[i]``) matched to track ``track_of[i]``."""
    K = len(tracker.ids)
    seen = np.full((frames + 1, K), -1)                              # row 1 + w: the box seen at frame w
    seen[frame + 1, track_of] = np.arange(len(mine))
    last = np.maximum.accumulate(seen, axis=0)                       # row w: the last box before frame w
    at = np.maximum.accumulate(np.where(seen >= 0, np.arange(-1, frames)[:, None], -1), axis=0)
    w = np.arange(frames + 1)[:, None]
    missed = np.where(at >= 0, w - at - 1, tracker.missed[None] + w)
    return np.where((last >= 0)[..., None], mine[np.maximum(last, 0)], tracker.boxes[None]), missed


def _easy_prefix(tracker: NearestTracker, boxes: np.ndarray, starts: np.ndarray) -> tuple[int, np.ndarray]:
    """How many of the frames ``starts`` describes (boxes ``starts[w]:starts[w + 1]``) in a row
    ``update_easy`` decides from ``tracker``'s state, and the index in ``tracker.ids`` of each
    of their boxes' tracks; ``tracker`` is left as ``update_easy`` would leave it.

    A frame's state is each track's last box before it, which depends on the frames before:
    so the tracks are guessed (each box's nearest at the window's start), the states the
    guess implies built for every frame at once (``_states``), each box's nearest track
    found against its frame's, and the guess replaced by those, a few rounds. A frame whose
    earlier frames were guessed right has its true state, so the frames decided are the
    run from the first in which every box's nearest track is the guessed one and
    ``update_easy``'s conditions hold (distinct, so no more boxes than tracks alive; nearer
    than any other by ``_MARGIN``; within ``max_shift``); an empty frame only ages the
    tracks, as ``update`` does."""
    K, W = len(tracker.ids), len(starts) - 1
    a = int(starts[0])
    mine = boxes[a:int(starts[-1])]
    if K == 0 or W == 0:
        return 0, np.zeros(0, dtype=np.intp)
    if not len(mine):                                                # empty frames only age the tracks
        missed = tracker.missed + W
        keep = missed <= tracker.max_age
        tracker.boxes, tracker.ids, tracker.missed = tracker.boxes[keep], tracker.ids[keep], missed[keep]
        return W, np.zeros(0, dtype=np.intp)
    counts = np.diff(starts)
    frame = np.repeat(np.arange(W), counts)                          # the window frame of each box
    centre, diagonal = _shape(mine)
    guess = _cost_of(centre, diagonal, *_shape(tracker.boxes)).argmin(axis=1)
    for _ in range(_ROUNDS):
        state, missed = _states(tracker, mine, frame, guess, W)
        alive = missed <= tracker.max_age
        state_centre, state_diagonal = _shape(state)
        cost = _cost_of(centre[:, None], diagonal[:, None], state_centre[frame], state_diagonal[frame])[:, 0, :]
        cost[~alive[frame]] = np.inf
        nearest = cost.argmin(axis=1)
        best = cost[np.arange(len(mine)), nearest]
        second = np.partition(cost, 1, axis=1)[:, 1] if K > 1 else np.full(len(mine), np.inf)
        with np.errstate(invalid="ignore"):   # every track dead: inf - inf, refused either way
            bad = ~((best < tracker.max_shift - _MARGIN) & (second - best > _MARGIN) & (nearest == guess))
        pairs = np.sort(frame * K + nearest)
        shared = pairs[1:][np.diff(pairs) == 0] // K                  # frames with two boxes on one track
        ok = (np.bincount(frame, weights=bad, minlength=W) == 0)
        ok[shared] = False
        ok |= counts == 0
        done = W if ok.all() else int(np.argmin(ok))
        wrong = nearest != guess
        if done == W or not wrong.any() or done < frame[np.argmax(wrong)]:
            break   # ``done`` is where the true states fail, not where the guess went wrong
        guess = nearest
    keep = missed[done] <= tracker.max_age
    tracker.boxes, tracker.ids, tracker.missed = state[done][keep], tracker.ids[keep], missed[done][keep]
    return done, nearest[:int(starts[done]) - a]


def track(boxes: np.ndarray, starts: np.ndarray, tracker: NearestTracker | None = None) -> np.ndarray:
    """``tracker.update`` over every frame (boxes ``starts[f]:starts[f + 1]``), in order: the
    same ids. A frame like the one before while the tracker holds exactly that frame's boxes
    is decided from ``easy_matches``; otherwise a window of the frames from it that
    ``update_easy`` would decide is decided at once (``_easy_prefix``: a box missed for a
    frame or two), and a frame it would not is decided on its own, by ``update_easy`` or
    else the solver (``update``)."""
    tracker = tracker or NearestTracker()
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    starts = np.asarray(starts)
    easy = easy_matches(boxes, starts, tracker.max_shift)
    ids = np.empty(len(boxes), dtype=int)
    F, f, window = len(starts) - 1, 0, _FIRST_WINDOW
    clean = False   # the tracker holds exactly the previous frame's boxes, none missed
    rows = None     # then: the tracker's row of each of them
    while f < F:
        a, b = int(starts[f]), int(starts[f + 1])
        if clean and b > a and easy[a] >= 0:
            before = a - (b - a) + easy[a:b]
            if rows is None:
                rows = tracker.rows_of(ids[a - (b - a):a])
            ids[a:b], rows = ids[before], rows[easy[a:b]]
            tracker.carry(boxes[a:b], rows)
            f += 1
            continue
        rows = None
        known, done, track_of = tracker.ids, 0, None
        if not (clean and b - a == len(tracker.ids)):   # as many boxes as the tracker's, not easy: the solver's
            most = int(np.searchsorted(starts, a + _MOST_CELLS // max(len(known), 1), side="right")) - 1
            end = min(F, f + window, max(f + 1, most))   # at most _MOST_CELLS boxes x tracks, at least a frame
            done, track_of = _easy_prefix(tracker, boxes, starts[f:end + 1])
        if done:
            ids[a:int(starts[f + done])] = known[track_of]
            f += done
            window = min(2 * window, _MOST_WINDOW)
        else:
            found = tracker.update_easy(boxes[a:b])
            ids[a:b] = tracker.update(boxes[a:b]) if found is None else found
            f, window = f + 1, _FIRST_WINDOW
        clean = not tracker.missed.any() and len(tracker.ids) == int(starts[f] - starts[f - 1])
    return ids
