"""Alg. 2, detection half: which hands interact through which objects, when.

This module finds the *interactions* — Holding and Handover candidates
between two persons, a person's two-hand actions, one hand's tool actions —
vectorised over frames. ``sentences.py`` turns them into visual sentences;
``reference.py`` finds the same interactions with literal per-frame loops.

Interpretation (docs/pipeline.md): an interaction is a maximal run of frames
in which the two hands hold the *same* pair of object tracks and those
objects interact (the same object, or one manipulates the other in the kept
round-2 pairs); runs shorter than q1 (two persons) or q2 (one person) do not
count. All qualifying runs of the same hands and objects make one
interaction, spanning first run start to last run end. A one-hand action
counts only the frames in which no hand holds the acted-on object (paper
item 4), in runs of at least K2 frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from .detections import Detections
from .pairing import NONE, Pairing, pair_code
from .params import Params
from .runs import run_lengths
from .types import SentenceKind


@dataclass(frozen=True, order=True)
class Interaction:
    """One interaction between hand slots through object slots.

    HOLDING / TWO_HANDS: ``hands = (a, b)``, ``objects = (obj of a, obj of b)``,
    ``a_on_b``/``b_on_a`` count the frames in which each object was seen
    acting on the other. HANDOVER: ``hands = (from, to)``, both objects the
    same. ONE_HAND: ``hands = (h,)``, ``objects = (tool, target)``.
    """

    kind_order: int
    hands: tuple[int, ...]
    objects: tuple[int, ...]
    start: int
    end: int
    frames: int
    a_on_b: int = 0
    b_on_a: int = 0

    @property
    def kind(self) -> SentenceKind:
        return _KINDS[self.kind_order]


_KINDS = (SentenceKind.HOLDING, SentenceKind.HANDOVER, SentenceKind.TWO_HANDS, SentenceKind.ONE_HAND)
KIND_ORDER = {k: i for i, k in enumerate(_KINDS)}


@dataclass(frozen=True, eq=False)
class Together:
    """What Alg. 2 saw of two hands ``(a, b)`` over the clip, as it decided:
    ``key[f]`` the pair of objects (``pair_code``) they interacted through at
    frame f (NONE: not interacting), ``run[f]`` the length of that run of
    frames, compared with q1 (``two_persons``) or q2 (one person's hands)."""

    hands: tuple[int, int]
    two_persons: bool
    num_tracks: int
    key: np.ndarray   # [F]
    run: np.ndarray   # [F]

    def through(self, obj_a: int, obj_b: int) -> np.ndarray:
        """``[F]`` bool: the frames in which they interacted with a holding ``obj_a``, b ``obj_b``."""
        return self.key == pair_code(obj_a, obj_b, self.num_tracks)


@dataclass(frozen=True, eq=False)
class FreeActions:
    """The one-hand rule as decided: ``code[f, h]`` the (tool, target) pair
    (``pair_code``) hand h acted with while no hand held the target (NONE:
    none), ``run[f, h]`` the length of that run, compared with K2."""

    num_tracks: int
    code: np.ndarray  # [F, H]
    run: np.ndarray   # [F, H]

    def free(self, hand: int, tool: int, target: int) -> np.ndarray:
        return self.code[:, hand] == pair_code(tool, target, self.num_tracks)


@dataclass(frozen=True, eq=False)
class Found:
    """Alg. 2's interactions and what it decided them by (``explain`` reads these)."""

    interactions: list[Interaction]
    together: dict[tuple[int, int], Together]
    free: FreeActions | None

    def between(self, a: int, b: int) -> Together | None:
        """The record of hands a and b (listed in either order), if Alg. 2 examined them."""
        return self.together.get((a, b)) or self.together.get((b, a))


def detect(det: Detections, pairing: Pairing, params: Params) -> Found:
    """Alg. 2's interactions, with the masks and runs that made them."""
    slots_by_person: dict[int, list[int]] = {}
    for i, hand in enumerate(det.hands):
        slots_by_person.setdefault(hand.person, []).append(i)
    persons = sorted(slots_by_person)
    examined = [(ha, hb, True) for pa, pb in combinations(persons, 2)   # lines 16-32, every pair of persons
                for ha in slots_by_person[pa] for hb in slots_by_person[pb]]
    examined += [(*slots_by_person[p], False) for p in persons if len(slots_by_person[p]) == 2]  # lines 34-43
    out, together = _between(pairing, examined, params.q1, params.q2)
    one_hand, free = _one_hand(pairing, params.k2)  # lines 45-51
    return Found(sorted(out + one_hand), together, free)


#: cells of one ``[frame, pair]`` table ``_between`` decides at once (a crowded hour has
#: thousands of pairs of hands: all at once would be gigabytes)
PAIR_CELLS = 1 << 21


def _between(pairing: Pairing, examined: list[tuple[int, int, bool]], q1: int,
             q2: int) -> tuple[list[Interaction], dict[tuple[int, int], Together]]:
    """Lines 16-43 for the examined pairs of hands ``(a, b, two_persons)``, as many at
    once as ``PAIR_CELLS`` allows: one ``[frame, pair]`` table per mask, one run count (a
    clip's pairs were a dozen numpy passes each, most of a sweep's Alg. 2); the runs of
    each pair are its own column."""
    out: list[Interaction] = []
    together: dict[tuple[int, int], Together] = {}
    step = max(1, PAIR_CELLS // max(pairing.kept_object.shape[0], 1))
    for lo in range(0, len(examined), step):
        _decide(pairing, examined[lo:lo + step], q1, q2, out, together)
    return out, together


def _decide(pairing: Pairing, examined: list[tuple[int, int, bool]], q1: int, q2: int,
            out: list[Interaction], together: dict[tuple[int, int], Together]) -> None:
    """``_between`` for one chunk of pairs, adding to ``out`` and ``together``."""
    ha, hb, two = (np.array(column) for column in zip(*examined))
    oa, ob = pairing.kept_object[:, ha], pairing.kept_object[:, hb]
    ta, tb = pairing.kept_target[:, ha], pairing.kept_target[:, hb]
    both = (oa != NONE) & (ob != NONE)
    same = both & (oa == ob)
    a_on_b = both & ~same & (ta == ob)
    b_on_a = both & ~same & (tb == oa)
    same &= two[None, :]  # one person's two hands on one object is no sentence
    active = same | a_on_b | b_on_a
    T = pairing.belief.shape[0]
    key = np.where(active, pair_code(oa, ob, T), NONE)
    lengths = run_lengths(key)
    qualifying = (key != NONE) & (lengths >= np.where(two, q1, q2)[None, :])
    for n, (a, b, two_persons) in enumerate(examined):
        together[a, b] = Together((a, b), two_persons, T, np.ascontiguousarray(key[:, n]),
                                  np.ascontiguousarray(lengths[:, n]))
        for k in np.unique(key[qualifying[:, n], n]):
            frames = np.flatnonzero(qualifying[:, n] & (key[:, n] == k))
            o1, o2 = int(oa[frames[0], n]), int(ob[frames[0], n])
            if o1 == o2:
                order = handover_order(pairing.kept_object, a, b, o1)
                if order is None:
                    continue
                out.append(Interaction(KIND_ORDER[SentenceKind.HANDOVER], order, (o1, o1),
                                       int(frames[0]), int(frames[-1]), len(frames)))
            else:
                kind = SentenceKind.HOLDING if two_persons else SentenceKind.TWO_HANDS
                out.append(Interaction(KIND_ORDER[kind], (a, b), (o1, o2), int(frames[0]),
                                       int(frames[-1]), len(frames),
                                       int(a_on_b[frames, n].sum()), int(b_on_a[frames, n].sum())))


def handover_order(kept_object: np.ndarray, ha: int, hb: int, obj: int) -> tuple[int, int] | None:
    """IsHandover (lines 6-12) for two hands of different persons.

    The start owner is whichever hand held ``obj`` first, the end owner
    whichever held it last; a tie at either end is broken by the other end.
    Returns (from, to), or None when ownership does not change hands.
    """
    holds = {h: np.flatnonzero(kept_object[:, h] == obj) for h in (ha, hb)}
    return owner_change(ha, hb, {h: int(v[0]) for h, v in holds.items()},
                        {h: int(v[-1]) for h, v in holds.items()})


def owner_change(ha: int, hb: int, first: dict[int, int], last: dict[int, int]) -> tuple[int, int] | None:
    """(from, to) given each hand's first and last frame holding the object."""
    start = ha if first[ha] < first[hb] else hb if first[hb] < first[ha] else None
    end = ha if last[ha] > last[hb] else hb if last[hb] > last[ha] else None
    if start is None and end is None:
        return None
    if start is None:
        start = hb if end == ha else ha
    if end is None:
        end = hb if start == ha else ha
    return (start, end) if start != end else None


def _one_hand(pairing: Pairing, min_frames: int) -> tuple[list[Interaction], FreeActions | None]:
    """A hand's kept (tool, target) pairs while no hand holds the target
    (paper item 4), in runs of at least ``min_frames`` (K2)."""
    free = free_actions(pairing)
    if free is None:
        return [], None
    H = pairing.kept_object.shape[1]
    tool, target, code = pairing.kept_object, pairing.kept_target, free.code
    qualifying = (code != NONE) & (free.run >= min_frames)
    out = []
    for h in range(H):
        for c in np.unique(code[qualifying[:, h], h]):
            fr = np.flatnonzero(qualifying[:, h] & (code[:, h] == c))
            out.append(Interaction(KIND_ORDER[SentenceKind.ONE_HAND], (h,),
                                   (int(tool[fr[0], h]), int(target[fr[0], h])),
                                   int(fr[0]), int(fr[-1]), len(fr)))
    return out, free


def free_actions(pairing: Pairing) -> FreeActions | None:
    """Each hand's kept (tool, target) pair where no hand holds the target, and its
    runs (what the one-hand rule compares with K2); None without object tracks."""
    F, _ = pairing.kept_object.shape
    T = pairing.belief.shape[0]
    if T == 0:
        return None
    held = np.zeros((F, T + 1), dtype=bool)
    held[np.arange(F)[:, None], pairing.kept_object + 1] = True
    held = held[:, 1:]
    tool, target = pairing.kept_object, pairing.kept_target
    free = (target != NONE) & ~np.take_along_axis(held, np.maximum(target, 0), axis=1)
    code = np.where(free, pair_code(tool, target, T), NONE)
    return FreeActions(T, code, run_lengths(code))
