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
from functools import cached_property
from typing import Mapping, Sequence

import numpy as np

from .actions import AlignedActions, action_token, canonical
from .detections import Detections
from .grammar import Parse
from .interactions import Interaction
from .pairing import Pairing
from .types import COLLABORATIONS, TOOL_STRENGTH, Hand, SentenceKind, is_hand_token


@dataclass(frozen=True, eq=False)
class Sentence:
    """One visual sentence of Alg. 2, by its parts; ``tokens`` are spelled from them.

    ``actor`` is the hand that acts: the tool's hand (Holding, two hands,
    one hand) or the giver (Handover). ``partner`` is the other hand: the
    one holding the acted-on object (Holding, two hands) or the taker
    (Handover); None for a one-hand action. ``tool``/``target`` are track
    ids (no tool in a handover: the target is the object handed over).
    """

    kind: SentenceKind
    start: int
    end: int
    actor: Hand
    partner: Hand | None
    tool: int | None
    target: int
    tool_label: str | None
    target_label: str
    action: str | None
    beliefs: Mapping[int, np.ndarray]   # track id -> normalised label belief
    action_probs: np.ndarray | None
    # filled in by parsing (``pipeline.run.parse_sentence``)
    parse: Parse | None = None
    parse_tokens: tuple[str, ...] = ()
    parse_error: str | None = None
    grasps: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def hands(self) -> tuple[Hand, ...]:
        """The sentence's hands in the order its tokens name them."""
        if self.kind is SentenceKind.HOLDING:
            return (self.partner, self.actor)
        return (self.actor,) if self.partner is None else (self.actor, self.partner)

    @cached_property  # read many times per run (keys, views, truth); the fields never change
    def tokens(self) -> tuple[str, ...]:
        """The paper's spelling of the sentence (Alg. 2 items 1–4, ``LAYOUT``)."""
        return tuple(_spell(self, part) for part in LAYOUT[self.kind])


#: How Alg. 2 spells each form: the part of the sentence in each token slot
#: (a collaboration word stands for itself). The one place token positions mean anything.
LAYOUT: dict[SentenceKind, tuple[str, ...]] = {
    SentenceKind.HOLDING: ("partner", "target_label", "Holding", "actor", "tool_label", "action", "target_label"),
    SentenceKind.HANDOVER: ("actor", "target_label", "Handover", "partner", "target_label"),
    SentenceKind.TWO_HANDS: ("actor", "tool_label", "action", "partner", "target_label"),
    SentenceKind.ONE_HAND: ("actor", "tool_label", "action", "target_label"),
}


def _spell(s: "Sentence", part: str) -> str:
    if part in COLLABORATIONS:
        return part
    value = getattr(s, part)
    return value.token if isinstance(value, Hand) else value


def kind_of(tokens: Sequence[str]) -> SentenceKind | None:
    """The form a spelled sentence has (as truth files and users write them), or None."""
    for kind, layout in LAYOUT.items():
        if len(layout) == len(tokens) and all(
                (t == part) if part in COLLABORATIONS else
                (is_hand_token(t) if part in ("actor", "partner") else t not in COLLABORATIONS)
                for part, t in zip(layout, tokens)):
            return kind
    return None


def parts(tokens: Sequence[str]) -> tuple[SentenceKind, dict[str, str]] | None:
    """A spelled sentence read back into its form and parts (``actor``,
    ``partner``, ``tool_label``, ``target_label``, ``action``: those its form
    has), by ``LAYOUT``; None if it has no known form."""
    kind = kind_of(tokens)
    if kind is None:
        return None
    named: dict[str, str] = {}
    for part, token in zip(LAYOUT[kind], tokens):
        if part not in COLLABORATIONS:
            named.setdefault(part, token)
    return kind, named


def slots(tokens: Sequence[str], *parts: str) -> list[int]:
    """Positions of the named parts in a spelled sentence ([] if it has no known form)."""
    kind = kind_of(tokens)
    return [] if kind is None else [i for i, p in enumerate(LAYOUT[kind]) if p in parts]


def tool_strength(belief: np.ndarray, labels: tuple[str, ...]) -> float:
    weights = np.array([TOOL_STRENGTH.get(canonical(l), 0.0) for l in labels])
    return float(belief @ weights)


