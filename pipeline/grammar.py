"""The two probabilistic action grammars, parsed with nltk's ViterbiParser.

* ``collab`` — Zhang et al. Fig. 3: HP → H O | HP AP | HP CP (1/3 each),
  AP → A O | A HP (1/2), CP → C HP (1), H → one of the clip's hands
  (uniform), C/O/A → terminals weighted by the beliefs.
* ``yang`` — Yang et al. Table 3: AP → G1 O1 | G2 O2 | A O2 | A HP (1/4),
  HP → H AP | HP AP (1/2), H → the person's two hands (1/2), G1/G2/O1/O2/A
  weighted by the beliefs.

Each sentence gets its own grammar whose lexical rules carry that sentence's
beliefs. Only the tokens that occur in the sentence are spelled out; the
remaining mass of each distribution goes to one ``<other>`` terminal, which
keeps every rule set summing to 1 (a valid PCFG) while the parser only
ever considers rules that can match. Tree probabilities are unchanged by this.

Reverse parsing (``commands``) reads each hand phrase's *head* — the hand and
object that act next. For HP → HP CP the head is the collaborator inside the
CP: in Fig. 3 a Holding sentence has two equally probable trees (the action
phrase attached inside or outside the collaboration phrase) and this rule
reads the same commands from both, in the same order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Mapping, Sequence

from .types import COLLABORATIONS, GRASP_TYPES, is_hand_token

if TYPE_CHECKING:  # nltk's package import costs ~0.5 s: loaded on the first parse only
    from nltk import PCFG
    from nltk.grammar import ProbabilisticProduction
    from nltk.tree import Tree

OTHER = "<other>"
GRAMMARS = ("collab", "yang")
_FLOOR = 1e-12  # a token the beliefs give 0 still parses, at a tiny probability

_COLLAB_RULES = [("HP", ("H", "O"), 1 / 3), ("HP", ("HP", "AP"), 1 / 3), ("HP", ("HP", "CP"), 1 / 3),
                 ("AP", ("A", "O"), 0.5), ("AP", ("A", "HP"), 0.5), ("CP", ("C", "HP"), 1.0)]
_YANG_RULES = [("AP", ("G1", "O1"), 0.25), ("AP", ("G2", "O2"), 0.25), ("AP", ("A", "O2"), 0.25),
               ("AP", ("A", "HP"), 0.25), ("HP", ("H", "AP"), 0.5), ("HP", ("HP", "AP"), 0.5)]


class ParseError(ValueError):
    pass


@dataclass(frozen=True)
class Parse:
    grammar: str
    tree: Tree
    log_prob: float  # natural log
    commands: tuple[str, ...]

    @property
    def bracketed(self) -> str:
        return bracket(self.tree)


def bracket(tree: Tree | str) -> str:
    """One-line ``(HP (H LH_P1) (O pot))`` form, without nltk's probability suffix."""
    if isinstance(tree, str):
        return tree
    return f"({tree.label()} {' '.join(bracket(k) for k in tree)})"


Distribution = Mapping[str, float]


@lru_cache(maxsize=None)
def _structure(name: str) -> tuple[ProbabilisticProduction, ...]:
    from nltk import Nonterminal
    from nltk.grammar import ProbabilisticProduction
    rules = {"collab": _COLLAB_RULES, "yang": _YANG_RULES}[name]
    return tuple(ProbabilisticProduction(Nonterminal(lhs), [Nonterminal(x) for x in rhs], prob=p)
                 for lhs, rhs, p in rules)


def build_grammar(name: str, lexicon: Mapping[str, Distribution]) -> PCFG:
    """A PCFG from the structural rules of ``name`` plus one distribution per preterminal."""
    from nltk import PCFG, Nonterminal
    productions = list(_structure(name))
    for preterminal, dist in lexicon.items():
        productions += _lexical(preterminal, dist)
    # ViterbiParser never reads left corners; computing them was a third of the cost
    return PCFG(Nonterminal("HP"), productions, calculate_leftcorners=False)


def _lexical(preterminal: str, dist: Distribution) -> list[ProbabilisticProduction]:
    from nltk import Nonterminal
    from nltk.grammar import ProbabilisticProduction
    lhs = Nonterminal(preterminal)
    probs = {tok: max(float(p), _FLOOR) for tok, p in dist.items()}
    total = sum(probs.values())
    rest = 1.0 - total
    if total > 1.0:  # floors pushed it over: renormalise the spelled-out tokens
        probs = {tok: p / total for tok, p in probs.items()}
        rest = 0.0
    out = [ProbabilisticProduction(lhs, [tok], prob=p) for tok, p in probs.items()]
    if rest > 1e-12:
        out.append(ProbabilisticProduction(lhs, [OTHER], prob=rest))
    elif out:  # absorb rounding so nltk's sum check passes exactly
        out[-1] = ProbabilisticProduction(lhs, out[-1].rhs(), prob=out[-1].prob() + rest)
    return out


def parse(tokens: Sequence[str], grammar: str, lexicon: Mapping[str, Distribution]) -> Parse:
    """The Viterbi tree of ``tokens`` and the commands read back from it."""
    from nltk.parse import ViterbiParser
    pcfg = build_grammar(grammar, {k: _restrict(v, tokens) for k, v in lexicon.items()})
    trees = list(ViterbiParser(pcfg).parse(list(tokens)))
    if not trees:
        raise ParseError(f"the {grammar} grammar has no parse for: {' '.join(tokens)}")
    tree = trees[0]
    return Parse(grammar, tree, math.log(tree.prob()), tuple(commands(tree)))


