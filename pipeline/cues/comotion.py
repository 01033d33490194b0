"""Co-motion: when the hand moves, does the object move with it?

A hand that holds, carries or pushes an object moves it; a hand approaching
an object, or leaving it, moves while the object stays. Within a window of
``comotion_window`` seconds either side of the frame, the value is the
object's largest box motion divided by the hand's largest box motion: about
1 when the object follows the hand, about 0 when it stays behind. A box's
motion is how far its four sides move (the hand box's shape changes as
fingers close and as a hand enters the frame, so sides say more than the
centre alone).

Holding an object *still* is real (a pot held for someone else to stir), so
the cue says nothing — NaN, which admits the link — while the hand itself
moves less than ``comotion_min_motion`` of its own size within the window.
Only a hand that moves and leaves the object behind is refused: a link needs
the ratio at least ``comotion_min_follow``.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Cells, Cue, Knob, size, size_at, window_frames


def _motion(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    d = g - h
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] + d[:, 3] * d[:, 3])


def _motion_at(g, h) -> float:
    d = [x - y for x, y in zip(g, h)]
    return math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + d[3] * d[3])


def measure(cells: Cells, params):
    w = window_frames(params.comotion_window, cells.pairs.fps)
    a0, b0, ok0 = cells.at(0)
    moved = np.full(len(cells), -np.inf)
    follow = np.full(len(cells), -np.inf)
    for k in range(-w, w + 1):
        a, b, ok = cells.at(k)
        ok = ok & ok0
        da, db = _motion(a, a0), _motion(b, b0)
        moved = np.where(ok & (da > moved), da, moved)
        follow = np.where(ok & (db > follow), db, follow)
    evidence = ok0 & (moved >= size(a0) * params.comotion_min_motion) & (moved > 0)
    return np.where(evidence, follow / np.where(evidence, moved, 1.0), np.nan)


def measure_at(a, b, f, params, diagonal, fps):
    w = window_frames(params.comotion_window, fps)
    if a[f] is None or b[f] is None:
        return math.nan
    moved = follow = -math.inf
    for g in range(f - w, f + w + 1):
        if 0 <= g < len(a) and a[g] is not None and b[g] is not None:
            moved = max(moved, _motion_at(a[g], a[f]))
            follow = max(follow, _motion_at(b[g], b[f]))
    if not (moved >= size_at(a[f]) * params.comotion_min_motion and moved > 0):
        return math.nan
    return follow / moved


def admits(value, params):
    return np.isnan(value) | (value >= params.comotion_min_follow)


CUES = (Cue(
    "comotion", 1, "the object's box motion ÷ the hand's, around the frame (NaN: hand still)",
    measure, measure_at, admits, active=lambda params: params.comotion_window > 0,
    params={
        "comotion_window": Knob(
            float, 0.0, unit="s", min=0.0, max=2.0, step=0.05,
            help="co-motion: compare the hand's and the object's motion this many seconds "
                 "either side of a frame (0: off)"),
        "comotion_min_motion": Knob(
            float, 0.1, unit="× hand size", min=0.0, max=2.0, step=0.05,
            help="co-motion says nothing while the hand moves less than this (holding still is real)"),
        "comotion_min_follow": Knob(
            float, 0.4, min=0.0, max=2.0, step=0.05,
            help="co-motion: refuse a link when the hand moves and the object moves less than "
                 "this fraction of the hand's motion"),
    }),)
