"""One control per ``pipeline.Params`` field, as a GUI shows it: what the tuning
panel (viser, ``panel.py``) and the notebook's panel (ipywidgets,
``notebook/widgets.py``) both build their sliders and dropdowns from.

The knob list, the ranges, the steps, the hints are decided here once (from
the field metadata, ``pipeline/params.py``); each GUI only maps a ``Control``
onto its own widget kinds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from pipeline import params as params_mod


@dataclass(frozen=True)
class Control:
    name: str
    default: Any
    hint: str                         # the knob's help, with its unit
    choices: tuple[str, ...] = ()     # a dropdown's options; empty: a slider
    min: float | None = None
    max: float | None = None
    step: float | None = None

    @property
    def is_choice(self) -> bool:
        return bool(self.choices)

    @property
    def is_int(self) -> bool:
        return isinstance(self.default, int) and not isinstance(self.default, bool)

    @property
    def decimals(self) -> int:
        """Digits after the point that show every value of the slider (0.005: 3)."""
        if self.is_choice or self.is_int or not self.step:
            return 0
        return max(0, -math.floor(math.log10(self.step) + 1e-9))

    def value(self, raw: Any) -> Any:
        """A widget's value as the knob's: a float slider's on its step's digits (a
        slider at 0.020 may report 0.020000000000000004, which no preset equals)."""
        return raw if self.is_choice or self.is_int else round(raw, self.decimals)


def control(f: dataclasses.Field) -> Control:
    meta = f.metadata
    hint = f"{meta['help']}" + (f" [{meta['unit']}]" if meta["unit"] else "")
    if meta["choices"]:
        return Control(f.name, f.default, hint, tuple(meta["choices"]))
    return Control(f.name, f.default, hint, min=meta["min"], max=meta["max"], step=meta["step"])


def controls() -> list[Control]:
    """Every knob's control, in ``Params`` field order."""
    return [control(f) for f in params_mod.fields()]


def changes(before, after) -> list[tuple[str, Any, Any]]:
    """(knob, before, after) of every knob whose value differs between two ``Params``
    (what a panel reports as changed; against ``Params()``: the knobs off their defaults)."""
    return [(f.name, getattr(before, f.name), getattr(after, f.name)) for f in params_mod.fields()
            if getattr(before, f.name) != getattr(after, f.name)]