def _restrict(dist: Distribution, tokens: Sequence[str]) -> dict[str, float]:
    wanted = set(tokens)
    return {tok: p for tok, p in dist.items() if tok in wanted}


# --- parsing bare token sequences (no beliefs) ------------------------------

def categorize(tokens: Sequence[str]) -> list[str]:
    """Lexical category of each token of a bare sentence.

    Hands, grasp types and collaborations are recognised by name; of the rest,
    a token right after an object is the action, any other is an object
    (the only place an action can stand in either grammar).
    """
    cats: list[str] = []
    for tok in tokens:
        if is_hand_token(tok) or tok in ("LH", "RH", "LeftHand", "RightHand"):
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


def uniform_lexicon(tokens: Sequence[str], grammar: str,
                    hands: Sequence[str] | None = None) -> dict[str, dict[str, float]]:
    """Each category's distinct tokens equally likely — parsing with no beliefs.

    ``hands`` is the hand inventory H ranges over; by default the hands of
    every person the sentence names, and at least two persons for ``collab``
    (Fig. 3's four hands).
    """
    cats = categorize(tokens)
    by_cat: dict[str, list[str]] = {}
    for tok, cat in zip(tokens, cats):
        by_cat.setdefault(cat, [])
        if tok not in by_cat[cat]:
            by_cat[cat].append(tok)
    if hands is None:
        hands = hand_inventory(by_cat.get("H", []), min_persons=2 if grammar == "collab" else 1)

    def uniform(items):
        return {t: 1.0 / len(items) for t in items}

    lex = {"H": uniform(list(hands))}
    if grammar == "collab":
        for cat in ("O", "A", "C"):
            if by_cat.get(cat):
                lex[cat] = uniform(by_cat[cat])
    else:
        for cat, pre in (("O", ("O1", "O2")), ("G", ("G1", "G2")), ("A", ("A",))):
            for p in pre:
                if by_cat.get(cat):
                    lex[p] = uniform(by_cat[cat])
        if by_cat.get("C"):
            raise ParseError("Yang's grammar has no collaboration terminals; use --grammar collab")
    return lex


def hand_inventory(hand_tokens: Sequence[str], min_persons: int = 1) -> list[str]:
    """All hands of the persons named (LH/RH style tokens are kept as they are)."""
    persons: set[int] = set()
    plain = []
    for tok in hand_tokens:
        if is_hand_token(tok):
            persons.add(int(tok[4:]))
        else:
            plain.append(tok)
    if plain and not persons:
        pair = {"LH": "RH", "RH": "LH", "LeftHand": "RightHand", "RightHand": "LeftHand"}
        return sorted(set(plain) | {pair[t] for t in plain})
    top = max(persons | {min_persons})
    return [f"{s}H_P{p}" for p in range(1, top + 1) for s in "LR"] + plain


# --- reverse parsing --------------------------------------------------------

@dataclass(frozen=True)
class _Head:
    hand: str
    obj: str | None


_PHASE = {"Grasp": 0, "HoldFor": 1, "HandOver": 1, "Action": 2}


def commands(tree: Tree) -> list[str]:
    """The tree's post-order commands, stably grouped grasp → collaborate → act.

    The grouping is what makes the two tied Holding trees read back the same
    plan (the holder holds before the user acts), and it is Table 4's order.
    """
    out: list[str] = []
    _walk(tree, out)
    return sorted(out, key=lambda c: _PHASE[c.split("(")[0].split()[0]])


def _leaf(t: Tree) -> str:
    return t[0] if isinstance(t[0], str) else _leaf(t[0])


def _walk(t: Tree, out: list[str]) -> _Head:
    kids = [k.label() for k in t]
    if t.label() != "HP":
        raise ParseError(f"unexpected phrase {t.label()} at the top of a hand phrase")
    if kids == ["H", "O"]:  # collab: a hand grasps an object
        head = _Head(_leaf(t[0]), _leaf(t[1]))
        out.append(f"Grasp({head.hand}, {head.obj})")
        return head
    if kids == ["H", "AP"]:  # yang: a hand with its grasp or action phrase
        return _action_phrase(_Head(_leaf(t[0]), None), t[1], out)
    if kids == ["HP", "AP"]:
        return _action_phrase(_walk(t[0], out), t[1], out)
    if kids == ["HP", "CP"]:
        giver = _walk(t[0], out)
        collaboration, other = t[1][0], t[1][1]
        taker = _walk(other, out)
        verb = "HoldFor" if _leaf(collaboration) == "Holding" else "HandOver"
        out.append(f"{verb}({giver.hand}, {giver.obj}, {taker.hand})")
        return taker
    raise ParseError(f"unexpected hand phrase HP -> {' '.join(kids)}")


def _action_phrase(head: _Head, ap: Tree, out: list[str]) -> _Head:
    kids = [k.label() for k in ap]
    if kids[0] in ("G1", "G2"):
        obj = _leaf(ap[1])
        out.append(f"Grasp {_leaf(ap[0])}({head.hand}, {obj})")
        return _Head(head.hand, obj)
    verb = _leaf(ap[0])
    subject = head.obj if head.obj is not None else head.hand
    if kids[1] == "HP":
        target = _walk(ap[1], out)
        patient = target.obj if target.obj is not None else target.hand
    else:
        patient = _leaf(ap[1])
    out.append(f"Action {verb}({subject}, {patient})")
    return head
