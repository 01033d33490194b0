"""Co-motion: when the hand moves, does the object move with it?

A hand that holds, carries or pushes an object moves it; a hand approaching
an object, or leaving it, moves while the object stays. Within a window of
``comotion_window`` seconds either side of the frame, the value is how far
the object's box ranges divided by how far the hand's box ranges: about 1
when the object follows the hand, about 0 when it stays behind. A box's
range is that of its four sides (the hand box's shape changes as fingers
close and as a hand enters the frame, so sides say more than the centre).

Holding an object *still* is real (a pot held for someone else to stir), so
the cue says nothing — NaN, which admits the link — while the hand's range
is less than ``comotion_min_motion`` of its own size. Only a hand that moves
and leaves the object behind is refused: a link needs the ratio at least
``comotion_min_follow``.
"""

from __future__ import annotations

import math

import numpy as np

from ..boxes import size_at, sizes
from .base import Cells, Cue, Knob, at_least, window_extent_at, window_extents, window_frames


def _hand(a, b):
    return a


def _object(a, b):
    return b


def measure(cells: Cells, params):
    return _windows(cells, params, (params.comotion_window,))[0]


def along(cells: Cells, params, name: str, values) -> list | None:
    """``measure`` at many windows in one pass (``window_extents``)."""
    return _windows(cells, params, values) if name == "comotion_window" else None


def _windows(cells: Cells, params, seconds) -> list:
    ws = [window_frames(s, cells.pairs.fps) for s in seconds]
    moved_at = window_extents(cells, ws, _hand)
    follow_at = window_extents(cells, ws, _object)
    a0, _, ok0 = cells.at(0)
    least = sizes(a0) * params.comotion_min_motion
    out = []
    for w in ws:
        moved, follow = moved_at[w], follow_at[w]
        evidence = ok0 & (moved >= least) & (moved > 0)
        out.append(np.where(evidence, follow / np.where(evidence, moved, 1.0), np.nan))
    return out


def measure_at(a, b, f, params, diagonal, fps):
    if a[f] is None or b[f] is None:
        return math.nan
    w = window_frames(params.comotion_window, fps)
    moved = window_extent_at(a, b, f, w, _hand)
    follow = window_extent_at(a, b, f, w, _object)
    if not (moved >= size_at(a[f]) * params.comotion_min_motion and moved > 0):
        return math.nan
    return follow / moved


CUES = (Cue(
    "comotion", 1, "how far the object's box ranges ÷ how far the hand's does, around the frame "
    "(NaN: hand still)",
    measure, measure_at, at_least("comotion_min_follow", unknown_admits=True),
    active=lambda params: params.comotion_window > 0,
    windowed=True,
    along=along,
    params={
        "comotion_window": Knob(
            float, 0.0, unit="s", min=0.0, max=2.0, step=0.05,
            help="co-motion: compare the hand's and the object's motion this many seconds "
                 "either side of a frame (0: off)"),
        "comotion_min_motion": Knob(
            float, 0.25, unit="× hand size", min=0.0, max=2.0, step=0.05,
            help="co-motion says nothing while the hand moves less than this (holding still is real)"),
        "comotion_min_follow": Knob(
            float, 0.4, min=0.0, max=2.0, step=0.05, first_read_by="pairing",
            help="co-motion: refuse a link when the hand moves and the object moves less than "
                 "this fraction of the hand's motion"),
    }),)
