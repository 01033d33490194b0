"""Which values of which parameter a sweep takes: from ``pipeline.Params`` metadata
(``--values``, ``--range``, or the slider's own steps), checked by building the Params."""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from pipeline import Params, ParamsError
from pipeline import params as params_mod

MAX_GRID_POINTS = 20_000


# --- axes: which values of which parameter ----------------------------------

@dataclass(frozen=True)
class Axis:
    """One swept parameter and its values, in sweep order."""

    name: str
    values: tuple


def field(name: str) -> dataclasses.Field:
    known = {f.name: f for f in params_mod.fields()}
    if name not in known:
        raise ParamsError(f"--param {name}: unknown parameter; known: {', '.join(known)}")
    return known[name]


def slider_values(f: dataclasses.Field, max_frames: int | None = None) -> tuple:
    """Every value the panel's control for ``f`` can take: the choices, or
    min..max by step. A frame count above the clip's length behaves exactly
    like length + 1 (no run is that long), so with ``max_frames`` such ranges
    stop there."""
    meta = f.metadata
    if meta["choices"]:
        return tuple(meta["choices"])
    lo, hi, step = meta["min"], meta["max"], meta["step"]
    if meta["unit"] == "frames" and max_frames is not None:
        hi = min(hi, max_frames + 1)
    n = int(round((hi - lo) / step)) + 1
    if isinstance(f.default, int):
        return tuple(int(lo + i * step) for i in range(n))
    digits = _decimals(step)
    return tuple(round(lo + i * step, digits) for i in range(n))


def _decimals(step: float) -> int:
    return max(0, -math.floor(math.log10(step)) + 1) if step < 1 else 0


def axis(name: str, values: str | None = None, range_: str | None = None,
         max_frames: int | None = None) -> Axis:
    """An axis from the command line's ``--values V1,V2`` or ``--range LO:HI:N``
    (default: the panel slider's whole range). Bad values raise ParamsError."""
    f = field(name)
    if values is not None and range_ is not None:
        raise ParamsError(f"--param {name}: give --values or --range, not both")
    if values is not None:
        raw = [v.strip() for v in values.split(",") if v.strip()]
        if not raw:
            raise ParamsError(f"--param {name}: --values is empty")
        if len(raw) > MAX_GRID_POINTS:
            raise ParamsError(f"--param {name}: {len(raw)} values (at most {MAX_GRID_POINTS})")
        out = [_checked(f, v, "--values") for v in raw]
    elif range_ is not None:
        out = _range(f, range_)
    else:
        out = list(slider_values(f, max_frames))
    return Axis(name, tuple(dict.fromkeys(out)))


def _checked(f: dataclasses.Field, value: Any, flag: str) -> Any:
    try:
        v = params_mod.coerce(f, value)
        params_mod.check_value(f, v)
    except ParamsError as exc:
        raise ParamsError(f"{flag} for {f.name}: {exc}") from None
    return v


def _range(f: dataclasses.Field, text: str) -> list:
    if f.metadata["choices"]:
        raise ParamsError(f"--range for {f.name}: it takes one of {', '.join(f.metadata['choices'])}; "
                          f"use --values")
    parts = text.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ParamsError(f"--range for {f.name}: expected LO:HI:N (e.g. 0:0.1:30), got {text!r}") from None
    if n < 1 or (n == 1 and lo != hi):
        raise ParamsError(f"--range for {f.name}: N must be >= 2 (or 1 with LO = HI), got {n}")
    if n > MAX_GRID_POINTS:  # refused before a value is made (1e9 values are 8 GB)
        raise ParamsError(f"--range for {f.name}: {n} values (at most {MAX_GRID_POINTS})")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParamsError(f"--range for {f.name}: LO and HI must be finite numbers, got {text!r}")
    with np.errstate(over="ignore", invalid="ignore"):   # ±1e308: the field's range check refuses them
        raw = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        raw = np.round(raw) if isinstance(f.default, int) else np.round(raw, 10)
    return [_checked(f, v.item(), "--range") for v in raw]


def points(axes: Sequence[Axis], base: Params) -> list[Params]:
    """The Params of every point of the grid (first axis slowest)."""
    out = []
    for combo in itertools.product(*(a.values for a in axes)):
        changes = {a.name: v for a, v in zip(axes, combo)}
        out.append(base.replace(**changes))
    return out


