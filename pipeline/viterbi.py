"""nltk's ``ViterbiParser``, replayed: the chart of a token sequence worked out once,
then only its arithmetic redone for each new lexicon.

A threshold or K change on a long clip moves the beliefs of most tracks, so
most sentences keep their tokens and change only the probabilities of their
lexical rules. nltk would build a PCFG and match every rule over every span
again (about 5 ms a sentence); yet which constituents exist, and which
instantiations compete for each one, depends only on the rules' left and
right sides and the tokens, never on a probability. ``Chart`` records those
instantiations in the order nltk visits them; ``Chart.best`` multiplies the
probabilities in nltk's order (the production's, then each child's, left to
right) and keeps a candidate only when it is strictly more probable, as nltk
does, so the tree, every node's probability and the ties of Fig. 3 come out
bit for bit the same (``tests/test_incremental.py`` checks it against
``pipeline.run``, which parses with nltk).

Exact for grammars without unary or empty structural rules (nltk's repeated
pass over a span then changes nothing); ``replayable`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

#: a rule as nltk sees it: (left side, right side); a right side holds nonterminal
#: names, or exactly one terminal (a token) for a lexical rule
Production = tuple[str, tuple[str, ...], bool]   # (lhs, rhs, rhs is a terminal)


def replayable(structure: Sequence[tuple[str, tuple[str, ...]]]) -> bool:
    """Every structural rule has at least two children (no unary or empty rules)."""
    return all(len(rhs) >= 2 for _, rhs in structure)


@dataclass(frozen=True)
class Chart:
    """The instantiations nltk evaluates for one token sequence under one rule set.

    ``steps``: (slot of the constituent, index of the production, slots of its
    nonterminal children) in nltk's order; ``slots``: (start, end, lhs) of each slot."""

    tokens: tuple[str, ...]
    productions: tuple[Production, ...]
    steps: tuple[tuple[int, int, tuple[int, ...]], ...]
    slots: tuple[tuple[int, int, str], ...]
    root: int | None   # the start symbol over every token, if any derivation reaches it

    @classmethod
    def of(cls, productions: Sequence[Production], tokens: Sequence[str], start: str) -> "Chart":
        tokens, n = tuple(tokens), len(tokens)
        slot: dict[tuple[int, int, str], int] = {}
        by_span: dict[tuple[int, int], set[str]] = {}   # nonterminals present over a span
        steps = []

        def match(rhs, lhs_terminal, begin, end):
            """nltk's ``_match_rhs``: child lists covering [begin, end) in split order."""
            if begin >= end and not rhs:
                return [[]]
            if begin >= end or not rhs:
                return []
            out = []
            for split in range(begin, end + 1):
                if lhs_terminal:   # a terminal: the token itself over one position
                    if split == begin + 1 and tokens[begin] == rhs[0]:
                        out += [[] + r for r in match(rhs[1:], False, split, end)]
                elif rhs[0] in by_span.get((begin, split), ()):
                    out += [[slot[begin, split, rhs[0]]] + r for r in match(rhs[1:], False, split, end)]
            return out

        for length in range(1, n + 1):
            for begin in range(n - length + 1):
                end = begin + length
                found = [(i, kids) for i, (lhs, rhs, terminal) in enumerate(productions)
                         for kids in match(rhs, terminal, begin, end)]
                for i, kids in found:   # a pass sees only the shorter spans' constituents
                    key = (begin, end, productions[i][0])
                    if key not in slot:
                        slot[key] = len(slot)
                        by_span.setdefault((begin, end), set()).add(key[2])
                    steps.append((slot[key], i, tuple(kids)))
        slots = tuple(sorted(slot, key=slot.get))
        return cls(tokens, tuple(productions), tuple(steps), slots, slot.get((0, n, start)))

    def best(self, probs: Sequence[float]):
        """The Viterbi tree (an nltk ``ProbabilisticTree``) given each production's
        probability, or None when no derivation reaches the start symbol."""
        if self.root is None:
            return None
        from nltk.tree import ProbabilisticTree
        prob: list = [None] * len(self.slots)
        choice: list = [None] * len(self.slots)
        for at, i, kids in self.steps:
            p = probs[i]
            for k in kids:
                p = p * prob[k]
            c = prob[at]
            if c is None or c < p:
                prob[at], choice[at] = p, (i, kids)

        def tree(at: int):
            i, kids = choice[at]
            lhs, rhs, terminal = self.productions[i]
            children = list(rhs) if terminal else [tree(k) for k in kids]
            return ProbabilisticTree(lhs, children, prob=prob[at])
        return tree(self.root)
