"""Per-hand time series (the distance and cue views draw them alike)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from pipeline.detections import Detections

from ..video import TIMELINE
from .style import person_colour


def log_hand_series(rec: rr.RecordingStream, det: Detections, path: str, values: np.ndarray) -> None:
    """``values[frame, hand]`` as one line per hand (``path/<hand>``) in its person's colour, where finite."""
    for h, hand in enumerate(det.hands):
        v = values[:, h]
        frames = np.flatnonzero(np.isfinite(v))
        if not len(frames):
            continue
        rec.log(f"{path}/{hand.token}", rr.SeriesLines(colors=[person_colour(hand.person)], names=[hand.token]),
                static=True)
        rec.send_columns(f"{path}/{hand.token}", indexes=[rr.TimeColumn(TIMELINE, sequence=frames)],
                         columns=rr.Scalars.columns(scalars=v[frames]))
