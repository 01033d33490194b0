"""Overlap: how much of the hand box the object covers.

A hand holding or pushing something covers part of it in the image, and the
object covers part of the hand box; a hand beside an object merely comes
close. The value is the intersection area over the hand box's area (0 to 1).
A link needs at least ``min_hand_overlap`` (0: the cue is off). Weak alone —
a hand passing in front of an object overlaps it too — so the ``contact``
preset leaves it off; see the ablation in docs/pipeline.md.
"""

from __future__ import annotations

import numpy as np

from .base import Cells, Cue, Knob, at_least


def measure(cells: Cells, params):
    a, b, _ = cells.at(0)
    ix = np.maximum(0.0, np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]))
    iy = np.maximum(0.0, np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]))
    area = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    return np.where(area > 0, ix * iy / np.where(area > 0, area, 1.0), 0.0)


def measure_at(a, b, f, params, diagonal, fps):
    x, y = a[f], b[f]
    ix = max(0.0, min(x[2], y[2]) - max(x[0], y[0]))
    iy = max(0.0, min(x[3], y[3]) - max(x[1], y[1]))
    area = (x[2] - x[0]) * (x[3] - x[1])
    return ix * iy / area if area > 0 else 0.0


CUES = (Cue("overlap", 1, "fraction of the hand box covered by the object", measure, measure_at,
            at_least("min_hand_overlap"),
            active=lambda params: params.min_hand_overlap > 0,
            params={"min_hand_overlap": Knob(
                float, 0.0, min=0.0, max=1.0, step=0.05, unit="of the hand box",
                help="round 1: a hand pairs with an object only if the object covers at least this "
                     "fraction of the hand box (0: off)")}),)
