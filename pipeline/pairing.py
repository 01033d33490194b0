"""Alg. 1 — pair hands with objects, then held tools with the objects they act on.

Vectorised over frames: each round is one distance table (a row per usable
hand, or held tool, per frame: ``candidates.py``, against every object) and
one run-length filter. ``reference.py`` holds the literal
per-frame loops this must agree with.

Reading of the K filters (docs/pipeline.md): a pair at frame f is kept when f
lies inside a run of at least K consecutive frames in which the hand is paired
with the *same* object (round 2: the same tool and the same acted-on object).
The pseudocode's "consecutive K frames starting from f", read literally,
would also drop the last K-1 frames of every run.

Which objects a hand (round 1) or a held tool (round 2) may pair with is
decided by the *cues* (``pipeline/cues/``): the papers' box distance within
a threshold, and, when a preset or the user turns them on, further contact
evidence (co-motion, tool motion, overlap, a detector's own contact state). Among the admitted objects the
nearest by box distance wins, so with only the distance cue this is the
papers' rule exactly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from . import cues as cue_registry
from .candidates import NONE, Candidates, hand_candidates, tool_candidates
from .cues import Cells, Pairs
from .detections import Detections
from .geometry import nearest
from .params import Params

if TYPE_CHECKING:
    from .memo import PairingMemo


@dataclass(frozen=True, eq=False)
class Pairing:
    """Round 1 and round 2 as ``[frame, hand]`` arrays of object slots (-1: none).

    ``target`` pairs are (hand, tool = ``kept_object``, target). ``belief`` is
    the time-normalised label distribution of every track (over the frames in
    which it is part of a kept pair when it ever is, else over all its frames).

    ``cues`` maps every cue's name to its value ``[frame, hand]``: round 1
    cues between the hand and its round 1 object (its nearest object when
    unpaired), round 2 cues between the hand's kept tool and its round 2
    target (the tool's nearest other object when unpaired); NaN where there is
    none. Values are measured whether or not the cue is active, when first
    read (``cues.Values``).
    """

    raw_object: np.ndarray
    kept_object: np.ndarray
    raw_target: np.ndarray
    kept_target: np.ndarray
    hand_distance: np.ndarray
    tool_distance: np.ndarray
    belief: np.ndarray
    paired_track: np.ndarray
    cues: Mapping[str, np.ndarray] = field(default_factory=dict)


def usable(det: Detections, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Presence masks after the score filters: ``[frame, hand]``, ``[frame, object]``."""
    with np.errstate(invalid="ignore"):  # NaN (absent) compares False: not usable
        return det.hand_score >= params.min_hand_score, det.object_score >= params.min_object_score


def cue_pairs(det: Detections, round: int, hand_ok: np.ndarray, object_ok: np.ndarray, make=Pairs) -> Pairs:
    """What a round's cues measure between: round 1 the hands (with their
    detector's contact states) and the objects, round 2 the objects as held
    tools and the objects they may act on. ``make``: ``Pairs`` or a memo's."""
    if round == 1:
        return make(det.hand_box, hand_ok, det.object_box, object_ok, det.clip.diagonal, det.clip.fps,
                    det.hand_contact)
    return make(det.object_box, object_ok, det.object_box, object_ok, det.clip.diagonal, det.clip.fps)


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


def _choose(c: Candidates, pairs: Pairs, shape: tuple[int, int], params: Params, round: int,
            threshold: float, values: cue_registry.Values, memo: PairingMemo | None):
    """The nearest admitted object per ``[frame, hand]`` and the nearest distance
    (admitted or not); registers the cue values of the reported links (the
    chosen object, else the nearest) in ``values``.

    The cues run only on cells within reach of the distance threshold (a
    hair beyond it, so that the distance cue itself still decides every
    boundary case): the distances are needed for the nearest-object order
    anyway, and far fewer cells remain for the windowed cues.
    """
    reach = threshold * pairs.diagonal * (1 + 1e-9) + 1e-9
    r, t = np.nonzero(c.primary <= reach)  # NaN (no candidate) compares False
    admitted = np.zeros(c.primary.shape, dtype=bool)
    admitted[r, t] = cue_registry.admit(Cells(pairs, c.f[r], c.anchor[r], t), params, round,
                                        memo.measure if memo else None)
    # the closest candidate when the cues admit it (the usual case), else the
    # closest admitted one: searched again only in those rows
    first = (admitted[np.arange(len(c)), np.maximum(c.closest, 0)] if admitted.shape[-1]
             else np.zeros(len(c), dtype=bool))
    chosen = np.where(first & (c.closest != NONE), c.closest, NONE)
    redo = np.flatnonzero((chosen == NONE) & admitted.any(axis=-1))
    if len(redo):
        chosen[redo] = nearest(np.where(admitted[redo], c.primary[redo], np.nan), c.tiebreak[redo], np.inf)[0]
    shown = np.where(chosen != NONE, chosen, c.closest)
    rep = np.flatnonzero(shown != NONE)
    report = Cells(pairs, c.f[rep], c.anchor[rep], shown[rep])
    for cue in cue_registry.of_round(round):
        values.add(cue, report, (c.f[rep], c.hand[rep]), params)
    out, distance = np.full(shape, NONE), np.full(shape, np.nan)
    out[c.f, c.hand], distance[c.f, c.hand] = chosen, c.distance
    return out, distance


def pair(det: Detections, params: Params, memo: PairingMemo | None = None) -> Pairing:
    """Alg. 1. ``memo`` (one per clip) remembers what thresholds and K do not
    change, for a panel that re-runs the same clip; the result is the same."""
    hand_ok, object_ok = usable(det, params)
    F, H, T = det.num_frames, len(det.hands), len(det.tracks)
    values = cue_registry.Values((F, H), memo.measure if memo else None)

    # Round 1: nearest admitted object to each hand (Alg. 1, lines 4-9).
    near = (memo.hand_candidates if memo else partial(hand_candidates, det))(params.distance, hand_ok, object_ok)
    make_pairs = memo.pairs if memo else Pairs
    round1 = cue_pairs(det, 1, hand_ok, object_ok, make_pairs)
    raw_object, hand_distance = _choose(near, round1, (F, H), params, 1, params.hand_object_threshold,
                                        values, memo)
    kept_object = keep_runs(raw_object, params.k1)  # lines 11-16

    # Round 2: nearest admitted other object to each held tool (lines 17-28).
    near = (memo.tool_candidates if memo else partial(tool_candidates, det))(params.distance, object_ok, kept_object)
    round2 = cue_pairs(det, 2, hand_ok, object_ok, make_pairs)
    raw_target, tool_distance = _choose(near, round2, (F, H), params, 2, params.tool_object_threshold,
                                        values, memo)
    triple = np.where(raw_target != NONE, kept_object * max(T, 1) + raw_target, NONE)
    kept_triple = keep_runs(triple, params.k2)  # lines 30-35
    kept_target = np.where(kept_triple != NONE, raw_target, NONE)

    belief, paired_track = normalise_beliefs(det, kept_object, kept_target)
    return Pairing(raw_object, kept_object, raw_target, kept_target,
                   hand_distance, tool_distance, belief, paired_track, values)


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
