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
from .candidates import Candidates, hand_candidates, tool_candidates
from .cues import Cells, Pairs
from .detections import Detections
from .geometry import nearest
from .params import Params
from .runs import run_lengths
from .types import NONE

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
    #: what each round decided, as the arrays it decided with (``pair`` fills
    #: them; the literal loops of ``reference.py`` do not): ``explain`` reads them
    round1: Round | None = None
    round2: Round | None = None

    @property
    def top_labels(self) -> np.ndarray:
        """``[T]`` each track's label index: its belief's most likely (Alg. 1, line 38).
        Every reader of "what is this object" asks here."""
        return self.belief.argmax(axis=1) if len(self.belief) else np.empty(0, dtype=int)

    def label(self, labels, slot: int) -> str:
        """Track ``slot``'s label name (``labels``: the detections' label list)."""
        return labels[int(self.top_labels[slot])]


#: ``Round.verdict`` of a (row, object) cell that is no candidate (absent, or the tool itself)
NO_CANDIDATE = -2


@dataclass(frozen=True, eq=False)
class Round:
    """One round of Alg. 1 as it was decided: every candidate row's distances, the
    cues' verdict on each (row, object) cell, the choice per ``[frame, hand]``
    and the run lengths the K filter kept or dropped it by.

    ``verdict[r, t]``: ``cues.ADMITTED``, ``NO_CANDIDATE``, or the index in
    ``cues`` of the first active cue that refused the link (a cell beyond the
    distance threshold's reach is refused by the round's ``gate`` cue, the
    distance, unmeasured: the distance is ``candidates.primary``). What a cue
    measured where it refused, ``refused_value``, is kept for those cells only
    (``refused_at``: flat ``r * T + t``, ascending), not as a second table. ``run[f, h]``: the length of the run of frames
    in which the hand's link (round 2: its tool and target) stayed the same,
    the number K is compared with. The thresholds and K it was compared
    against are the run's ``Params``: a record holds what was measured and
    decided, and the evidence holds it to the parameters the user set.
    """

    number: int
    candidates: Candidates
    diagonal: float
    cues: tuple[str, ...]
    verdict: np.ndarray         # [R, T] int8
    refused_at: np.ndarray      # [M] flat cells a measured cue refused, ascending
    refused_value: np.ndarray   # [M] what it measured there
    chosen: np.ndarray          # [F, H] object slot, NONE: none admitted
    run: np.ndarray             # [F, H]

    def link(self, hand: int, obj: int, anchor: int | None = None) -> "Link":
        """The round's view of one possible link, over the frames it had a row:
        hand ``hand`` (round 2: holding tool slot ``anchor``) to object ``obj``."""
        c = self.candidates
        rows = c.hand == hand if anchor is None else (c.hand == hand) & (c.anchor == anchor)
        rows = np.flatnonzero(rows)
        frames = c.f[rows]
        cells = rows.astype(np.int64) * self.verdict.shape[1] + obj
        at = np.minimum(np.searchsorted(self.refused_at, cells), max(len(self.refused_at) - 1, 0))
        measured = self.refused_at[at] == cells if len(self.refused_at) else np.zeros(len(cells), dtype=bool)
        value = np.where(measured, self.refused_value[at] if len(self.refused_at) else np.nan, np.nan)
        return Link(frames, c.primary[rows, obj] / self.diagonal, self.verdict[rows, obj], value,
                    self.chosen[frames, hand] == obj)

    @property
    def gate(self) -> int:
        """The index in ``cues`` of the distance cue (the threshold's own)."""
        return next(i for i, name in enumerate(self.cues) if cue_registry.BY_NAME[name].gate)


@dataclass(frozen=True, eq=False)
class Link:
    """One candidate link frame by frame (``Round.link``): NaN distance where
    either box was missing; ``chosen``: the round picked it there."""

    frames: np.ndarray
    distance: np.ndarray   # × frame diagonal
    verdict: np.ndarray
    refused_value: np.ndarray
    chosen: np.ndarray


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


def pair_code(a, b, num_tracks: int):
    """One integer for an ordered pair of object slots: what the K2 and q runs are runs of."""
    return a * max(num_tracks, 1) + b


def round2_links(kept_object: np.ndarray, raw_target: np.ndarray, num_tracks: int) -> np.ndarray:
    """Round 2's links as one code per ``[frame, hand]`` (the hand's tool and its target):
    what the K2 filter keeps runs of."""
    return np.where(raw_target != NONE, pair_code(kept_object, raw_target, num_tracks), NONE)


def keep_runs(values: np.ndarray, min_length: int, lengths: np.ndarray | None = None) -> np.ndarray:
    """``values`` with cells outside runs of at least ``min_length`` set to -1
    (``lengths``: their ``run_lengths``, when already counted)."""
    lengths = run_lengths(values) if lengths is None else lengths
    return np.where((values != NONE) & (lengths >= min_length), values, NONE)


#: each round's distance threshold, the knob its distance cue (``gate``) admits by
THRESHOLD = {1: "hand_object_threshold", 2: "tool_object_threshold"}


