"""``Incremental(detections).run(params)``: ``pipeline.run`` that recomputes
only the stages a parameter change affects.

A live tuning panel re-runs the same clip hundreds of times, changing one knob
at a time. Most knobs reach only part of the pipeline:

* pairing (Alg. 1) reads the thresholds, the distance, K1, K2 and the scores;
  a new pairing still re-uses what thresholds and K do not change (round 1's
  distances, the cue values already measured: ``pipeline.memo``);
* interactions (Alg. 2) read the pairing, q1, q2 and K2; sentences are built
  from them (cheap, rebuilt every run; a parse fills in a copy);
* a parse depends only on the sentence as its grammar spells it (the
  terminals and their probabilities, and the grasps under its span:
  ``parse_key``), and most sentences survive most changes (all of them
  survive a q1/q2 change that does not move them, and a grammar switch that
  picks the same grammar), so each parse is looked up, not redone. A
  threshold or K change moves the beliefs of the tracks whose pairs it
  changes: the sentences that name them keep their tokens, so their
  charts (``pipeline.viterbi``, memoised by tokens) are re-scored with the
  new beliefs instead of parsed again.

Which knobs a stage *ignores* follows from one declaration, each knob's
earliest stage (``params.knob(first_read_by=...)``); a knob added to
``Params`` later without one is taken to affect every stage, so the
memoisation can only be too cautious, never wrong. Every stage is the
library's own function, called exactly as ``pipeline.run`` calls it; the
result equals a fresh ``run`` (``tests/test_incremental.py`` checks it over
random clips and random parameter sequences).

Caches are small LRUs (a few pairings, a few thousand parses), so memory stays
bounded however long a session lasts.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .actions import ActionModel
from .detections import Detections
from .grammar import Grammar, GrammarInput
from .interactions import Found, detect
from .lru import LRU
from .memo import PairingMemo
from .pairing import Pairing, pair
from .params import Params, ignored_by
from .result import Result
from .run import parsed, spell
from .run import run as pipeline_run
from .sentences import Sentence

#: knobs each stage does not read (everything else is part of its key), from
#: each knob's declared first stage (``params.knob(first_read_by=...)``)
PAIRING_IGNORES = ignored_by("pairing")
INTERACTIONS_IGNORES = ignored_by("interactions")

#: the Sentence fields ``parse_sentence`` fills in (those with defaults)
PARSED_FIELDS = tuple(f.name for f in dataclasses.fields(Sentence)
                      if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING)


class Incremental:
    """Memoised runs over one clip's detections (the detections never change)."""

    def __init__(self, detections: Detections, actions: ActionModel | None = None,
                 pairings: int = 4, interactions: int = 8, parses: int = 4096, charts: int = 4096):
        self.detections = detections
        self.model = actions or ActionModel.default()
        self.pairings = LRU(pairings)
        self.memo = PairingMemo(detections)
        self.interactions = LRU(interactions)
        self.parses = LRU(parses)
        self.charts = LRU(charts)   # a sentence's chart by its tokens: new beliefs re-score it

    def pairing_key(self, params: Params) -> tuple:
        """Equal for two parameter sets exactly when their pairings are equal."""
        return params.key(PAIRING_IGNORES)

    def interactions_key(self, params: Params) -> tuple:
        return params.key(INTERACTIONS_IGNORES)

    def run(self, params: Params | None = None) -> Result:
        """``pipeline.run``, each stage looked up in its memo first."""
        return pipeline_run(self.detections, params or Params(), self.model,
                            pairer=self._pair, find=self._find, parse=self._parse)

    def _pair(self, det: Detections, params: Params) -> Pairing:
        return self.pairings.get_or_make(self.pairing_key(params), lambda: pair(det, params, self.memo))

    def _find(self, det: Detections, pairing: Pairing, params: Params) -> Found:
        found = self.interactions.get_or_make(self.interactions_key(params),
                                              lambda: detect(det, pairing, params))
        # each result its own list (the memo's stays as found); the decisions are read-only
        return dataclasses.replace(found, interactions=list(found.interactions))

    def _parse(self, s: Sentence, det: Detections, pairing: Pairing, params: Params,
               action_names: tuple[str, ...]) -> Sentence:
        spelled = spell(s, det, pairing, params, action_names)

        def fresh() -> dict:
            done = parsed(s, params, spelled, self.charts)
            return {name: getattr(done, name) for name in PARSED_FIELDS}
        key = parse_key(spelled) if spelled is not None else ("unspelled", params.grammar, s.kind)
        return dataclasses.replace(s, **self.parses.get_or_make(key, fresh))


def parse_key(spelled: tuple[Grammar, GrammarInput]) -> tuple:
    """Everything a parse reads: the grammar, the terminals, the probability of
    each terminal under each category (only those the sentence holds: the rest
    of a distribution is one ``<other>`` rule whatever it is), and the grasp
    beliefs the sentence carries. Sentences that differ elsewhere (their span,
    the beliefs of labels they do not name) share one parse."""
    grammar, inp = spelled
    wanted = set(inp.tokens)
    lexicon = tuple((cat, tuple((tok, float(p)) for tok, p in dist.items() if tok in wanted))
                    for cat, dist in inp.lexicon.items())
    grasps = tuple((hand, np.asarray(g, dtype=float).tobytes()) for hand, g in (inp.grasps or {}).items())
    return grammar.name, inp.tokens, lexicon, grasps
