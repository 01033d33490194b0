"""The grammar registry: one file per grammar, each registering one object.

Adding a grammar is one new file here that subclasses ``pipeline.grammar.Grammar``
and is listed in ``_MODULES``; ``Params.grammar`` and ``collabviz parse
--grammar`` take their choices from ``REGISTRY``.
"""

from __future__ import annotations

from importlib import import_module

from ..grammar import Grammar

_MODULES = ("collab", "yang")


def _load() -> dict[str, Grammar]:
    table = {}
    for name in _MODULES:
        grammar = import_module(f"{__name__}.{name}").GRAMMAR
        table[grammar.name] = grammar
    return table


REGISTRY: dict[str, Grammar] = _load()


def auto_order() -> list[Grammar]:
    """The order in which ``grammar = "auto"`` tries them."""
    return sorted(REGISTRY.values(), key=lambda g: g.auto_rank)
