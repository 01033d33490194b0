"""Alg. 2, construction half: interactions → visual sentences.

Rules where the pseudocode is loose (docs/pipeline.md):

* A tool action is reported once, in its most specific form: Holding when
  the acted-on object is held by another person, two hands when it is held
  by the same person's other hand, one hand only when no such sentence
  already covers that hand and pair of objects.
* Which of two mutually touching objects is the tool: if only one was seen
  acting on the other (round 2), that one. If both, the one with more
  tool-like labels (``TOOL_STRENGTH`` under its belief), then the direction
  whose eq. (1) top action is more probable, then the right hand / the
  later person as the user. Never list order.
* One sentence per interaction: when several hand combinations describe the
  same Holding (a pot held with both hands) or Handover, the longest-lasting
  one is reported, ties to the earliest, then to hand order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .actions import AlignedActions, action_token, canonical
from .detections import Detections
from .grammar import Parse
from .interactions import Interaction
from .pairing import Pairing
from .types import TOOL_STRENGTH, Hand, SentenceKind


@dataclass
class Sentence:
    kind: SentenceKind
    tokens: tuple[str, ...]
    start: int
    end: int
    hands: tuple[Hand, ...]
    tool: int | None            # track id of the tool (None for a handover)
    target: int                 # track id of the object acted on / handed over
    beliefs: dict[int, np.ndarray]  # track id -> normalised label belief
    action_probs: np.ndarray | None
    parse: Parse | None = None
    parse_tokens: tuple[str, ...] = ()
    parse_error: str | None = None
    grasps: dict[str, np.ndarray] = field(default_factory=dict)


def tool_strength(belief: np.ndarray, labels: tuple[str, ...]) -> float:
    weights = np.array([TOOL_STRENGTH.get(canonical(l), 0.0) for l in labels])
    return float(belief @ weights)


def orient(det: Detections, pairing: Pairing, actions: AlignedActions,
           it: Interaction) -> tuple[int, int]:
    """(index of the tool side, index of the acted-on side) within ``it.hands``."""
    if it.a_on_b and not it.b_on_a:
        return 0, 1
    if it.b_on_a and not it.a_on_b:
        return 1, 0
    ba, bb = (pairing.belief[o] for o in it.objects)
    sa, sb = tool_strength(ba, det.labels), tool_strength(bb, det.labels)
    if abs(sa - sb) > 1e-9:
        return (0, 1) if sa > sb else (1, 0)
    ca, cb = actions.predict(ba, bb).max(), actions.predict(bb, ba).max()
    if abs(ca - cb) > 1e-9:
        return (0, 1) if ca > cb else (1, 0)
    a, b = (det.hands[h] for h in it.hands)
    b_is_user = (b.person > a.person) if a.person != b.person else (b.side.value == "right")
    return (1, 0) if b_is_user else (0, 1)


def build_sentences(det: Detections, pairing: Pairing, actions: AlignedActions,
                    interactions: list[Interaction]) -> list[Sentence]:
    def label(obj_slot: int) -> str:  # the normalised belief's top label (Alg. 1, line 38)
        return det.labels[int(np.argmax(pairing.belief[obj_slot]))]

    def token(hand_slot: int) -> str:
        return det.hands[hand_slot].token

    def track(obj_slot: int) -> int:
        return det.tracks[obj_slot]

    chosen: dict[tuple, tuple[tuple, Sentence]] = {}
    covered: set[tuple[int, frozenset]] = set()  # (hand slot, {objects}) already told
    one_hand: list[Interaction] = []

    def offer(key, it: Interaction, sentence: Sentence):
        rank = (-it.frames, it.start, tuple(det.hands[h].sort_key() for h in it.hands))
        if key not in chosen or rank < chosen[key][0]:
            chosen[key] = (rank, sentence)

    for it in interactions:
        if it.kind is SentenceKind.ONE_HAND:
            one_hand.append(it)
            continue
        if it.kind is SentenceKind.HANDOVER:
            giver, taker = it.hands
            obj = it.objects[0]
            s = Sentence(it.kind, (token(giver), label(obj), "Handover", token(taker), label(obj)),
                         it.start, it.end, (det.hands[giver], det.hands[taker]), None, track(obj),
                         {track(obj): pairing.belief[obj]}, None)
            offer(("handover", obj, det.hands[giver].person, det.hands[taker].person), it, s)
            continue
        t_side, o_side = orient(det, pairing, actions, it)
        user, holder = it.hands[t_side], it.hands[o_side]
        tool, obj = it.objects[t_side], it.objects[o_side]
        probs = actions.predict(pairing.belief[tool], pairing.belief[obj])
        act = action_token(probs, actions.actions)
        covered.update({(user, frozenset(it.objects)), (holder, frozenset(it.objects))})
        beliefs = {track(tool): pairing.belief[tool], track(obj): pairing.belief[obj]}
        if it.kind is SentenceKind.HOLDING:
            tokens = (token(holder), label(obj), "Holding", token(user), label(tool), act, label(obj))
            s = Sentence(it.kind, tokens, it.start, it.end, (det.hands[holder], det.hands[user]),
                         track(tool), track(obj), beliefs, probs)
            offer(("holding", tool, obj, det.hands[holder].person, det.hands[user].person), it, s)
        else:
            tokens = (token(user), label(tool), act, token(holder), label(obj))
            s = Sentence(it.kind, tokens, it.start, it.end, (det.hands[user], det.hands[holder]),
                         track(tool), track(obj), beliefs, probs)
            offer(("two_hands", user, holder, tool, obj), it, s)

    sentences = [s for _, s in chosen.values()]
    for it in one_hand:
        (h,), (tool, obj) = it.hands, it.objects
        if (h, frozenset(it.objects)) in covered:
            continue
        probs = actions.predict(pairing.belief[tool], pairing.belief[obj])
        tokens = (token(h), label(tool), action_token(probs, actions.actions), label(obj))
        sentences.append(Sentence(it.kind, tokens, it.start, it.end, (det.hands[h],),
                                  track(tool), track(obj),
                                  {track(tool): pairing.belief[tool], track(obj): pairing.belief[obj]},
                                  probs))
    order = {k: i for i, k in enumerate(SentenceKind)}
    sentences.sort(key=lambda s: (s.start, order[s.kind], s.end, s.tokens))
    return sentences
