"""Alg. 1 and Alg. 2 as literal per-frame loops — the reference.

Written to read like the pseudocode, line by line, in plain Python, with the
same interpretation as the vectorised stages (docs/pipeline.md). The tests
check that both give identical pairs, cue values, interactions and sentences
on random detections, and ``collabviz bench`` times both. Every cue of
``pipeline/cues/`` is evaluated here through its own literal ``measure_at``,
one frame, hand and candidate at a time.
"""

from __future__ import annotations

import math

import numpy as np

from . import cues
from .boxes import box_distance_at
from .cues.base import HandTrack
from .detections import Detections
from .interactions import KIND_ORDER, Interaction, owner_change
from .pairing import NONE, Pairing, normalise_beliefs
from .params import Params
from .types import SentenceKind


def _box(arr, f, i):
    return [float(v) for v in arr[f, i]]


def _closest(anchor, candidates, measure: str, admitted):
    """Closest (distance, centre distance, index) candidate among those ``admitted(index)``,
    the closest of all (reported when none is admitted), and the closest distance."""
    best = best_admitted = None
    for index, box in candidates:
        key = (box_distance_at(anchor, box, measure), box_distance_at(anchor, box, "centre"), index)
        if best is None or key < best:
            best = key
        if admitted(index) and (best_admitted is None or key < best_admitted):
            best_admitted = key
    if best is None:
        return None, None, math.nan
    return (None if best_admitted is None else best_admitted[2]), best[2], best[0]


def _admitted(cue_list, a, b, f, params, diagonal, fps) -> bool:
    """Every active cue admits the link between tracks ``a`` and ``b`` at frame ``f``."""
    for cue in cue_list:
        if cue.active(params) and not bool(cue.admits(cue.measure_at(a, b, f, params, diagonal, fps),
                                                      params)):
            return False
    return True


def _filter_runs(paired: list[list], min_length: int) -> list[list]:
    """Alg. 1 lines 11-16 / 30-35: remove a hand's pair at f unless f lies in
    a run of at least ``min_length`` consecutive frames with the same pair."""
    F = len(paired)
    H = len(paired[0]) if F else 0
    kept = [[None] * H for _ in range(F)]
    for h in range(H):
        f = 0
        while f < F:
            value = paired[f][h]
            g = f
            while g + 1 < F and paired[g + 1][h] == value:
                g += 1
            if value is not None and g - f + 1 >= min_length:
                for k in range(f, g + 1):
                    kept[k][h] = value
            f = g + 1
    return kept


def pair(det: Detections, params: Params) -> Pairing:
    F, H, T = det.num_frames, len(det.hands), len(det.tracks)
    diag, fps = math.hypot(det.clip.width, det.clip.height), det.clip.fps
    hand_ok = [[not math.isnan(det.hand_score[f, h]) and det.hand_score[f, h] >= params.min_hand_score
                for h in range(H)] for f in range(F)]
    obj_ok = [[not math.isnan(det.object_score[f, t]) and det.object_score[f, t] >= params.min_object_score
               for t in range(T)] for f in range(F)]
    # each hand and object as a track over time, None where absent or filtered out
    contact = det.hand_contact
    hands = [HandTrack([_box(det.hand_box, f, h) if hand_ok[f][h] else None for f in range(F)],
                       [None if contact is None or math.isnan(contact[f, h]) else int(contact[f, h])
                        for f in range(F)])
             for h in range(H)]
    objs = [[_box(det.object_box, f, t) if obj_ok[f][t] else None for f in range(F)] for t in range(T)]
    round1, round2 = cues.of_round(1), cues.of_round(2)
    values = {c.name: np.full((F, H), np.nan) for c in cues.CUES}

    def report(cue_list, a, b, f, h):
        for cue in cue_list:
            values[cue.name][f, h] = cue.measure_at(a, b, f, params, diag, fps)

    HO = []  # lines 2-9
    hand_distance = np.full((F, H), np.nan)
    for f in range(F):
        ho = [None] * H
        for h in range(H):
            if not hand_ok[f][h]:
                continue
            candidates = [(t, objs[t][f]) for t in range(T) if obj_ok[f][t]]
            o, shown, d = _closest(hands[h][f], candidates, params.distance,
                                   lambda t: _admitted(round1, hands[h], objs[t], f, params, diag, fps))
            ho[h] = o
            hand_distance[f, h] = d
            if shown is not None:
                report(round1, hands[h], objs[shown if o is None else o], f, h)
        HO.append(ho)
    HO_kept = _filter_runs(HO, params.k1)  # lines 11-16

    HOO = []  # lines 17-28
    tool_distance = np.full((F, H), np.nan)
    for f in range(F):
        hoo = [None] * H
        for h in range(H):
            tool = HO_kept[f][h]
            if tool is None:
                continue
            candidates = [(t, objs[t][f]) for t in range(T) if obj_ok[f][t] and t != tool]
            o, shown, d = _closest(objs[tool][f], candidates, params.distance,
                                   lambda t: _admitted(round2, objs[tool], objs[t], f, params, diag, fps))
            hoo[h] = None if o is None else (tool, o)
            tool_distance[f, h] = d
            if shown is not None:
                report(round2, objs[tool], objs[shown if o is None else o], f, h)
        HOO.append(hoo)
    HOO_kept = _filter_runs(HOO, params.k2)  # lines 30-35

    as_array = lambda rows, pick: np.array(  # noqa: E731
        [[NONE if v is None else pick(v) for v in row] for row in rows], dtype=int).reshape(F, H)
    raw_object, kept_object = as_array(HO, int), as_array(HO_kept, int)
    raw_target = as_array(HOO, lambda v: v[1])
    kept_target = as_array(HOO_kept, lambda v: v[1])
    belief, paired_track = normalise_beliefs(det, kept_object, kept_target)  # lines 36-39
    return Pairing(raw_object, kept_object, raw_target, kept_target, hand_distance,
                   tool_distance, belief, paired_track, values)


