"""Every knob of the pipeline, once.

CLI flags, TOML files and the tuning panel's controls are all generated from
the field metadata below, so a new knob is added here and nowhere else.

Distances are fractions of the frame diagonal, so one parameter file works on
clips of any resolution (0.02 is ~29 px on 1280×720).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .atomic import write_text_atomic
from .cues import knobs
from .grammars import REGISTRY
from .inputfile import InputFileError, read_text


#: The stages in the order they run, as far as a knob is concerned: ``measure``
#: (the cues' values, round 1's candidates), ``pairing`` (admission and the K
#: runs of Alg. 1), ``interactions`` (Alg. 2's runs), ``parsing`` (the trees).
STAGES = ("measure", "pairing", "interactions", "parsing")


def knob(default, *, help: str, unit: str = "", min=None, max=None, step=None,
         choices: tuple[str, ...] | None = None, first_read_by: str = "measure"):
    """A knob's field. ``first_read_by``: the earliest stage (``STAGES``) whose
    result the knob can change; every later stage depends on it too. The
    default is the earliest stage, so a knob nobody declares keys every memo:
    memoisation can only be too cautious, never wrong."""
    if first_read_by not in STAGES:
        raise ValueError(f"first_read_by {first_read_by!r}: one of {', '.join(STAGES)}")
    return field(default=default, metadata={
        "help": help, "unit": unit, "min": min, "max": max, "step": step, "choices": choices,
        "first_read_by": first_read_by})


def ignored_by(stage: str) -> frozenset[str]:
    """The knobs ``stage``'s result cannot depend on: those first read by a later
    stage (what a memo of that stage leaves out of its key)."""
    later = STAGES[STAGES.index(stage) + 1:]
    return frozenset(f.name for f in fields() if f.metadata.get("first_read_by", STAGES[0]) in later)


class Overridden:
    """``params`` with knob ``name`` at ``value``, for code that only reads knobs by
    attribute (a cue's ``measure``/``active``/``admits``, ``pairing.usable``): a sweep
    decides a hundred values of one knob without validating a ``Params`` for each."""

    def __init__(self, params, name: str, value: Any):
        self._params, self._name, self._value = params, name, value

    def __getattr__(self, name: str):
        return self._value if name == self._name else getattr(self._params, name)


class ParamsError(ValueError):
    pass


class Knobs:
    """What every knob dataclass shares: validation on construction, dict and
    TOML round trips. Fields are declared with ``knob(...)``."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            check_value(f, getattr(self, f.name))

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def key(self, ignoring: frozenset[str] = frozenset()) -> tuple:
        """The knobs' values, in field order, less those ``ignoring`` names: what a
        memo keys a stage on. Listing what a stage *ignores* (not what it reads)
        means a knob added later keys every memo until someone lists it, so a
        memo can only be too cautious, never wrong."""
        return tuple((f.name, getattr(self, f.name)) for f in dataclasses.fields(self) if f.name not in ignoring)

    @classmethod
    def from_dict(cls, values: dict[str, Any], source: str = "parameters"):
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ParamsError(f"{source}: unknown parameter(s) {', '.join(unknown)}; "
                              f"known: {', '.join(known)}")
        coerced = {}
        for name, value in values.items():
            try:
                coerced[name] = coerce(known[name], value)
            except ParamsError as exc:
                raise ParamsError(f"{source}: {exc}") from None
        try:
            return cls(**coerced)
        except ParamsError as exc:
            raise ParamsError(f"{source}: {exc}") from None

    @classmethod
    def load_toml(cls, path: str | Path, base=None):
        """The file's keys over ``base`` (default: the defaults)."""
        path = Path(path)
        try:
            doc = tomllib.loads(read_text(path))
        except InputFileError as exc:
            raise ParamsError(str(exc)) from None
        except tomllib.TOMLDecodeError as exc:
            raise ParamsError(f"{path}: not TOML: {exc}") from None
        except RecursionError:
            raise ParamsError(f"{path}: not TOML this tool reads: nested too deeply") from None
        values = doc.get("params", doc)
        if not isinstance(values, dict):
            raise ParamsError(f"{path}: params: expected a table of parameters, got {type(values).__name__}")
        if base is not None:
            values = {**base.to_dict(), **values}
        return cls.from_dict(values, source=str(path))

    def to_toml(self) -> str:
        lines = ["# collabviz parameters (pipeline.Params)", "[params]"]
        for f in dataclasses.fields(self):
            meta = f.metadata
            note = f"  # {meta['unit']}" if meta["unit"] else ""
            value = getattr(self, f.name)
            if value is None:
                continue
            text = f'"{value}"' if isinstance(value, str) else repr(value)
            lines.append(f"{f.name} = {text}{note}")
        return "\n".join(lines) + "\n"

    def save_toml(self, path: str | Path) -> None:
        write_text_atomic(Path(path), self.to_toml())



def _grammar_names() -> tuple[str, ...]:
    return tuple(REGISTRY)


@dataclass(frozen=True)
class PaperParams(Knobs):
    """The papers' knobs (Alg. 1, Alg. 2, grammars); ``Params`` adds the cues' own."""

    hand_object_threshold: float = knob(
        0.02, unit="× frame diagonal", min=0.0, max=0.5, step=0.005, first_read_by="pairing",
        help="round 1: a hand pairs with its nearest object only if closer than this")
    tool_object_threshold: float = knob(
        0.02, unit="× frame diagonal", min=0.0, max=0.5, step=0.005, first_read_by="pairing",
        help="round 2: a held tool pairs with its nearest other object only if closer than this")
    distance: str = knob(
        "gap", choices=("gap", "centre"),
        help="gap: shortest distance between the boxes (0 when they overlap); "
             "centre: distance between box centres")
    k1: int = knob(5, unit="frames", min=1, max=300, step=1, first_read_by="pairing",
                   help="round 1 pairs are kept only inside runs of at least K1 frames")
    k2: int = knob(5, unit="frames", min=1, max=300, step=1, first_read_by="pairing",
                   help="round 2 (tool, object) pairs are kept only inside runs of at least K2 frames")
    q1: int = knob(10, unit="frames", min=1, max=600, step=1, first_read_by="interactions",
                   help="Holding and Handover need the two persons' interaction for q1 consecutive frames")
    q2: int = knob(10, unit="frames", min=1, max=600, step=1, first_read_by="interactions",
                   help="a two-hand action needs both hands' interaction for q2 consecutive frames")
    min_hand_score: float = knob(0.3, min=0.0, max=1.0, step=0.05,
                                 help="hands scored below this are ignored")
    min_object_score: float = knob(0.3, min=0.0, max=1.0, step=0.05,
                                   help="objects scored below this are ignored")
    grammar: str = knob(
        "auto", choices=("auto", *_grammar_names()), first_read_by="parsing",
        help="auto: Yang et al.'s grasp grammar for single-person sentences whose hands "
             "carry grasp types, the collaborative grammar otherwise; a grammar's name: "
             "always that one (pipeline/grammars/)")


def _cue_fields() -> list[tuple[str, type, dataclasses.Field]]:
    # the cues declare their knobs beside their code
    return [(name, k.type, knob(k.default, help=k.help, unit=k.unit, min=k.min, max=k.max,
                                step=k.step, choices=k.choices, first_read_by=k.first_read_by))
            for name, k in knobs().items()]


#: The one parameter dataclass: the papers' knobs, then every cue's (pipeline/cues/).
Params = dataclasses.make_dataclass(
    "Params", _cue_fields(), bases=(PaperParams,), frozen=True,
    namespace={"__doc__": "Every knob of the pipeline: ``PaperParams`` and the cues' parameters.",
               "__module__": __name__})

#: Named rule sets. ``paper``: the papers' rules exactly (every cue off; the
#: defaults). ``contact``: contact evidence beyond box distance, as measured
#: on real annotations (docs/pipeline.md, "Contact cues").
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "contact": {"comotion_window": 0.25, "comotion_min_motion": 0.25, "comotion_min_follow": 0.4,
                "tool_motion_window": 1.0, "tool_min_motion": 0.5},
}


