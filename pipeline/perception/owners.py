"""Whose hand: detected hands given a person and a side, and the rule that decided it.

A hand detector finds hands, not people; the pipeline's hand tokens
(``RH_P1``) need both. The rules, in the order they are tried:

``wrist-inside`` / ``wrist-nearest`` (a pose model is given)
    Per frame, each hand is matched to one pose wrist (person, side) — the
    wrist its box contains, else the nearest, within ``reach`` × the hand's
    longer side — by an optimal one-to-one assignment, so two hands never take
    the same wrist. The hand takes that person and that wrist's side (the
    body knows left from right better than a lone hand), and replaces the box
    the pose would have guessed from the wrist (``hands.hand_boxes``).
``wrist-box``
    A pose wrist no detected hand took keeps its extrapolated box.
``tracks`` (no wrist for the hand: no pose model, or no body in view)
    Hands are grouped into persons over the whole clip by track and side:
    a track's side is its mean handedness (without the landmark model,
    its place in the picture: image-left is the person's right, for a
    person facing the camera); tracks are taken in order of appearance and
    each joins the person whose same-side hand is never seen at the same
    time as it — the one whose other hand is nearest — or starts a new
    person. So two left hands seen together make two persons.
``persons`` (``--persons N``)
    As ``tracks``, but never more than N persons: a track that fits no
    person's free side joins the person whose slot it clashes with least,
    and in the frames where both are seen, the better-scored hand keeps the
    slot and the other is dropped.

Persons made by ``tracks``/``persons`` are numbered after every pose person
id of the clip, so they never merge with a body the pose model saw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..boxes import centre_at, centres
from ..types import HAND_OWNER_RULES
from .tracking import assign

RULES = HAND_OWNER_RULES  # the names above, in the v1 format's ``hands[].assigned``


@dataclass(frozen=True)
class Wrist:
    person: int          # the pose person's id
    side: str
    x: float
    y: float


def wrist_owners(boxes: np.ndarray, wrists: list[Wrist], reach: float) -> list[tuple[int, str] | None]:
    """For each hand box, (wrist index, rule) or None when no wrist is within reach."""
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if not len(boxes) or not wrists:
        return [None] * len(boxes)
    points = np.array([[w.x, w.y] for w in wrists])
    dx = np.maximum(0.0, np.maximum(boxes[:, None, 0] - points[None, :, 0], points[None, :, 0] - boxes[:, None, 2]))
    dy = np.maximum(0.0, np.maximum(boxes[:, None, 1] - points[None, :, 1], points[None, :, 1] - boxes[:, None, 3]))
    gap = np.hypot(dx, dy)
    mid = centres(boxes)
    centre = np.hypot(mid[:, None, 0] - points[None, :, 0], mid[:, None, 1] - points[None, :, 1])
    size = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])[:, None]
    scale = np.maximum(size, 1.0)
    cost = (gap + 1e-3 * centre) / scale  # inside first, then by how far; the centre breaks ties
    cost = np.where(gap <= reach * size, cost, np.inf)
    out: list[tuple[int, str] | None] = [None] * len(boxes)
    allowed = np.isfinite(cost)  # within reach: decided above, once; the solver only refuses the rest
    limit = float(cost[allowed].max()) + 1.0 if allowed.any() else 1.0
    for h, w in assign(np.where(allowed, cost, 2 * limit), limit):
        if allowed[h, w]:
            out[h] = (w, "wrist-inside" if gap[h, w] == 0 else "wrist-nearest")
    return out


@dataclass
class _Person:
    id: int
    frames: dict  # side -> {frame: hand index in that frame's loose list}


def group_by_track(frames: list[list[dict]], first_id: int, width: float,
                   persons: int | None = None) -> None:
    """Give every loose hand (``track``, ``right``, ``box``, ``score``) of every frame a
    ``person``, ``side`` and ``assigned``, in place; a hand the count cannot hold is
    marked ``drop``. ``frames[f]`` is frame f's loose hands."""
    tracks: dict[int, list[tuple[int, dict]]] = {}
    for f, hands in enumerate(frames):
        for hand in hands:
            tracks.setdefault(hand["track"], []).append((f, hand))
    rule = "tracks" if persons is None else "persons"
    people: list[_Person] = []
    for track, seen in sorted(tracks.items(), key=lambda item: item[1][0][0]):
        side = _track_side(seen, width)
        when = {f for f, _ in seen}
        free = [p for p in people if not when & p.frames[side].keys()]
        if free:
            person = min(free, key=lambda p: _apart(p, side, seen))
        elif persons is None or len(people) < persons:
            person = _Person(first_id + len(people), {"left": {}, "right": {}})
            people.append(person)
        else:
            other = "left" if side == "right" else "right"
            swapped = [p for p in people if not when & p.frames[other].keys()]
            if swapped:  # handedness may be wrong; a free slot beats a clash
                person, side = swapped[0], other
            else:
                person = min(people, key=lambda p: (len(when & p.frames[side].keys()), p.id))
        for f, hand in seen:
            holder = person.frames[side].get(f)
            if holder is not None:
                if holder["score"] >= hand["score"]:
                    hand["drop"] = True
                    continue
                holder["drop"] = True
            person.frames[side][f] = hand
            hand.update(person=person.id, side=side, assigned=rule)


def _track_side(seen: list[tuple[int, dict]], width: float) -> str:
    rights = [h["right"] for _, h in seen if h.get("right") is not None]
    if rights:
        return "right" if float(np.mean(rights)) > 0.5 else "left"
    x = np.mean([centre_at(h["box"])[0] for _, h in seen])
    return "right" if x < width / 2 else "left"


def _apart(person: _Person, side: str, seen: list[tuple[int, dict]]) -> float:
    """How far the track is from the person's other hand: over the frames both are seen, else overall."""
    other = person.frames["left" if side == "right" else "right"]
    centre = lambda h: np.array(centre_at(h["box"]))  # noqa: E731
    both = [np.linalg.norm(centre(h) - centre(other[f])) for f, h in seen if f in other]
    if both:
        return float(np.mean(both))
    if not other:
        return float("inf")
    mine = np.mean([centre(h) for _, h in seen], axis=0)
    theirs = np.mean([centre(h) for h in other.values()], axis=0)
    return float(np.linalg.norm(mine - theirs))
