"""Contact evidence as named cues: the registry.

Each module here holds one kind of evidence (``base.py`` says what a cue is):
its vectorised measure, its literal per-frame measure, its admission rule
and its knobs. ``MODULES`` lists them in order; adding a cue is one new file
plus its name here. Every cue's knobs become ``pipeline.Params`` fields, so
they are CLI flags, TOML keys and panel controls like any other.

The papers' rule is the ``distance`` cues alone; the ``contact`` preset
(``Params.preset("contact")``) turns on the cues docs/pipeline.md defends.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from .base import Cells, Cue, Knob, Pairs

MODULES = ("distance", "detector_contact", "overlap", "comotion", "tool_motion")

CUES: tuple[Cue, ...] = tuple(
    cue for name in MODULES for cue in importlib.import_module(f"{__name__}.{name}").CUES)
BY_NAME: dict[str, Cue] = {c.name: c for c in CUES}


def knobs() -> dict[str, Knob]:
    """Every cue's parameters, in registry order (names are unique across cues)."""
    out: dict[str, Knob] = {}
    for cue in CUES:
        for name, k in cue.params.items():
            if name in out:
                raise RuntimeError(f"cue {cue.name}: parameter {name} is already declared")
            out[name] = k
    return out


def of_round(round: int) -> tuple[Cue, ...]:
    return tuple(c for c in CUES if c.round == round)


#: ``Verdicts.refused_by`` of a cell every active cue admits
ADMITTED = -1


@dataclass(frozen=True, eq=False)
class Verdicts:
    """What the cues decided at each of N cells: ``refused_by`` the index (in
    ``of_round(round)``) of the first active cue that refused it, ``ADMITTED``
    where none did, and ``value`` what that cue measured there (NaN where
    admitted). The pairing keeps them, so the evidence says which cue refused
    a link and what it saw without measuring anything again."""

    refused_by: np.ndarray   # [N] int8
    value: np.ndarray        # [N] float

    @property
    def admitted(self) -> np.ndarray:
        return self.refused_by == ADMITTED


def admit(cells: Cells, params, round: int, measure: Callable[[Cue, Cells, object], np.ndarray] | None = None
          ) -> Verdicts:
    """Which cells every active cue of ``round`` admits, and which cue refused the others.

    Cues run in registry order, each only on the cells the earlier ones left
    (the same answer as measuring everything, at a fraction of the cost).
    ``measure(cue, cells, params)`` measures (default ``cue.measure``; a
    ``pipeline.memo`` remembers values across runs).
    """
    measure = measure or _measure
    refused_by = np.full(len(cells), ADMITTED, dtype=np.int8)
    value = np.full(len(cells), np.nan)
    alive = np.arange(len(cells))
    for i, cue in enumerate(of_round(round)):
        if not cue.active(params) or not len(alive):
            continue
        measured = np.asarray(measure(cue, cells.subset(alive), params), dtype=float)
        ok = np.asarray(cue.admits(measured, params), dtype=bool)
        refused_by[alive[~ok]], value[alive[~ok]] = i, measured[~ok]
        alive = alive[ok]
    return Verdicts(refused_by, value)


def _measure(cue: Cue, cells: Cells, params) -> np.ndarray:
    return cue.measure(cells, params)


def measure(cells: Cells, params, round: int) -> dict[str, np.ndarray]:
    """Every cue of ``round`` (active or not) at ``cells``: name → ``[N]`` values."""
    return {cue.name: cue.measure(cells, params) for cue in of_round(round)}


class Values(Mapping):
    """Cue name → ``[frame, hand]`` values, each measured when first read.

    What the cues saw is for people (the recording, ``collabviz explain``),
    not for the pairing, which needs only the admission rule; measuring every
    windowed cue on every reported link of a long clip up front would cost
    more than the pairing itself.
    """

    def __init__(self, shape: tuple[int, int], measure: Callable[[Cue, Cells, object], np.ndarray] | None = None):
        self._shape = shape
        self._measure = measure or _measure
        self._sources: dict[str, tuple[Cue, Cells, tuple[np.ndarray, np.ndarray], object]] = {}
        self._done: dict[str, np.ndarray] = {}

    def add(self, cue: Cue, cells: Cells, where: tuple[np.ndarray, np.ndarray], params) -> None:
        self._sources[cue.name] = (cue, cells, where, params)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._done:
            cue, cells, where, params = self._sources[name]
            out = np.full(self._shape, np.nan)
            out[where] = self._measure(cue, cells, params) if len(cells) else np.empty(0)
            self._done[name] = out
        return self._done[name]

    def __iter__(self):
        return iter(self._sources)

    def __len__(self) -> int:
        return len(self._sources)


__all__ = ["ADMITTED", "BY_NAME", "CUES", "Cells", "Cue", "Knob", "MODULES", "Pairs", "Values", "Verdicts", "admit",
           "knobs", "measure", "of_round"]
