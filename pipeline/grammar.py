"""Probabilistic action grammars, parsed with nltk's ViterbiParser.

A grammar is a named part (``pipeline/grammars/<name>.py``, one file each):
its structural rules, each carrying the reader that turns that phrase back
into robot commands, and how it spells a visual sentence as terminals plus
a lexicon weighted by the sentence's beliefs. This module is the machinery
they share: building the PCFG, Viterbi parsing, reverse parsing.

Each sentence gets its own PCFG whose lexical rules carry that sentence's
beliefs. Only the tokens that occur in the sentence are spelled out; the
remaining mass of each distribution goes to one ``<other>`` terminal, which
keeps every rule set summing to 1 (a valid PCFG) while the parser only
ever considers rules that can match. Tree probabilities are unchanged by this.

Reverse parsing reads each hand phrase's *head* — the hand and object that
act next — bottom-up, and groups the commands grasp → collaborate → act
(Yang et al. Table 4's order; it also makes the two equally probable
Holding trees of Fig. 3 read back the same plan).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from .lru import LRU
from .types import COLLABORATIONS, GRASP_TYPES, Hand, Side, is_hand_token
from .viterbi import Chart, replayable

if TYPE_CHECKING:  # nltk's package import costs ~0.5 s: loaded on the first parse only
    from nltk import PCFG
    from nltk.tree import Tree

    from .detections import Detections
    from .pairing import Pairing
    from .sentences import Sentence

OTHER = "<other>"
_FLOOR = 1e-12  # a token the beliefs give 0 still parses, at a tiny probability

Distribution = Mapping[str, float]
Lexicon = Mapping[str, Distribution]


class ParseError(ValueError):
    pass


# --- reverse parsing --------------------------------------------------------

@dataclass(frozen=True)
class Head:
    """What a hand phrase is about: the hand, and the object it holds (if named)."""

    hand: str
    obj: str | None


Commands = list[str]
#: Reads one phrase back: (the phrase, ``walk(child, head=None)`` reading a
#: child phrase, the command list to append to, the head this phrase
#: continues or None) → the head of what it read.
Reader = Callable[["Tree", Callable[..., Head], Commands, "Head | None"], Head]


@dataclass(frozen=True)
class Rule:
    """A structural rule ``lhs → rhs`` with its probability and its reader."""

    lhs: str
    rhs: tuple[str, ...]
    prob: float
    read: Reader


def rule(lhs: str, rhs: str, prob: float, read: Reader) -> Rule:
    return Rule(lhs, tuple(rhs.split()), prob, read)


def leaf(t: Tree | str) -> str:
    return t if isinstance(t, str) else leaf(t[0])


_PHASE = {"Grasp": 0, "HoldFor": 1, "HandOver": 1, "Action": 2}


@dataclass(frozen=True)
class GrammarInput:
    """A sentence as one grammar spells it: terminals and their beliefs."""

    tokens: tuple[str, ...]
    lexicon: Lexicon
    grasps: Mapping[str, object] | None = None  # hand token -> grasp belief, when the grammar uses them


class Grammar:
    """A named grammar: subclasses set ``name``, ``summary``, ``rules`` and
    the two spellings below; everything else is shared."""

    name: str = ""
    summary: str = ""
    start: str = "HP"
    rules: tuple[Rule, ...] = ()
    #: ``auto`` tries the grammars in increasing ``auto_rank``; the first that
    #: can spell a sentence parses it.
    auto_rank: int = 0

    def sentence_input(self, s: Sentence, det: Detections, pairing: Pairing,
                       action_names: Sequence[str]) -> GrammarInput | None:
        """The sentence as this grammar's terminals and lexicon, or None if
        this grammar cannot express it."""
        raise NotImplementedError

    def bare_lexicon(self, tokens: Sequence[str]) -> dict[str, dict[str, float]]:
        """Each category's distinct tokens equally likely: parsing with no beliefs."""
        raise NotImplementedError

    @cached_property
    def _readers(self) -> dict[tuple[str, tuple[str, ...]], Reader]:
        return {(r.lhs, r.rhs): r.read for r in self.rules}

    @cached_property
    def _structure(self):
        from nltk import Nonterminal
        from nltk.grammar import ProbabilisticProduction
        return tuple(ProbabilisticProduction(Nonterminal(r.lhs), [Nonterminal(x) for x in r.rhs],
                                             prob=r.prob) for r in self.rules)

    def pcfg(self, lexicon: Lexicon) -> PCFG:
        """The structural rules plus one distribution per preterminal."""
        from nltk import PCFG, Nonterminal
        productions = list(self._structure)
        for preterminal, dist in lexicon.items():
            productions += _lexical(preterminal, dist)
        # ViterbiParser never reads left corners; computing them was a third of the cost
        return PCFG(Nonterminal(self.start), productions, calculate_leftcorners=False)

    def parse(self, tokens: Sequence[str], lexicon: Lexicon, charts: LRU | None = None) -> Parse:
        """The Viterbi tree of ``tokens`` and the commands read back from it.
        ``charts``: a memo of ``viterbi.Chart`` by rule set and tokens; given, a
        sentence whose tokens were parsed before under other beliefs is re-scored,
        not parsed again (the same tree and probabilities as nltk's)."""
        with _IMPORTING:
            from nltk.parse import ViterbiParser
        lexicon = {k: _restrict(v, tokens) for k, v in lexicon.items()}
        known = {tok for dist in lexicon.values() for tok in dist}
        unknown = [t for t in dict.fromkeys(tokens) if t not in known]
        if unknown:  # nltk would raise a bare ValueError from its coverage check
            raise ParseError(f"the {self.name} grammar has no terminal for "
                             f"{', '.join(map(repr, unknown))} in: {' '.join(tokens)}")
        if charts is not None and replayable([(r.lhs, r.rhs) for r in self.rules]):
            tree = self._replayed(tokens, lexicon, charts)
        else:
            trees = list(ViterbiParser(self.pcfg(lexicon)).parse(list(tokens)))
            tree = trees[0] if trees else None
        if tree is None:
            raise ParseError(f"the {self.name} grammar has no parse for: {' '.join(tokens)}")
        return Parse(self.name, tree, math.log(tree.prob()), tuple(self.commands(tree)))

    def _replayed(self, tokens: Sequence[str], lexicon: Lexicon, charts: LRU):
        """``ViterbiParser(self.pcfg(lexicon)).parse(tokens)``'s tree, from a memoised chart."""
        rules = [(r.lhs, r.rhs, False, r.prob) for r in self.rules]
        for preterminal, dist in lexicon.items():
            rules += [(preterminal, (tok,), True, p) for tok, p in _lexical_rules(dist)]
        _check_sums((lhs, p) for lhs, _, _, p in rules)
        productions = tuple(r[:3] for r in rules)
        chart = charts.get_or_make((productions, tuple(tokens)),
                                   lambda: Chart.of(productions, tokens, self.start))
        return chart.best([r[3] for r in rules])

    def commands(self, tree: Tree) -> list[str]:
        """The tree's post-order commands, stably grouped grasp → collaborate → act."""
        out: Commands = []
        self.read(tree, out, None)
        return sorted(out, key=lambda c: _PHASE[c.split("(")[0].split()[0]])

    def read(self, t: Tree, out: Commands, head: Head | None) -> Head:
        key = (t.label(), tuple(k.label() for k in t))
        reader = self._readers.get(key)
        if reader is None:
            raise ParseError(f"the {self.name} grammar has no phrase {key[0]} -> {' '.join(key[1])}")
        return reader(t, lambda child, inner=None: self.read(child, out, inner), out, head)


