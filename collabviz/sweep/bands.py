"""The tuning panel's per-slider bands (``collabviz/bands.py`` draws them): along each
parameter's slider range, others fixed, where one clip is correct and which sentences
exist, or how many of a set of clips are correct; and their ranges as text."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

from pipeline import Params
from pipeline import params as params_mod

from .axes import slider_values
from .evaluator import ClipEvaluator


# --- per-slider bands for the panel ----------------------------------------

@dataclass(frozen=True)
class Band:
    """One parameter's values (others fixed) and, per value, the clip's verdict
    and which of the current sentences exist; or, over a set of clips, how many
    are correct. ``hi`` is the slider's maximum (frame counts stop early)."""

    param: str
    values: tuple
    hi: Any
    current: Any
    correct: tuple[bool, ...] = ()
    sentences: dict[str, tuple[bool, ...]] = dataclasses.field(default_factory=dict)
    clips_correct: tuple[int, ...] = ()
    clips_total: int = 0


def _sweepable(names: Iterable[str] | None) -> list[dataclasses.Field]:
    fields = params_mod.fields()
    wanted = set(names) if names is not None else None
    return [f for f in fields if wanted is None or f.name in wanted]


def clip_bands(ev: ClipEvaluator, params: Params, names: Iterable[str] | None = None,
               cancelled: Callable[[], bool] = lambda: False) -> dict[str, Band]:
    """For each parameter, its slider range with the others at ``params``:
    where the clip's verdict is correct, and where each sentence generated at
    ``params`` is generated."""
    current = [" ".join(t) for t in ev.score(params).generated]
    out = {}
    for f in _sweepable(names):
        values = slider_values(f, ev.frames)
        correct, present = [], {s: [] for s in current}
        for score in ev.along(params, f.name, values, cancelled=cancelled):
            correct.append(score.correct)
            texts = {" ".join(t) for t in score.generated}
            for s in current:
                present[s].append(s in texts)
        out[f.name] = Band(f.name, values, _slider_max(f), getattr(params, f.name),
                           tuple(correct) if ev.truth is not None else (),
                           {s: tuple(m) for s, m in present.items()})
    return out


def set_bands(evaluators: Sequence[ClipEvaluator], params: Params, names: Iterable[str] | None = None,
              cancelled: Callable[[], bool] = lambda: False) -> dict[str, Band]:
    """For each parameter along its slider range (others at ``params``): how
    many of the clips are correct."""
    frames = max((ev.frames for ev in evaluators), default=None)
    out = {}
    for f in _sweepable(names):
        values = slider_values(f, frames)
        counts = [0] * len(values)
        for ev in evaluators:
            for i, score in enumerate(ev.along(params, f.name, values, cancelled=cancelled)):
                counts[i] += score.correct
        out[f.name] = Band(f.name, values, _slider_max(f), getattr(params, f.name),
                           clips_correct=tuple(counts), clips_total=len(evaluators))
    return out


def _slider_max(f: dataclasses.Field):
    return f.metadata["choices"][-1] if f.metadata["choices"] else f.metadata["max"]


def intervals(values: Sequence, mask: Sequence[bool]) -> list[tuple[Any, Any]]:
    """Runs of consecutive values where ``mask`` holds, as (first, last)."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((values[start], values[i - 1]))
            start = None
    if start is not None:
        out.append((values[start], values[-1]))
    return out


def describe(runs: list[tuple[Any, Any]], hi: Any = None, last: Any = None) -> str:
    """``0–0.015, 0.3`` style text; a run that reaches the last computed value
    of a frame-count range extends to the slider's maximum."""
    if not runs:
        return "nowhere"
    parts = []
    for a, b in runs:
        if hi is not None and b == last and b != hi and not isinstance(b, str):
            b = hi
        parts.append(format_value(a) if a == b else f"{format_value(a)}–{format_value(b)}")
    return ", ".join(parts)


def format_value(v: Any) -> str:
    """A parameter value as people read it (``0.02``, not ``0.020000``)."""
    return f"{v:g}" if isinstance(v, float) else str(v)


def band_range(band: Band, mask: Sequence[bool]) -> str:
    """Where along ``band``'s values ``mask`` holds, as text (the panel and the recording alike)."""
    return describe(intervals(band.values, mask), band.hi, band.values[-1])