def preset(name: str):
    """``Params`` of a named preset (``paper`` | ``contact``); raises ParamsError."""
    if name not in PRESETS:
        raise ParamsError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return Params(**PRESETS[name])


Params.preset = staticmethod(preset)


def fields(cls=None) -> tuple[dataclasses.Field, ...]:
    return dataclasses.fields(cls or Params)


def coerce(f: dataclasses.Field, value: Any) -> Any:
    """Turn a TOML/CLI/GUI value into the field's type, or raise ParamsError."""
    if value is None and f.default is None:
        return None
    kind = f.type if isinstance(f.type, type) else \
        {"float": float, "int": int, "str": str, "str | None": str}[f.type]
    if kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, str):
            try:
                value = int(value)
            except ValueError:
                pass
        if not isinstance(value, int) or isinstance(value, bool):
            raise ParamsError(f"{f.name}: expected an integer, got {value!r}")
    elif kind is float:
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                pass
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParamsError(f"{f.name}: expected a number, got {value!r}")
        value = float(value)
    elif not isinstance(value, str):
        raise ParamsError(f"{f.name}: expected a string, got {value!r}")
    return value


def check_value(f: dataclasses.Field, value: Any) -> None:
    meta = f.metadata
    if value is None and f.default is None:  # an optional setting left unset
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ParamsError(f"{f.name}: must be finite, got {value!r}")
    if meta["choices"] is not None and value not in meta["choices"]:
        raise ParamsError(f"{f.name}: must be one of {', '.join(meta['choices'])}; got {value!r}")
    if meta["min"] is not None and value < meta["min"]:
        raise ParamsError(f"{f.name}: must be >= {meta['min']}, got {value!r}")
    if meta["max"] is not None and value > meta["max"]:
        raise ParamsError(f"{f.name}: must be <= {meta['max']}, got {value!r}")


