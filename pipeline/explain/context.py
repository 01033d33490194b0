"""One result, as the evidence reads it: names for slots, and the stages' own records.

The evidence never re-applies a rule. It reads what each stage decided
(``Pairing.round1``/``round2``: distances, the cues' verdicts, the runs K
was compared with; ``Result.found``: Alg. 2's masks and runs) and shows those
numbers with the comparison they were decided by.
"""

from __future__ import annotations

import numpy as np

from .. import cues as cue_registry
from ..boxes import centres
from ..interactions import Found
from ..pairing import Round
from ..result import Result
from ..sentences import Told

#: An object whose centre stays within this fraction of the frame diagonal of
#: where it was while linked counts as "never moved" (detector jitter is below it).
STILL = 0.01


class NoDecisions(ValueError):
    """The result came from stages that keep no record of their decisions (the literal loops)."""


class Names:
    """How the evidence names a result's hands and object slots (as the sentences spell them)."""

    def __init__(self, result: Result):
        self.r = result
        self.det, self.p, self.params = result.detections, result.pairing, result.params
        self.hand_tokens = [h.token for h in self.det.hands]

    def label(self, slot: int) -> str:
        """The slot's label as the sentences name it: its belief's top label (Alg. 1, line 38)."""
        return self.p.label(self.det.labels, slot)

    def obj(self, slot: int) -> str:
        return f"{self.label(slot).replace(' ', '_')}_{self.det.tracks[slot]}"

    def slot_of_track(self, track: int | None) -> int | None:
        return None if track is None else self.det.tracks.index(track)

    def hand_slot(self, hand) -> int:
        return self.det.hands.index(hand)


class Context(Names):
    """``Names`` and the stages' records of one result."""

    def __init__(self, result: Result):
        super().__init__(result)
        if self.p.round1 is None or self.p.round2 is None or result.found is None or result.told is None:
            raise NoDecisions("this result carries no record of its stages' decisions (explain a result of "
                              "pipeline.run or Incremental.run, not of the reference loops)")
        self.round1: Round = self.p.round1
        self.round2: Round = self.p.round2
        self.found: Found = result.found
        self.told: list[Told] = result.told
        self.diag = self.det.clip.diagonal
        self.cues = self.p.cues  # measured when a sentence's text first reads them, not all up front
        self.aligned = result.actions.aligned(self.det.labels)

    # the parameters each stage's numbers are held to (the user's, not the record's)
    def threshold(self, rnd: Round) -> float:
        return self.params.hand_object_threshold if rnd.number == 1 else self.params.tool_object_threshold

    def k(self, rnd: Round) -> int:
        return self.params.k1 if rnd.number == 1 else self.params.k2

    def q(self, two_persons: bool) -> tuple[str, int]:
        return ("q1", self.params.q1) if two_persons else ("q2", self.params.q2)

    # the one cue of the explanation's own (not a stage): did a linked object move?
    def moved(self, t: int, frames: np.ndarray) -> float:
        """How far object t's centre strays from its median position over ``frames``, × diagonal."""
        boxes = self.det.object_box[frames, t]
        boxes = boxes[~np.isnan(boxes).any(axis=1)]
        if not len(boxes):
            return 0.0
        c = centres(boxes)
        return float(np.max(np.hypot(*(c - np.median(c, axis=0)).T)) / self.diag)

    def cue_text(self, h: int, frames: np.ndarray) -> str:
        """What the contact cues measured on a hand's reported link over ``frames``."""
        parts = []
        for name, values in sorted(self.cues.items()):
            v = np.asarray(values, dtype=float)
            if v.ndim != 2 or v.shape[0] <= frames.max(initial=-1) or v.shape[1] <= h:
                continue
            col = v[frames, h]
            col = col[np.isfinite(col)]
            if len(col):
                parts.append(f"{name} {cue_range(name, col)}")
        return ("; cues: " + ", ".join(parts)) if parts else ""


def cue_range(name: str, values: np.ndarray) -> str:
    """A cue's finite values over some frames: the states seen for a categorical
    cue (``detector_contact`` P, O), else the range."""
    states = cue_registry.BY_NAME[name].states if name in cue_registry.BY_NAME else None
    if states is not None:
        return "/".join(states[int(v)] for v in np.unique(values))
    return f"{values.min():.3g}–{values.max():.3g}"


def cue_values(name: str, values: np.ndarray) -> str:
    """What a cue saw where it refused: its states, or its range; NaN is "no value"."""
    finite = values[np.isfinite(values)]
    seen = ("state " if cue_registry.BY_NAME[name].states is not None else "") + cue_range(name, finite) \
        if len(finite) else ""
    none = f"{len(values) - len(finite)} without a value" if len(finite) < len(values) else ""
    return ", ".join(x for x in (seen, none) if x)


def at_most(value: float, bound: float) -> str:
    """The comparison sign the evidence prints: the same test its ``passed`` makes."""
    return "≤" if value <= bound else ">"


def at_least(value: float, bound: float) -> str:
    return "≥" if value >= bound else "<"
