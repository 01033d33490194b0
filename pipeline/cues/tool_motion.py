"""Tool motion: a tool in use moves relative to what it acts on.

Stirring, cutting, pouring, spreading all move the tool against its target
(pouring at least tilts it, which changes its box). A bowl that merely sits
beside a pot — clip (l), where a resting hand's box makes the bowl look held
— never moves relative to it. The value is how far the tool's box (its four
sides, relative to the target's centre) ranges within ``tool_motion_window``
seconds either side of the frame, as a fraction of the tool's size. A
round 2 link needs at least ``tool_min_motion`` (0: off).

A tool held *in or over* its target — boxes overlapping or touching, as a
bowl tipped over a pot in clip (g), a spoon in a pot — needs no motion to be
acting on it: there the cue says nothing (NaN, which admits). Only a tool
*beside* its target must move to be using it. Only round 2 asks for motion:
round 1 (holding) never does.
"""

from __future__ import annotations

import math

import numpy as np

from ..boxes import centre_at, centres, size_at, sizes
from .base import Cells, Cue, Knob, at_least, window_extent_at, window_extents, window_frames


def _offsets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The tool box's four sides relative to the target's centre, ``[N, 4]``."""
    c = centres(b)
    return np.stack([a[:, 0] - c[:, 0], a[:, 1] - c[:, 1], a[:, 2] - c[:, 0], a[:, 3] - c[:, 1]], axis=1)


def _offsets_at(a, b):
    cx, cy = centre_at(b)
    return (a[0] - cx, a[1] - cy, a[2] - cx, a[3] - cy)


def _touching(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Boxes that overlap or touch (a box gap of 0)."""
    return ((np.maximum(a[:, 0], b[:, 0]) <= np.minimum(a[:, 2], b[:, 2]))
            & (np.maximum(a[:, 1], b[:, 1]) <= np.minimum(a[:, 3], b[:, 3])))


def measure(cells: Cells, params):
    return _windows(cells, (params.tool_motion_window,))[0]


def along(cells: Cells, params, name: str, values) -> list | None:
    """``measure`` at many windows in one pass (``window_extents``)."""
    return _windows(cells, values) if name == "tool_motion_window" else None


def _windows(cells: Cells, seconds) -> list:
    ws = [window_frames(s, cells.pairs.fps) for s in seconds]
    extents = window_extents(cells, ws, _offsets)
    a0, b0, ok0 = cells.at(0)
    s = sizes(a0)
    good = ok0 & (s > 0) & ~_touching(a0, b0)
    return [np.where(good, extents[w] / np.where(good, s, 1.0), np.nan) for w in ws]


def measure_at(a, b, f, params, diagonal, fps):
    if a[f] is None or b[f] is None:
        return math.nan
    x, y = a[f], b[f]
    touching = max(x[0], y[0]) <= min(x[2], y[2]) and max(x[1], y[1]) <= min(x[3], y[3])
    s = size_at(x)
    if touching or not s > 0:
        return math.nan
    extent = window_extent_at(a, b, f, window_frames(params.tool_motion_window, fps), _offsets_at)
    return extent / s


CUES = (Cue(
    "tool_motion", 2, "how far the tool's box ranges relative to its target, × tool size "
    "(NaN: in or over it)",
    measure, measure_at, at_least("tool_min_motion", unknown_admits=True),
    active=lambda params: params.tool_min_motion > 0,
    windowed=True,
    along=along,
    params={
        "tool_motion_window": Knob(
            float, 1.0, unit="s", min=0.0, max=5.0, step=0.05,
            help="tool motion: look this many seconds either side of a frame (0: the frame alone)"),
        "tool_min_motion": Knob(
            float, 0.0, unit="× tool size", min=0.0, max=2.0, step=0.05, first_read_by="pairing",
            help="round 2: a held tool beside an object acts on it only if it moves at least "
                 "this much relative to it within the window (0: off)"),
    }),)
