"""The grammar registry: one file per grammar, each registering one object.

Adding a grammar is one new file here that subclasses ``pipeline.grammar.Grammar``
and is listed in ``_MODULES``; ``Params.grammar`` and ``collabviz parse
--grammar`` take their choices from ``REGISTRY``.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Sequence

from ..grammar import Grammar, Lexicon, Parse, ParseError

if TYPE_CHECKING:
    from nltk.tree import Tree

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


def grammars() -> dict[str, Grammar]:
    """Every registered grammar by name."""
    return REGISTRY


def get(name: str) -> Grammar:
    if name not in REGISTRY:
        raise ParseError(f"unknown grammar {name!r}; known: {', '.join(REGISTRY)}")
    return REGISTRY[name]


def parse(tokens: Sequence[str], grammar: str, lexicon: Lexicon) -> Parse:
    """Parse with the grammar named ``grammar``."""
    return get(grammar).parse(tokens, lexicon)


def uniform_lexicon(tokens: Sequence[str], grammar: str) -> dict[str, dict[str, float]]:
    return get(grammar).bare_lexicon(tokens)


def commands(tree: Tree, grammar: str = "collab") -> list[str]:
    return get(grammar).commands(tree)
