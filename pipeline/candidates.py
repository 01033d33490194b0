"""Who may pair with whom, before any threshold: for each (frame, anchor) row,
the box distance to every object and the nearest one.

Round 1's rows are the usable hands of every frame; round 2's are the hands
that hold a tool, each row measured from the held tool's box. Only real rows
are measured: hands are missing from many frames and most hands hold nothing
most of the time, so memory follows the boxes present, not frames × hands ×
objects (a ``[frame, tool, object]`` table of a long clip with many tracks
would not fit). Nothing here reads a threshold or a K, which is why a live
panel computes round 1 once per clip (``pipeline.memo``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .detections import Detections
from .boxes import box_distance, centre_distance
from .geometry import nearest
from .types import NONE



@dataclass(frozen=True, eq=False)
class Candidates:
    """Rows ``(frame, anchor)`` and each row's distances to every object."""

    f: np.ndarray         # [R] frame of the row
    anchor: np.ndarray    # [R] the box measured from: a hand (round 1) or the held tool's slot (round 2)
    hand: np.ndarray      # [R] the hand whose ``[frame, hand]`` cell the row's link is reported in
    primary: np.ndarray   # [R, T] configured box distance, NaN where the object is no candidate
    tiebreak: np.ndarray  # [R, T] centre distance: orders equal primaries (overlapping boxes)
    closest: np.ndarray   # [R] the nearest candidate, -1 if none
    distance: np.ndarray  # [R] its primary distance, NaN if none

    def __len__(self) -> int:
        return len(self.f)


def _measured(f: np.ndarray, anchor: np.ndarray, hand: np.ndarray, anchor_box: np.ndarray,
              det: Detections, candidate: np.ndarray, measure: str) -> Candidates:
    a, objects = anchor_box[:, None, :], det.object_box[f]
    primary = np.where(candidate, box_distance(a, objects, measure), np.nan)
    tiebreak = centre_distance(a, objects)
    closest, distance = nearest(primary, tiebreak, np.inf)
    return Candidates(f, anchor, hand, primary, tiebreak, closest, distance)


def hand_candidates(det: Detections, measure: str, hand_ok: np.ndarray, object_ok: np.ndarray) -> Candidates:
    """Round 1 (Alg. 1 lines 4-9): every usable hand against every usable object."""
    f, h = np.nonzero(hand_ok)
    return _measured(f, h, h, det.hand_box[f, h], det, object_ok[f], measure)


def tool_candidates(det: Detections, measure: str, object_ok: np.ndarray, kept_object: np.ndarray) -> Candidates:
    """Round 2 (lines 17-28): each held tool against every other usable object."""
    return tool_rows(det, measure, object_ok, *held_tools(kept_object))


def held_tools(kept_object: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame, hand and tool slot of every (frame, hand) that holds a tool."""
    f, h = np.nonzero(kept_object != NONE)
    return f, h, kept_object[f, h]


def tool_rows(det: Detections, measure: str, object_ok: np.ndarray, f: np.ndarray, hand: np.ndarray,
              tool: np.ndarray) -> Candidates:
    others = object_ok[f] & (np.arange(len(det.tracks))[None, :] != tool[:, None])
    return _measured(f, tool, hand, det.object_box[f, tool], det, others, measure)
