"""A clip's ``truth.json`` (``collabviz.truth`` v1) and the verdict of a run against it.

The format, its validation and the verdict are defined here once; ``eval``
scores with them, ``run`` prints the verdict, the recording and the tuning
panel show it. A truth file is hand-written or comes from elsewhere, so every
problem is one line naming the file and the field::

    {"format": "collabviz.truth", "version": 1, "clip": "a-stir-and-cut",
     "caption": "...", "category": "...", "failure": null,
     "expected": [{"tokens": ["RH_P1", "spoon", "Stir", "pot"], "actions": ["Stir"]}]}

``actions`` lists every action the expected sentence's action slot may hold
(an alternative reading of the same motion, e.g. Cut or Chop).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.inputfile import InputFileError, read_json

FORMAT = "collabviz.truth"
VERSION = 1
FILENAME = "truth.json"


class TruthError(ValueError):
    """One line: the file, the field, what is wrong."""


@dataclass(frozen=True)
class Expected:
    tokens: tuple[str, ...]
    actions: tuple[str, ...] = ()   # allowed in the action slot; empty: the token itself


@dataclass(frozen=True)
class Truth:
    clip: str
    expected: tuple[Expected, ...]
    caption: str = ""
    category: str = ""
    failure: str | None = None      # why the paper's system fails on it, when it does
    source: str = "<memory>"

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "clip": self.clip, "caption": self.caption,
                "category": self.category, "failure": self.failure,
                "expected": [{"tokens": list(e.tokens), "actions": list(e.actions)} for e in self.expected]}


@dataclass(frozen=True)
class Verdict:
    """A run against a truth: which expected sentences it missed, which it made up,
    and the Table 4 slot counts (correct, total) for objects and actions."""

    truth: Truth
    generated: list[list[str]]
    missing: list[list[str]] = field(default_factory=list)
    extra: list[list[str]] = field(default_factory=list)
    objects: tuple[int, int] = (0, 0)
    actions: tuple[int, int] = (0, 0)
    action_probs: list[dict] = field(default_factory=list)

    @property
    def correct(self) -> bool:
        return not self.missing and not self.extra

    @property
    def name(self) -> str:
        return self.truth.clip

    @property
    def category(self) -> str:
        return self.truth.category

    @property
    def failure(self) -> str | None:
        return self.truth.failure

    @property
    def caption(self) -> str:
        return self.truth.caption

    @property
    def expected(self) -> list[list[str]]:
        return [list(e.tokens) for e in self.truth.expected]


def load_truth(path: str | Path) -> Truth:
    try:
        doc = read_json(path)
    except InputFileError as exc:
        raise TruthError(str(exc)) from None
    return parse_truth(doc, source=str(path), default_clip=Path(path).parent.name)


def as_truth(truth: Truth | dict[str, Any]) -> Truth:
    """A Truth; a plain dict (made in code, without the file header) is validated as one."""
    if isinstance(truth, Truth):
        return truth
    return parse_truth({"format": FORMAT, "version": VERSION, **truth})


def parse_truth(doc: Any, source: str = "<memory>", default_clip: str = "") -> Truth:
    def fail(where: str, message: str):
        raise TruthError(f"{source}: {where}: {message}")

    if not isinstance(doc, dict):
        fail("top level", f"expected a {FORMAT} object, got {_kind(doc)}")
    if doc.get("format") != FORMAT:
        fail("format", f"expected {FORMAT!r}, got {_short(doc.get('format'))} (not a {FORMAT} file)")
    if doc.get("version") != VERSION:
        fail("version", f"expected {VERSION}, got {_short(doc.get('version'))}")
    texts = {}
    for key in ("clip", "caption", "category"):
        value = doc.get(key, default_clip if key == "clip" else "")
        if not isinstance(value, str):
            fail(key, f"expected a string, got {_kind(value)}")
        texts[key] = value
    failure = doc.get("failure")
    if failure is not None and not isinstance(failure, str):
        fail("failure", f"expected a string or null, got {_kind(failure)}")
    items = doc.get("expected")
    if not isinstance(items, list):
        fail("expected", f"expected a list of expected sentences, got {_kind(items)}")
    expected = []
    for i, item in enumerate(items):
        where = f"expected[{i}]"
        if not isinstance(item, dict):
            fail(where, f"expected an object with tokens, got {_kind(item)}")
        tokens, actions = item.get("tokens"), item.get("actions", [])
        if not _strings(tokens) or not tokens:
            fail(f"{where}.tokens", f"expected a non-empty list of token strings, got {_short(tokens)}")
        if not _strings(actions):
            fail(f"{where}.actions", f"expected a list of action names, got {_short(actions)}")
        expected.append(Expected(tuple(tokens), tuple(actions)))
    return Truth(texts["clip"], tuple(expected), texts["caption"], texts["category"], failure, source)


def _strings(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(t, str) and t for t in x)


def _kind(x: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null",
            int: "a number", float: "a number"}.get(type(x), type(x).__name__)


def _short(x: Any, limit: int = 50) -> str:
    try:
        text = repr(x)
    except RecursionError:
        text = _kind(x)
    return text if len(text) <= limit else text[: limit - 4] + " ..."
