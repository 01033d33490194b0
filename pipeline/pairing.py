"""Alg. 1 — pair hands with objects, then held tools with the objects they act on.

Vectorised over frames: each round is one distance tensor ``[frame, hand,
object]`` and one run-length filter. ``reference.py`` holds the literal
per-frame loops this must agree with.

Reading of the K filters (docs/pipeline.md): a pair at frame f is kept when f
lies inside a run of at least K consecutive frames in which the hand is paired
with the *same* object (round 2: the same tool and the same acted-on object).
The pseudocode's "consecutive K frames starting from f", read literally,
would also drop the last K-1 frames of every run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .detections import Detections
from .geometry import box_distance, centre_distance, nearest
from .params import Params

NONE = -1


@dataclass(frozen=True, eq=False)
class Pairing:
    """Round 1 and round 2 as ``[frame, hand]`` arrays of object slots (-1: none).

    ``target`` pairs are (hand, tool = ``kept_object``, target). ``belief`` is
    the time-normalised label distribution of every track (over the frames in
    which it is part of a kept pair when it ever is, else over all its frames).
    """

    raw_object: np.ndarray
    kept_object: np.ndarray
    raw_target: np.ndarray
    kept_target: np.ndarray
    hand_distance: np.ndarray
    tool_distance: np.ndarray
    belief: np.ndarray
    paired_track: np.ndarray


def usable(det: Detections, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Presence masks after the score filters: ``[frame, hand]``, ``[frame, object]``."""
    with np.errstate(invalid="ignore"):  # NaN (absent) compares False: not usable
        return det.hand_score >= params.min_hand_score, det.object_score >= params.min_object_score


def run_lengths(values: np.ndarray) -> np.ndarray:
    """For each cell of ``[frame, column]``, the length of its run of equal values."""
    F, N = values.shape
    if F == 0 or N == 0:
        return np.zeros_like(values)
    flat = values.T.reshape(-1)
    starts = np.ones(flat.shape, dtype=bool)
    starts[1:] = flat[1:] != flat[:-1]
    starts[::F] = True
    run_id = np.cumsum(starts) - 1
    return np.bincount(run_id)[run_id].reshape(N, F).T


def keep_runs(values: np.ndarray, min_length: int) -> np.ndarray:
    """``values`` with cells outside runs of at least ``min_length`` set to -1."""
    return np.where((values != NONE) & (run_lengths(values) >= min_length), values, NONE)


def pair(det: Detections, params: Params) -> Pairing:
    hand_ok, object_ok = usable(det, params)
    diag = det.clip.diagonal
    F, H, T = det.num_frames, len(det.hands), len(det.tracks)

    # Round 1: nearest object to each hand (Alg. 1, lines 4-9).
    valid = hand_ok[:, :, None] & object_ok[:, None, :]
    hb, ob = det.hand_box[:, :, None, :], det.object_box[:, None, :, :]
    primary = np.where(valid, box_distance(hb, ob, params.distance), np.nan)
    tiebreak = centre_distance(hb, ob)
    raw_object, hand_distance = nearest(primary, tiebreak, params.hand_object_threshold * diag)
    kept_object = keep_runs(raw_object, params.k1)  # lines 11-16

    # Round 2: nearest other object to each held tool (lines 17-28).
    held = kept_object != NONE
    tool_box = (np.take_along_axis(det.object_box, np.maximum(kept_object, 0)[:, :, None], axis=1)
                if T else np.full((F, H, 4), np.nan))
    tb = tool_box[:, :, None, :]
    not_tool = np.arange(T)[None, None, :] != kept_object[:, :, None]
    valid2 = held[:, :, None] & object_ok[:, None, :] & not_tool
    primary2 = np.where(valid2, box_distance(tb, ob, params.distance), np.nan)
    raw_target, tool_distance = nearest(primary2, centre_distance(tb, ob),
                                        params.tool_object_threshold * diag)
    triple = np.where(raw_target != NONE, kept_object * max(T, 1) + raw_target, NONE)
    kept_triple = keep_runs(triple, params.k2)  # lines 30-35
    kept_target = np.where(kept_triple != NONE, raw_target, NONE)

    belief, paired_track = normalise_beliefs(det, kept_object, kept_target)
    return Pairing(raw_object, kept_object, raw_target, kept_target,
                   hand_distance, tool_distance, belief, paired_track)


def normalise_beliefs(det: Detections, kept_object: np.ndarray,
                      kept_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Alg. 1 lines 36-39: sum each track's label beliefs over time, normalise."""
    F, T = det.num_frames, len(det.tracks)
    in_pair = np.zeros((F, T + 1), dtype=bool)
    rows = np.arange(F)[:, None]
    in_pair[rows, kept_object + 1] = True
    in_pair[rows, kept_target + 1] = True
    in_pair = in_pair[:, 1:]
    paired_track = in_pair.any(axis=0)
    weights = np.where(paired_track[None, :], in_pair, det.object_present).astype(float)
    sums = np.einsum("ft,ftl->tl", weights, det.object_probs_filled)
    totals = sums.sum(axis=1, keepdims=True)
    uniform = np.full_like(sums, 1.0 / max(len(det.labels), 1))
    belief = np.where(totals > 0, sums / np.where(totals > 0, totals, 1.0), uniform)
    return belief, paired_track
