"""What an expected sentence needs, read from its form by ``sentences.LAYOUT``.

A truth file spells sentences as Alg. 2 does; ``sentences.parts`` reads one
back into its parts (the one place token positions mean anything), and
``wanted`` turns those into the links the stages must have made: which hand
holds which label, which tool acts on what, which hands interact.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..sentences import parts
from ..types import SentenceKind


@dataclass
class Want:
    """What an expected token list needs: hands, (hand, label) holds, the tool link, the interaction."""

    kind: SentenceKind
    hands: tuple[str, ...]
    holds: list[tuple[str, str]]
    tool_link: tuple[tuple[str, str], tuple[str | None, str]] | None
    pair: tuple[str, str] | None
    action: str | None
    free_label: str = ""


def wanted(tokens: tuple[str, ...]) -> Want | None:
    """The needs of a spelled sentence, or None if it has no form of Alg. 2."""
    read = parts(tokens)
    if read is None:
        return None
    kind, p = read
    actor, partner, action = p["actor"], p.get("partner"), p.get("action")
    tool, target = p.get("tool_label"), p["target_label"]
    hands = (actor,) if partner is None else (actor, partner)
    if kind is SentenceKind.HANDOVER:
        return Want(kind, hands, [(actor, target), (partner, target)], None, (actor, partner), None)
    if kind is SentenceKind.ONE_HAND:
        return Want(kind, hands, [(actor, tool)], ((actor, tool), (None, target)), None, action,
                    free_label=target)
    # Holding and two hands: the actor's tool acts on what the partner holds
    pair = (partner, actor) if kind is SentenceKind.HOLDING else (actor, partner)
    holds = [(partner, target), (actor, tool)] if kind is SentenceKind.HOLDING else [(actor, tool), (partner, target)]
    return Want(kind, hands, holds, ((actor, tool), (partner, target)), pair, action)
