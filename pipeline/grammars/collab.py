"""Zhang et al. Fig. 3, the collaborative grammar.

HP → H O | HP AP | HP CP (1/3 each), AP → A O | A HP (1/2), CP → C HP (1);
H ranges over the clip's hands (uniform; at least two persons' hands, as in
Fig. 3), C/O/A over terminals weighted by the sentence's beliefs.

Fig. 3 gives a Holding sentence two trees of exactly equal probability (the
action phrase inside or outside the collaboration phrase); the readers take
the collaborator as the head after a CP, so both read back the same plan.
"""

from __future__ import annotations

import numpy as np

from ..grammar import Grammar, GrammarInput, by_category, bare_hands, hand_inventory, rule, uniform
from ..types import COLLABORATIONS
from . import readers as r

MIN_PERSONS = 2


class Collab(Grammar):
    name = "collab"
    summary = "Zhang et al. Fig. 3: two persons' hands, Holding and Handover"
    auto_rank = 1
    rules = (rule("HP", "H O", 1 / 3, r.grasp), rule("HP", "HP AP", 1 / 3, r.phrase_after),
             rule("HP", "HP CP", 1 / 3, r.phrase_after),
             rule("AP", "A O", 0.5, r.action_on_object), rule("AP", "A HP", 0.5, r.action_on_hand),
             rule("CP", "C HP", 1.0, r.collaboration))

    def sentence_input(self, s, det, pairing, action_names):
        objects = np.mean(list(s.beliefs.values()), axis=0)
        lex = {"H": uniform(hand_inventory(det.persons, MIN_PERSONS)),
               "O": dict(zip(det.labels, objects.tolist()))}
        if s.action_probs is not None:
            lex["A"] = dict(zip(action_names, s.action_probs.tolist()))
        collab = [t for t in s.tokens if t in COLLABORATIONS]
        if collab:
            lex["C"] = {collab[0]: 1.0}
        return GrammarInput(s.tokens, lex)

    def bare_lexicon(self, tokens):
        cats = by_category(tokens)
        lex = {"H": uniform(bare_hands(cats.get("H", []), MIN_PERSONS))}
        for cat in ("O", "A", "C"):
            if cats.get(cat):
                lex[cat] = uniform(cats[cat])
        return lex


GRAMMAR = Collab()
