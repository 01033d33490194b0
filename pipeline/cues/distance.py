"""The papers' cue: how far apart the boxes are (Alg. 1 lines 4-9 and 19-27).

``gap`` is the shortest distance between the boxes (0 when they overlap),
``centre`` the distance between their centres (``Params.distance``), as a
fraction of the frame diagonal. A link needs the distance within
``hand_object_threshold`` (round 1) or ``tool_object_threshold`` (round 2).
Its knobs are the papers' own and live in the core of ``Params``.
"""

from __future__ import annotations

from ..boxes import box_distance, box_distance_at
from .base import Cells, Cue, at_most


def measure(cells: Cells, params):
    a, b, _ = cells.at(0)
    return box_distance(a, b, params.distance) / cells.pairs.diagonal


def measure_at(a, b, f, params, diagonal, fps):
    return box_distance_at(a[f], b[f], params.distance) / diagonal


CUES = (
    Cue("distance", 1, "hand–object box distance, × frame diagonal (the papers' cue)",
        measure, measure_at, at_most("hand_object_threshold"), gate=True),
    Cue("tool_distance", 2, "tool–object box distance, × frame diagonal (the papers' cue)",
        measure, measure_at, at_most("tool_object_threshold"), gate=True),
)
