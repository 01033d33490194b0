"""``run(detections, params)``: every stage in order, every intermediate kept."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

from .actions import ActionModel, AlignedActions
from .detections import Detections
from .grammar import Grammar, GrammarInput, ParseError
from .grammars import auto_order
from .grammars import get as get_grammar
from .interactions import Found, detect
from .lru import LRU
from .pairing import Pairing, pair
from .params import Params
from .result import Result
from .sentences import Sentence, compose


class StageClock(dict):
    """Seconds per stage, in order: ``lap(name)`` closes the stage that just ran."""

    def __init__(self):
        super().__init__()
        self._clock = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self[name] = now - self._clock
        self._clock = now


def run(detections: Detections, params: Params | None = None,
        actions: ActionModel | None = None, *, find: Callable | None = None,
        pairer: Callable | None = None, parse: Callable | None = None,
        aligned: AlignedActions | None = None) -> Result:
    """The whole pipeline. ``pairer``/``find``/``parse`` swap in other Alg. 1,
    Alg. 2 and parse stages with the same signatures (``reference.py`` runs
    the literal loops this way; ``incremental.py`` its memoised stages;
    ``collabviz.sweep`` a memoised pairing and no parse). A ``find`` returns a
    ``Found`` (interactions and what decided them) or, like the literal loops,
    the bare list: that result then carries no decisions. ``aligned``: the
    model's table over these detections' labels, when the caller keeps it
    (a sweep runs one clip thousands of times)."""
    params = params or Params()
    model = actions or ActionModel.default()
    timings = StageClock()
    lap = timings.lap

    aligned = aligned if aligned is not None else model.aligned(detections.labels)
    pairing = (pairer or pair)(detections, params)
    lap("pairing")
    found = (find or detect)(detections, pairing, params)
    interactions = found.interactions if isinstance(found, Found) else list(found)
    lap("interactions")
    composed = compose(detections, pairing, aligned, interactions)
    sentences = composed.sentences
    lap("sentences")
    sentences = [(parse or parse_sentence)(s, detections, pairing, params, aligned.actions) for s in sentences]
    lap("parsing")
    return Result(params, detections, pairing, interactions, sentences, model, timings,
                  found if isinstance(found, Found) else None, composed.told)


def parse_sentence(s: Sentence, det: Detections, pairing: Pairing, params: Params,
                   action_names: tuple[str, ...]) -> Sentence:
    """The sentence with its Viterbi tree, lexical rules from its beliefs.

    ``params.grammar`` names a grammar of the registry, or ``auto``: the
    first grammar (by rank) that can spell the sentence.
    """
    return parsed(s, params, spell(s, det, pairing, params, action_names))


def spell(s: Sentence, det: Detections, pairing: Pairing, params: Params,
          action_names: tuple[str, ...]) -> tuple[Grammar, GrammarInput] | None:
    """The grammar that parses ``s`` and the sentence as its terminals and
    lexicon; None if no grammar allowed can express it."""
    candidates = auto_order() if params.grammar == "auto" else [get_grammar(params.grammar)]
    for grammar in candidates:
        spelled = grammar.sentence_input(s, det, pairing, action_names)
        if spelled is not None:
            return grammar, spelled
    return None


def parsed(s: Sentence, params: Params, spelled: tuple[Grammar, GrammarInput] | None,
           charts: LRU | None = None) -> Sentence:
    """``s`` parsed from its spelling (``spell``): what ``parse_sentence`` fills in.
    ``charts``: ``Grammar.parse``'s memo of charts by tokens (a caller that parses
    the same sentences again under other beliefs keeps one)."""
    if spelled is None:
        return replace(s, parse_error=f"the {params.grammar} grammar cannot express a "
                                      f"{s.kind.value.replace('_', ' ')} sentence")
    grammar, spelled = spelled
    s = replace(s, parse_tokens=spelled.tokens, grasps=spelled.grasps or {})
    try:
        return replace(s, parse=grammar.parse(spelled.tokens, spelled.lexicon, charts))
    except ParseError as exc:  # a sentence the grammar cannot derive is reported, not fatal
        return replace(s, parse_error=str(exc))