@dataclass(frozen=True)
class Parse:
    grammar: str
    tree: Tree
    log_prob: float  # natural log
    commands: tuple[str, ...]

    @cached_property  # a parse is shared by every run that finds it in the memo
    def bracketed(self) -> str:
        return bracket(self.tree)


def bracket(tree: Tree | str) -> str:
    """One-line ``(HP (H LH_P1) (O pot))`` form, without nltk's probability suffix."""
    if isinstance(tree, str):
        return tree
    return f"({tree.label()} {' '.join(bracket(k) for k in tree)})"


def _lexical_rules(dist: Distribution) -> list[tuple[str, float]]:
    """A preterminal's lexical rules as (terminal, probability): every token of
    ``dist`` (floored), the rest of the mass on ``<other>``, summing to 1."""
    probs = {tok: max(float(p), _FLOOR) for tok, p in dist.items()}
    total = sum(probs.values())
    rest = 1.0 - total
    if total > 1.0:  # floors pushed it over: renormalise the spelled-out tokens
        probs = {tok: p / total for tok, p in probs.items()}
        rest = 0.0
    out = list(probs.items())
    if rest > 1e-12:
        out.append((OTHER, rest))
    elif out:  # absorb rounding so nltk's sum check passes exactly
        out[-1] = (out[-1][0], out[-1][1] + rest)
    return out


