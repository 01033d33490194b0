"""Overlap: how much of the hand box the object covers.

A hand holding or pushing something covers part of it in the image, and the
object covers part of the hand box; a hand beside an object merely comes
close. The value is the intersection area over the hand box's area (0 to 1).
A link needs at least ``min_hand_overlap`` (0: the cue is off). Weak alone —
a hand passing in front of an object overlaps it too — so the ``contact``
preset leaves it off; see the ablation in docs/pipeline.md.
"""

from __future__ import annotations

from ..boxes import overlap_fraction, overlap_fraction_at
from .base import Cells, Cue, Knob, at_least


def measure(cells: Cells, params):
    a, b, _ = cells.at(0)
    return overlap_fraction(a, b)


def measure_at(a, b, f, params, diagonal, fps):
    return overlap_fraction_at(a[f], b[f])


CUES = (Cue("overlap", 1, "fraction of the hand box covered by the object", measure, measure_at,
            at_least("min_hand_overlap"),
            active=lambda params: params.min_hand_overlap > 0,
            params={"min_hand_overlap": Knob(
                float, 0.0, min=0.0, max=1.0, step=0.05, unit="of the hand box", first_read_by="pairing",
                help="round 1: a hand pairs with an object only if the object covers at least this "
                     "fraction of the hand box (0: off)")}),)