def orient(det: Detections, pairing: Pairing, actions: AlignedActions,
           it: Interaction) -> tuple[int, int, str]:
    """(index of the tool side, index of the acted-on side) within ``it.hands``,
    and which rule decided it (in words, for the evidence)."""
    if it.a_on_b and not it.b_on_a:
        return 0, 1, f"only it was seen acting on the other ({it.a_on_b} frames)"
    if it.b_on_a and not it.a_on_b:
        return 1, 0, f"only it was seen acting on the other ({it.b_on_a} frames)"
    ba, bb = (pairing.belief[o] for o in it.objects)
    sa, sb = tool_strength(ba, det.labels), tool_strength(bb, det.labels)
    if abs(sa - sb) > 1e-9:
        return (0, 1, f"the more tool-like labels ({sa:.2f} > {sb:.2f})") if sa > sb else \
            (1, 0, f"the more tool-like labels ({sb:.2f} > {sa:.2f})")
    ca, cb = actions.predict(ba, bb).max(), actions.predict(bb, ba).max()
    if abs(ca - cb) > 1e-9:
        return (0, 1, f"eq. (1) is surer of its action ({ca:.2f} > {cb:.2f})") if ca > cb else \
            (1, 0, f"eq. (1) is surer of its action ({cb:.2f} > {ca:.2f})")
    a, b = (det.hands[h] for h in it.hands)
    b_is_user = (b.person > a.person) if a.person != b.person else (b.side.value == "right")
    why = "the later person is the user" if a.person != b.person else "the right hand is the user"
    return (1, 0, why) if b_is_user else (0, 1, why)


@dataclass(frozen=True, eq=False)
class Told:
    """What sentence construction made of one interaction: ``sentence`` the one it
    spells, ``outcome`` ``told`` (it is in the result), ``outranked`` (another
    hand combination of the same interaction lasted longer: ``by``) or
    ``covered`` (a one-hand action a more specific sentence already tells:
    ``by``); ``rule`` says which side was taken as the tool, and why."""

    interaction: Interaction
    sentence: Sentence
    outcome: str
    by: Sentence | None = None
    rule: str = ""


@dataclass(frozen=True, eq=False)
class Composed:
    """The sentences, and what became of every interaction on the way (``Told``)."""

    sentences: list[Sentence]
    told: list[Told]


def compose(det: Detections, pairing: Pairing, actions: AlignedActions,
            interactions: list[Interaction]) -> Composed:
    """The sentences, and what became of every interaction (``Told``)."""
    def label(obj_slot: int) -> str:  # the normalised belief's top label (Alg. 1, line 38)
        return pairing.label(det.labels, obj_slot)

    def tool_sentence(it: Interaction, user: int, holder: int | None, tool: int, obj: int) -> Sentence:
        probs = actions.predict(pairing.belief[tool], pairing.belief[obj])
        return Sentence(it.kind, it.start, it.end, det.hands[user],
                        None if holder is None else det.hands[holder],
                        det.tracks[tool], det.tracks[obj], label(tool), label(obj),
                        action_token(probs, actions.actions),
                        {det.tracks[tool]: pairing.belief[tool], det.tracks[obj]: pairing.belief[obj]},
                        probs)

    chosen: dict[tuple, tuple[tuple, Sentence]] = {}
    covered: dict[tuple[int, frozenset], Sentence] = {}  # (hand slot, {objects}) already told, by what
    one_hand: list[Interaction] = []
    offered: list[tuple[tuple, Interaction, Sentence, str]] = []

    def offer(key, it: Interaction, sentence: Sentence, rule: str = ""):
        rank = (-it.frames, it.start, tuple(det.hands[h].sort_key() for h in it.hands))
        offered.append((key, it, sentence, rule))
        if key not in chosen or rank < chosen[key][0]:
            chosen[key] = (rank, sentence)

    for it in interactions:
        if it.kind is SentenceKind.ONE_HAND:
            one_hand.append(it)
            continue
        if it.kind is SentenceKind.HANDOVER:
            giver, taker = it.hands
            obj = it.objects[0]
            s = Sentence(it.kind, it.start, it.end, det.hands[giver], det.hands[taker], None,
                         det.tracks[obj], None, label(obj), None, {det.tracks[obj]: pairing.belief[obj]},
                         None)
            offer(("handover", obj, det.hands[giver].person, det.hands[taker].person), it, s)
            continue
        t_side, o_side, rule = orient(det, pairing, actions, it)
        user, holder = it.hands[t_side], it.hands[o_side]
        tool, obj = it.objects[t_side], it.objects[o_side]
        s = tool_sentence(it, user, holder, tool, obj)
        for h in (user, holder):
            covered.setdefault((h, frozenset(it.objects)), s)
        rule = f"{label(tool)} is the tool: {rule}"
        if it.kind is SentenceKind.HOLDING:
            offer(("holding", tool, obj, det.hands[holder].person, det.hands[user].person), it, s, rule)
        else:
            offer(("two_hands", user, holder, tool, obj), it, s, rule)

    sentences = [s for _, s in chosen.values()]
    told = [Told(it, s, "told" if chosen[key][1] is s else "outranked",
                 None if chosen[key][1] is s else chosen[key][1], rule) for key, it, s, rule in offered]
    for it in one_hand:
        (h,), (tool, obj) = it.hands, it.objects
        s = tool_sentence(it, h, None, tool, obj)
        by = covered.get((h, frozenset(it.objects)))
        if by is None:
            sentences.append(s)
        told.append(Told(it, s, "told" if by is None else "covered", by))
    order = {k: i for i, k in enumerate(SentenceKind)}
    sentences.sort(key=lambda s: (s.start, order[s.kind], s.end, s.tokens))
    return Composed(sentences, told)