def _lexical(preterminal: str, dist: Distribution):
    from nltk import Nonterminal
    from nltk.grammar import ProbabilisticProduction
    lhs = Nonterminal(preterminal)
    return [ProbabilisticProduction(lhs, [tok], prob=p) for tok, p in _lexical_rules(dist)]


def _check_sums(rules) -> None:
    """nltk's PCFG check (each left side's rules sum to 1 within its EPSILON), raised
    as nltk raises it, for a parse that builds no PCFG."""
    from nltk import PCFG
    sums: dict[str, float] = {}
    for lhs, p in rules:
        sums[lhs] = sums.get(lhs, 0) + p
    for lhs, p in sums.items():
        if not ((1 - PCFG.EPSILON) < p < (1 + PCFG.EPSILON)):
            raise ValueError(f"Productions for {lhs!r} do not sum to 1")


def _restrict(dist: Distribution, tokens: Sequence[str]) -> dict[str, float]:
    wanted = set(tokens)
    return {tok: p for tok, p in dist.items() if tok in wanted}


# --- bare token sequences (no beliefs) --------------------------------------

PLAIN_HANDS = {"LH": "RH", "RH": "LH", "LeftHand": "RightHand", "RightHand": "LeftHand"}


def categorize(tokens: Sequence[str]) -> list[str]:
    """Lexical category of each token of a bare sentence.

    Hands, grasp types and collaborations are recognised by name; of the rest,
    a token right after an object is the action, any other is an object
    (the only place an action can stand in either grammar).
    """
    cats: list[str] = []
    for tok in tokens:
        if is_hand_token(tok) or tok in PLAIN_HANDS:
            cats.append("H")
        elif tok in GRASP_TYPES:
            cats.append("G")
        elif tok in COLLABORATIONS:
            cats.append("C")
        elif cats and cats[-1] == "O":
            cats.append("A")
        else:
            cats.append("O")
    return cats


def by_category(tokens: Sequence[str]) -> dict[str, list[str]]:
    """Each category's distinct tokens, in order of appearance."""
    out: dict[str, list[str]] = {}
    for tok, cat in zip(tokens, categorize(tokens)):
        if tok not in out.setdefault(cat, []):
            out[cat].append(tok)
    return out


def uniform(items: Sequence[str]) -> dict[str, float]:
    return {t: 1.0 / len(items) for t in items}


def hand_inventory(persons: Sequence[int], min_persons: int = 1) -> list[str]:
    """Both hands of each person (0-based ids), plus the hands of the lowest
    unused ids until there are ``min_persons`` persons.

    Sized by the persons that exist, never by the largest id: a hand of
    person 10**9 adds two hands, not two billion.
    """
    chosen = sorted(set(persons))
    spare = 0
    while len(chosen) < min_persons:
        if spare not in chosen:
            chosen.append(spare)
        spare += 1
    return [Hand(p, side).token for p in sorted(chosen) for side in (Side.LEFT, Side.RIGHT)]


def bare_hands(hand_tokens: Sequence[str], min_persons: int = 1) -> list[str]:
    """The hand inventory for a bare sentence: all hands of the persons named
    (``LH``/``RH``-style tokens are kept as they are, with their other side)."""
    persons = [Hand.from_token(t).person for t in hand_tokens if is_hand_token(t)]
    plain = [t for t in hand_tokens if not is_hand_token(t)]
    if plain and not persons:
        return sorted(set(plain) | {PLAIN_HANDS[t] for t in plain})
    return hand_inventory(persons, min_persons) + plain


# --- the registry ------------------------------------------------------------

def preload() -> None:
    """Import nltk's parser now (about a second, most of it nltk's own package
    import): a caller that is about to read a large file can do this in a
    thread while the file is read outside the GIL."""
    with _IMPORTING:
        import nltk.grammar  # noqa: F401
        import nltk.parse.viterbi  # noqa: F401


#: held while nltk is first imported: a second thread importing it meanwhile
#: would be handed its half-made modules (nltk's imports are circular)
_IMPORTING = threading.Lock()
