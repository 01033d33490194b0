"""What an explanation is made of: plain frozen dataclasses that serialise to JSON.

Every ``passed`` is computed where the evidence is made, from the numbers the
evidence carries (``measured`` against ``threshold`` by the stage's own
comparison), never written as a literal: an explanation that disagreed with
its own numbers would be a lie a debugging tool must not tell.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: The stages in pipeline order; a missing sentence is reported at the first that rejected it.
STAGES = ("detections", "hand_object", "K1", "tool_object", "K2", "q1", "q2", "labels", "eq1",
          "sentences", "tree")


@dataclass(frozen=True)
class Evidence:
    """One link in the chain: a stage, what it looked at, and whether it passed."""

    stage: str
    detail: str
    passed: bool
    hand: str | None = None
    object: str | None = None
    frames: tuple[int, int] | None = None
    distance_max: float | None = None   # × frame diagonal
    threshold: float | None = None      # × diagonal for distances, frames for K and q

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "hand": self.hand, "object": self.object,
                "frames": list(self.frames) if self.frames is not None else None,
                "distance_max": None if self.distance_max is None else round(self.distance_max, 6),
                "threshold": self.threshold, "passed": self.passed, "detail": self.detail}


@dataclass(frozen=True)
class SentenceExplanation:
    index: int                 # 1-based, as in the recording's sentences/N
    tokens: tuple[str, ...]
    start: int
    end: int
    evidence: tuple[Evidence, ...]
    wrong: bool = False        # the truth does not expect it
    cause: str = ""            # one line: what made it, in words (wrong sentences)

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    @property
    def passed(self) -> bool:
        """Every stage's evidence passed (the ``motion`` cue is a warning, not a stage)."""
        return all(e.passed for e in self.evidence if e.stage in STAGES)

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "tokens": list(self.tokens), "start": self.start, "end": self.end,
                "evidence": [e.to_dict() for e in self.evidence]}


@dataclass(frozen=True)
class Miss:
    """An expected sentence the run lacks: the stage that rejected it and why.

    ``measured`` and ``threshold`` are the numbers the stage compared (a
    run's length and K, a distance and its threshold, frames chosen and 0),
    when it compared numbers; ``passed`` is that comparison's outcome, so a
    miss whose numbers pass names the wrong stage, visibly.
    """

    tokens: tuple[str, ...]
    stage: str
    detail: str
    frames: tuple[int, int] | None = None   # where to look, when there is a place
    passed: bool = False
    measured: float | None = None
    threshold: float | None = None

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    def to_dict(self) -> dict[str, Any]:
        return {"tokens": list(self.tokens), "stage": self.stage, "detail": self.detail}


@dataclass(frozen=True)
class Explanation:
    sentences: tuple[SentenceExplanation, ...]
    missing: tuple[Miss, ...] = ()
    change_frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def to_dict(self) -> dict[str, Any]:
        return {"sentences": [s.to_dict() for s in self.sentences],
                "missing": [m.to_dict() for m in self.missing]}