def reach(threshold: float, diagonal: float) -> float:
    """How far (in pixels) the cues are measured for a distance ``threshold``: a hair
    beyond it, so that the distance cue itself still decides every boundary case."""
    return threshold * diagonal * (1 + 1e-9) + 1e-9


def pick(c: Candidates, admitted: np.ndarray) -> np.ndarray:
    """Per candidate row, the nearest object the cues admit (``admitted[..., r, t]``; leading
    axes: several admissions at once), NONE if none."""
    # the closest candidate when the cues admit it (the usual case), else the
    # closest admitted one: searched again only in those rows
    first = (admitted[..., np.arange(len(c)), np.maximum(c.closest, 0)] if admitted.shape[-1]
             else np.zeros(admitted.shape[:-1], dtype=bool))
    chosen = np.where(first & (c.closest != NONE), c.closest, NONE)
    redo = np.nonzero((chosen == NONE) & admitted.any(axis=-1))
    if len(redo[-1]):
        rows = redo[-1]
        chosen[redo] = nearest(np.where(admitted[redo], c.primary[rows], np.nan), c.tiebreak[rows], np.inf)[0]
    return chosen


def _choose(c: Candidates, pairs: Pairs, shape: tuple[int, int], params: Params, round: int,
            threshold: float, values: cue_registry.Values, memo: PairingMemo | None):
    """The nearest admitted object per ``[frame, hand]``, the nearest distance
    (admitted or not) and the cues' verdict on every candidate cell; registers
    the cue values of the reported links (the chosen object, else the nearest)
    in ``values``.

    The cues run only on cells within reach of the distance threshold (a
    hair beyond it, so that the distance cue itself still decides every
    boundary case): the distances are needed for the nearest-object order
    anyway, and far fewer cells remain for the windowed cues.
    """
    within = c.primary <= reach(threshold, pairs.diagonal)  # NaN (no candidate) compares False
    r, t = np.nonzero(within)
    round_cues = cue_registry.of_round(round)
    gate = next(i for i, cue in enumerate(round_cues) if cue.gate)
    verdict = np.where(np.isnan(c.primary), NO_CANDIDATE, gate).astype(np.int8)
    verdicts = cue_registry.admit(Cells(pairs, c.f[r], c.anchor[r], t), params, round,
                                  memo.measure if memo else None)
    verdict[r, t] = verdicts.refused_by
    refused = np.flatnonzero(verdicts.refused_by != cue_registry.ADMITTED)  # np.nonzero's order: ascending cells
    refused_at, refused_value = r[refused].astype(np.int64) * c.primary.shape[1] + t[refused], verdicts.value[refused]
    chosen = pick(c, verdict == cue_registry.ADMITTED)
    shown = np.where(chosen != NONE, chosen, c.closest)
    rep = np.flatnonzero(shown != NONE)
    report = Cells(pairs, c.f[rep], c.anchor[rep], shown[rep])
    for cue in cue_registry.of_round(round):
        values.add(cue, report, (c.f[rep], c.hand[rep]), params)
    out, distance = np.full(shape, NONE), np.full(shape, np.nan)
    out[c.f, c.hand], distance[c.f, c.hand] = chosen, c.distance
    return out, distance, verdict, refused_at, refused_value


def _round(number: int, c: Candidates, diagonal: float, chosen: np.ndarray, decided: list,
           run: np.ndarray) -> Round:
    verdict, refused_at, refused_value = decided
    return Round(number, c, diagonal, tuple(cue.name for cue in cue_registry.of_round(number)),
                 verdict, refused_at, refused_value, chosen, run)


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
    raw_object, hand_distance, *decided1 = _choose(near, round1, (F, H), params, 1, getattr(params, THRESHOLD[1]),
                                                   values, memo)
    object_run = run_lengths(raw_object)
    kept_object = keep_runs(raw_object, params.k1, object_run)  # lines 11-16
    first = _round(1, near, det.clip.diagonal, raw_object, decided1, object_run)

    # Round 2: nearest admitted other object to each held tool (lines 17-28).
    near = (memo.tool_candidates if memo else partial(tool_candidates, det))(params.distance, object_ok, kept_object)
    round2 = cue_pairs(det, 2, hand_ok, object_ok, make_pairs)
    raw_target, tool_distance, *decided2 = _choose(near, round2, (F, H), params, 2, getattr(params, THRESHOLD[2]),
                                                   values, memo)
    triple = round2_links(kept_object, raw_target, T)
    triple_run = run_lengths(triple)
    kept_triple = keep_runs(triple, params.k2, triple_run)  # lines 30-35
    kept_target = np.where(kept_triple != NONE, raw_target, NONE)
    second = _round(2, near, det.clip.diagonal, raw_target, decided2, triple_run)

    belief, paired_track = normalise_beliefs(det, kept_object, kept_target)
    return Pairing(raw_object, kept_object, raw_target, kept_target,
                   hand_distance, tool_distance, belief, paired_track, values, first, second)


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
