"""``run(detections, params)``: every stage in order, every intermediate kept."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .actions import ActionModel
from .detections import Detections
from .grammar import ParseError, parse
from .interactions import find_interactions
from .pairing import NONE, Pairing, pair
from .params import Params
from .result import Result
from .sentences import Sentence, build_sentences
from .types import COLLABORATIONS, GRASP_TYPES, SentenceKind


def run(detections: Detections, params: Params | None = None,
        actions: ActionModel | None = None, *, find: Callable | None = None,
        pairer: Callable | None = None) -> Result:
    """The whole pipeline. ``pairer``/``find`` swap in other Alg. 1/Alg. 2
    detection stages (``reference.py`` uses this to run the literal loops)."""
    params = params or Params()
    model = actions or ActionModel.default()
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    aligned = model.aligned(detections.labels)
    pairing = (pairer or pair)(detections, params)
    lap("pairing")
    interactions = (find or find_interactions)(detections, pairing, params)
    lap("interactions")
    sentences = build_sentences(detections, pairing, aligned, interactions)
    lap("sentences")
    for s in sentences:
        parse_sentence(s, detections, pairing, params, aligned.actions)
    lap("parsing")
    return Result(params, detections, pairing, interactions, sentences, model, timings)


def parse_sentence(s: Sentence, det: Detections, pairing: Pairing, params: Params,
                   action_names: tuple[str, ...]) -> None:
    """Fill ``s.parse`` with the Viterbi tree, lexical rules from its beliefs."""
    grasps = _grasp_beliefs(s, det, pairing) if params.grammar == "auto" else None
    try:
        if grasps is not None:
            s.grasps = grasps
            s.parse_tokens, lexicon = _yang_input(s, det, grasps, action_names)
            s.parse = parse(s.parse_tokens, "yang", lexicon)
        else:
            s.parse_tokens, lexicon = s.tokens, _collab_lexicon(s, det, action_names)
            s.parse = parse(s.parse_tokens, "collab", lexicon)
    except ParseError as exc:  # a sentence the grammar cannot derive is reported, not fatal
        s.parse_error = str(exc)


def _collab_lexicon(s: Sentence, det: Detections,
                    action_names: tuple[str, ...]) -> dict[str, dict[str, float]]:
    persons = max(max(det.persons, default=0) + 1, 2)  # Fig. 3: at least two persons' hands
    hands = [f"{side}H_P{p + 1}" for p in range(persons) for side in "LR"]
    objects = np.mean(list(s.beliefs.values()), axis=0)
    lex = {"H": dict.fromkeys(hands, 1.0 / len(hands)),
           "O": dict(zip(det.labels, objects.tolist()))}
    if s.action_probs is not None:
        lex["A"] = dict(zip(action_names, s.action_probs.tolist()))
    collab = [t for t in s.tokens if t in COLLABORATIONS]
    if collab:
        lex["C"] = {collab[0]: 1.0}
    return lex


def _grasp_beliefs(s: Sentence, det: Detections, pairing: Pairing) -> dict[str, np.ndarray] | None:
    """Yang et al.: each hand's grasp beliefs summed over the sentence span, normalised.

    Only for single-person sentences whose hands all carry grasp types.
    """
    if det.hand_grasp is None or s.kind not in (SentenceKind.TWO_HANDS, SentenceKind.ONE_HAND):
        return None
    out = {}
    for hand in s.hands:
        h = det.hands.index(hand)
        span = slice(s.start, s.end + 1)
        held = pairing.kept_object[span, h] != NONE
        g = det.hand_grasp[span, h][held]
        g = g[~np.isnan(g[:, 0])]
        if not len(g):
            return None
        total = g.sum(axis=0)
        out[hand.token] = total / total.sum()
    return out


def _yang_input(s: Sentence, det: Detections, grasps: dict[str, np.ndarray],
                action_names: tuple[str, ...]):
    person = s.hands[0].person
    hands = [f"LH_P{person + 1}", f"RH_P{person + 1}"]
    tool_belief, target_belief = s.beliefs[s.tool], s.beliefs[s.target]
    first = s.hands[0].token
    g1 = GRASP_TYPES[int(np.argmax(grasps[first]))]
    lex = {"H": dict.fromkeys(hands, 0.5),
           "G1": dict(zip(GRASP_TYPES, grasps[first].tolist())),
           "O1": dict(zip(det.labels, tool_belief.tolist())),
           "O2": dict(zip(det.labels, target_belief.tolist())),
           "A": dict(zip(action_names, s.action_probs.tolist()))}
    if s.kind is SentenceKind.TWO_HANDS:
        second = s.hands[1].token
        lex["G2"] = dict(zip(GRASP_TYPES, grasps[second].tolist()))
        g2 = GRASP_TYPES[int(np.argmax(grasps[second]))]
        h1, o1, act, h2, o2 = s.tokens
        return (h1, g1, o1, act, h2, g2, o2), lex
    h1, o1, act, o2 = s.tokens
    return (h1, g1, o1, act, o2), lex
