"""Phrase readers shared by the grammars: how a phrase turns back into commands.

Each reader gets the phrase, ``walk(child, head=None)`` to read a child, the
command list, and the head of the enclosing hand phrase; it returns the head
of what it read (the hand and object that act next).
"""

from __future__ import annotations

from ..grammar import Head, leaf


def grasp(t, walk, out, head):
    """HP → H O: a hand grasps an object."""
    head = Head(leaf(t[0]), leaf(t[1]))
    out.append(f"Grasp({head.hand}, {head.obj})")
    return head


def hand_then_phrase(t, walk, out, head):
    """HP → H AP: a bare hand, its grasp or action phrase next."""
    return walk(t[1], Head(leaf(t[0]), None))


def phrase_after(t, walk, out, head):
    """HP → HP AP or HP → HP CP: the phrase acts on the hand phrase's head."""
    return walk(t[1], walk(t[0]))


def collaboration(t, walk, out, head):
    """CP → C HP: the head's hand holds for / hands over to the inner hand.
    The collaborator becomes the head, so an action after it is its action."""
    taker = walk(t[1])
    verb = "HoldFor" if leaf(t[0]) == "Holding" else "HandOver"
    out.append(f"{verb}({head.hand}, {head.obj}, {taker.hand})")
    return taker


def typed_grasp(t, walk, out, head):
    """AP → G O: Yang's grasp type on the object."""
    obj = leaf(t[1])
    out.append(f"Grasp {leaf(t[0])}({head.hand}, {obj})")
    return Head(head.hand, obj)


def action_on_object(t, walk, out, head):
    """AP → A O: the head's object (or hand) acts on an object."""
    out.append(f"Action {leaf(t[0])}({_subject(head)}, {leaf(t[1])})")
    return head


def action_on_hand(t, walk, out, head):
    """AP → A HP: the head's object acts on what the other hand holds."""
    target = walk(t[1])
    out.append(f"Action {leaf(t[0])}({_subject(head)}, {_subject(target)})")
    return head


def _subject(head: Head) -> str:
    return head.obj if head.obj is not None else head.hand
