"""Yang et al. 2015 Table 3, the single-person grammar with grasp types.

AP → G1 O1 | G2 O2 | A O2 | A HP (1/4), HP → H AP | HP AP (1/2); H ranges
over the person's two hands (1/2), G1/G2/O1/O2/A over terminals weighted by
the beliefs. It spells a sentence only when every hand of it carries grasp
types: one person's two-hand or one-hand action.
"""

from __future__ import annotations

import numpy as np

from ..grammar import Grammar, GrammarInput, ParseError, bare_hands, by_category, hand_inventory, rule, uniform
from ..types import GRASP_TYPES, NONE, SentenceKind
from . import readers as r


class Yang(Grammar):
    name = "yang"
    summary = "Yang et al. 2015 Table 3: one person's hands with grasp types"
    auto_rank = 0
    rules = (rule("AP", "G1 O1", 0.25, r.typed_grasp), rule("AP", "G2 O2", 0.25, r.typed_grasp),
             rule("AP", "A O2", 0.25, r.action_on_object), rule("AP", "A HP", 0.25, r.action_on_hand),
             rule("HP", "H AP", 0.5, r.hand_then_phrase), rule("HP", "HP AP", 0.5, r.phrase_after))

    def sentence_input(self, s, det, pairing, action_names):
        grasps = grasp_beliefs(s, det, pairing)
        if grasps is None:
            return None
        actor = s.actor.token
        lex = {"H": uniform(hand_inventory([s.actor.person])),
               "G1": dict(zip(GRASP_TYPES, grasps[actor].tolist())),
               "O1": dict(zip(det.labels, s.beliefs[s.tool].tolist())),
               "O2": dict(zip(det.labels, s.beliefs[s.target].tolist())),
               "A": dict(zip(action_names, s.action_probs.tolist()))}
        tokens = (actor, _top_grasp(grasps[actor]), s.tool_label, s.action)
        if s.kind is SentenceKind.TWO_HANDS:
            partner = s.partner.token
            lex["G2"] = dict(zip(GRASP_TYPES, grasps[partner].tolist()))
            tokens += (partner, _top_grasp(grasps[partner]), s.target_label)
        else:
            tokens += (s.target_label,)
        return GrammarInput(tokens, lex, grasps)

    def bare_lexicon(self, tokens):
        cats = by_category(tokens)
        if cats.get("C"):
            raise ParseError("Yang's grammar has no collaboration terminals; use --grammar collab")
        lex = {"H": uniform(bare_hands(cats.get("H", [])))}
        for cat, preterminals in (("O", ("O1", "O2")), ("G", ("G1", "G2")), ("A", ("A",))):
            for p in preterminals:
                if cats.get(cat):
                    lex[p] = uniform(cats[cat])
        return lex


def _top_grasp(belief: np.ndarray) -> str:
    return GRASP_TYPES[int(np.argmax(belief))]


def grasp_beliefs(s, det, pairing) -> dict[str, np.ndarray] | None:
    """Each hand's grasp beliefs summed over the frames of the sentence in
    which it holds an object, normalised (Yang et al.). None unless this is a
    single-person sentence and every hand of it carries grasp types then."""
    if det.hand_grasp is None or s.kind not in (SentenceKind.TWO_HANDS, SentenceKind.ONE_HAND):
        return None
    out = {}
    span = slice(s.start, s.end + 1)
    for hand in s.hands:
        h = det.hands.index(hand)
        held = pairing.kept_object[span, h] != NONE
        g = det.hand_grasp[span, h][held]
        g = g[~np.isnan(g[:, 0])]
        if not len(g):
            return None
        total = g.sum(axis=0)
        out[hand.token] = total / total.sum()
    return out


GRAMMAR = Yang()