def find_interactions(det: Detections, pairing: Pairing, params: Params) -> list[Interaction]:
    F = det.num_frames
    HO = [[None if v == NONE else int(v) for v in row] for row in pairing.kept_object.tolist()]
    HOO = [[None if t == NONE else (int(o), int(t)) for o, t in zip(orow, trow)]
           for orow, trow in zip(pairing.kept_object.tolist(), pairing.kept_target.tolist())]

    def manipulates(f, h, o1, o2):
        return HOO[f][h] == (o1, o2)

    def interacting(f, ha, hb, allow_same):
        o1, o2 = HO[f][ha], HO[f][hb]
        if o1 is None or o2 is None:
            return None
        if o1 == o2:
            return (o1, o2) if allow_same else None
        if manipulates(f, ha, o1, o2) or manipulates(f, hb, o2, o1):
            return (o1, o2)
        return None

    def scan(ha, hb, q, two_persons):
        runs: dict[tuple, list[tuple[int, int]]] = {}
        f = 0
        while f < F:
            key = interacting(f, ha, hb, two_persons)
            g = f
            while g + 1 < F and interacting(g + 1, ha, hb, two_persons) == key:
                g += 1
            if key is not None and g - f + 1 >= q:  # "for consecutive q frames"
                runs.setdefault(key, []).append((f, g))
            f = g + 1
        out = []
        for (o1, o2), spans in sorted(runs.items()):
            frames = [f for s, e in spans for f in range(s, e + 1)]
            start, end = spans[0][0], spans[-1][1]
            if o1 == o2:
                order = _is_handover(HO, ha, hb, o1)
                if order is not None:
                    out.append(Interaction(KIND_ORDER[SentenceKind.HANDOVER], order, (o1, o1),
                                           start, end, len(frames)))
                continue
            kind = SentenceKind.HOLDING if two_persons else SentenceKind.TWO_HANDS
            a_on_b = sum(1 for f in frames if manipulates(f, ha, o1, o2))
            b_on_a = sum(1 for f in frames if manipulates(f, hb, o2, o1))
            out.append(Interaction(KIND_ORDER[kind], (ha, hb), (o1, o2), start, end, len(frames),
                                   a_on_b, b_on_a))
        return out

    hands_of: dict[int, list[int]] = {}
    for i, hand in enumerate(det.hands):
        hands_of.setdefault(hand.person, []).append(i)
    persons = sorted(hands_of)
    result: list[Interaction] = []
    for i, p1 in enumerate(persons):  # lines 16-32
        for p2 in persons[i + 1:]:
            for h1 in hands_of[p1]:
                for h2 in hands_of[p2]:
                    result += scan(h1, h2, params.q1, True)
    for p in persons:  # lines 34-43
        if len(hands_of[p]) == 2:
            result += scan(hands_of[p][0], hands_of[p][1], params.q2, False)
    for h in range(len(det.hands)):  # lines 45-51, only while nobody holds the object
        def free_pair(f):
            if HOO[f][h] is None or HOO[f][h][1] in HO[f]:
                return None
            return HOO[f][h]
        seen: dict[tuple, list[int]] = {}
        f = 0
        while f < F:
            key = free_pair(f)
            g = f
            while g + 1 < F and free_pair(g + 1) == key:
                g += 1
            if key is not None and g - f + 1 >= params.k2:
                seen.setdefault(key, []).extend(range(f, g + 1))
            f = g + 1
        for (tool, obj), frames in seen.items():
            result.append(Interaction(KIND_ORDER[SentenceKind.ONE_HAND], (h,), (tool, obj),
                                      frames[0], frames[-1], len(frames)))
    return sorted(result)


def _is_handover(HO, ha, hb, obj):
    held = {h: [f for f in range(len(HO)) if HO[f][h] == obj] for h in (ha, hb)}
    return owner_change(ha, hb, {h: v[0] for h, v in held.items()}, {h: v[-1] for h, v in held.items()})
