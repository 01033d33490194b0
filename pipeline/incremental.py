"""``Incremental(detections).run(params)``: ``pipeline.run`` that recomputes
only the stages a parameter change affects.

A live tuning panel re-runs the same clip hundreds of times, changing one knob
at a time. Most knobs reach only part of the pipeline:

* pairing (Alg. 1) reads the thresholds, the distance, K1, K2 and the scores;
* interactions (Alg. 2) read the pairing, q1, q2 and K2; sentences are built
  from them (cheap, rebuilt every run: ``parse_sentence`` fills them in place);
* a parse depends only on what its sentence says (tokens, beliefs, action
  probabilities, the grasps under its span) and the grammar it is parsed
  with, and most sentences survive most changes (all of them survive a q1/q2
  change that does not move them, and a grammar switch that picks the same
  grammar), so each parse is looked up, not redone. A threshold or K change
  moves every track's belief a little, and so re-parses nearly every sentence.

Which knobs a stage *ignores* is listed, not which it reads: a knob added to
``Params`` later is taken to affect every stage until it is listed here, so
the memoisation can only be too cautious, never wrong. Every stage is the
library's own function, called exactly as ``pipeline.run`` calls it; the
result equals a fresh ``run`` (``tests/test_incremental.py`` checks it over
random clips and random parameter sequences).

Caches are small LRUs (a few pairings, a few thousand parses), so memory stays
bounded however long a session lasts.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections import OrderedDict
from typing import Callable, Hashable

import numpy as np

from .actions import ActionModel
from .detections import Detections
from .grammars import auto_order
from .interactions import find_interactions
from .pairing import Pairing, pair
from .params import Params
from .result import Result
from .run import StageClock, parse_sentence
from .sentences import Sentence, build_sentences

#: knobs each stage does not read (everything else is part of its key)
PAIRING_IGNORES = frozenset({"q1", "q2", "grammar"})
INTERACTIONS_IGNORES = frozenset({"grammar"})

#: the Sentence fields ``parse_sentence`` fills in (those with defaults)
PARSED_FIELDS = tuple(f.name for f in dataclasses.fields(Sentence)
                      if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING)


def stage_key(params: Params, ignores: frozenset[str]) -> tuple:
    """The values of the knobs a stage reads, in field order."""
    return tuple((f.name, getattr(params, f.name)) for f in dataclasses.fields(params)
                 if f.name not in ignores)


class LRU:
    """A tiny least-recently-used map; ``get_or_make`` is the only way in."""

    def __init__(self, size: int):
        self.size = size
        self.items: OrderedDict[Hashable, object] = OrderedDict()
        self.hits = self.misses = 0

    def get_or_make(self, key: Hashable, make: Callable[[], object]):
        if key in self.items:
            self.items.move_to_end(key)
            self.hits += 1
            return self.items[key]
        self.misses += 1
        value = self.items[key] = make()
        if len(self.items) > self.size:
            self.items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self.items)


class Incremental:
    """Memoised runs over one clip's detections (the detections never change)."""

    def __init__(self, detections: Detections, actions: ActionModel | None = None,
                 pairings: int = 4, interactions: int = 8, parses: int = 4096):
        self.detections = detections
        self.model = actions or ActionModel.default()
        self.aligned = self.model.aligned(detections.labels)
        self.pairings = LRU(pairings)
        self.interactions = LRU(interactions)
        self.parses = LRU(parses)

    def pairing_key(self, params: Params) -> tuple:
        """Equal for two parameter sets exactly when their pairings are equal."""
        return stage_key(params, PAIRING_IGNORES)

    def interactions_key(self, params: Params) -> tuple:
        return stage_key(params, INTERACTIONS_IGNORES)

    def run(self, params: Params | None = None) -> Result:
        params = params or Params()
        det = self.detections
        timings = StageClock()
        lap = timings.lap

        pairing: Pairing = self.pairings.get_or_make(self.pairing_key(params), lambda: pair(det, params))
        lap("pairing")
        found = self.interactions.get_or_make(self.interactions_key(params),
                                              lambda: find_interactions(det, pairing, params))
        lap("interactions")
        sentences = build_sentences(det, pairing, self.aligned, list(found))
        lap("sentences")
        sentences = [self._parse(s, pairing, params) for s in sentences]
        lap("parsing")
        return Result(params, det, pairing, list(found), sentences, self.model, timings)

    def _parse(self, s: Sentence, pairing: Pairing, params: Params) -> Sentence:
        def fresh() -> dict:
            parsed = parse_sentence(s, self.detections, pairing, params, self.aligned.actions)
            return {name: getattr(parsed, name) for name in PARSED_FIELDS}
        return dataclasses.replace(s, **self.parses.get_or_make(self.parse_key(s, pairing, params), fresh))

    def parse_key(self, s: Sentence, pairing: Pairing, params: Params) -> tuple:
        """Everything ``parse_sentence`` reads: the grammar, the sentence's tokens,
        hands, beliefs and action probabilities, and, when the clip carries grasp
        types, the frames of its span in which its hands hold something."""
        digest = hashlib.blake2b(digest_size=16)
        for track in sorted(s.beliefs):
            digest.update(np.int64(track).tobytes())
            digest.update(np.ascontiguousarray(s.beliefs[track], dtype=np.float64).tobytes())
        if s.action_probs is not None:
            digest.update(np.ascontiguousarray(s.action_probs, dtype=np.float64).tobytes())
        grasp_span = ()
        if self.detections.hand_grasp is not None:
            slots = [self.detections.hands.index(h) for h in s.hands]
            held = pairing.kept_object[s.start:s.end + 1, slots]
            digest.update(np.ascontiguousarray(held).tobytes())
            grasp_span = (s.start, s.end)
        return (self.grammar_of(s, pairing, params), s.kind, s.tokens, tuple(h.token for h in s.hands),
                s.tool, s.target, grasp_span, digest.digest())

    def grammar_of(self, s: Sentence, pairing: Pairing, params: Params) -> str | None:
        """The grammar ``parse_sentence`` will use: the one named, or for ``auto``
        the first by rank that can spell the sentence (its documented rule). A
        switch between ``auto`` and the grammar it picks anyway re-uses the parses."""
        if params.grammar != "auto":
            return params.grammar
        for grammar in auto_order():
            if grammar.sentence_input(s, self.detections, pairing, self.aligned.actions) is not None:
                return grammar.name
        return None
