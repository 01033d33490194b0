"""The papers' cue: how far apart the boxes are (Alg. 1 lines 4-9 and 19-27).

``gap`` is the shortest distance between the boxes (0 when they overlap),
``centre`` the distance between their centres (``Params.distance``), as a
fraction of the frame diagonal. A link needs the distance within
``hand_object_threshold`` (round 1) or ``tool_object_threshold`` (round 2).
Its knobs are the papers' own and live in the core of ``Params``.
"""

from __future__ import annotations

import math

from ..geometry import box_distance
from .base import Cells, Cue, at_most


def measure(cells: Cells, params):
    a, b, _ = cells.at(0)
    return box_distance(a, b, params.distance) / cells.pairs.diagonal


def measure_at(a, b, f, params, diagonal, fps):
    x, y = a[f], b[f]
    if params.distance == "gap":
        dx = max(0.0, max(x[0], y[0]) - min(x[2], y[2]))
        dy = max(0.0, max(x[1], y[1]) - min(x[3], y[3]))
    else:
        dx = (x[0] + x[2]) / 2 - (y[0] + y[2]) / 2
        dy = (x[1] + x[3]) / 2 - (y[1] + y[3]) / 2
    return math.sqrt(dx * dx + dy * dy) / diagonal


CUES = (
    Cue("distance", 1, "hand–object box distance, × frame diagonal (the papers' cue)",
        measure, measure_at, at_most("hand_object_threshold")),
    Cue("tool_distance", 2, "tool–object box distance, × frame diagonal (the papers' cue)",
        measure, measure_at, at_most("tool_object_threshold")),
)