def flag(f: dataclasses.Field) -> str:
    return flag_name(f.name)


def flag_name(setting: str) -> str:
    """The command-line flag ``add_arguments`` gives the field ``setting``."""
    return "--" + setting.replace("_", "-")


def add_arguments(parser: argparse.ArgumentParser, cls=None,
                  title: str = "pipeline parameters (override --params)") -> None:
    """One flag per field of ``cls`` (default Params); defaults stay None so a
    TOML file can sit beneath. For Params also ``--preset``: preset < --params
    file < flags."""
    group = parser.add_argument_group(title)
    if (cls or Params) is Params:
        group.add_argument("--preset", choices=tuple(PRESETS), default=None,
                           help="start from a named rule set (default paper); a --params file "
                                "and flags override it")
    for f in fields(cls):
        meta = f.metadata
        unit = f" [{meta['unit']}]" if meta["unit"] else ""
        default = "" if f.default is None else f" (default {f.default})"
        group.add_argument(flag(f), dest=f"param_{f.name}", default=None, metavar=f.name.upper(),
                           choices=meta["choices"], help=f"{meta['help']}{unit}{default}")


def from_arguments(args: argparse.Namespace, base=None, cls=None):
    """``cls`` (default Params) with its layers: ``--preset`` (default ``paper``) <
    the TOML file ``args.params`` (only the keys it sets) < explicit flags."""
    cls = cls or Params
    if base is None:
        base = cls()
        if cls is Params:
            base = preset(getattr(args, "preset", None) or "paper")
            if getattr(args, "params", None):
                base = cls.load_toml(args.params, base=base)
    changes = {f.name: getattr(args, f"param_{f.name}") for f in fields(cls)
               if getattr(args, f"param_{f.name}", None) is not None}
    if not changes:
        return base
    return cls.from_dict({**base.to_dict(), **changes}, source="command line")
