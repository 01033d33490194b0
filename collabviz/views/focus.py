"""``scene/focus``: the hands and objects of the sentence the window chose, over its
frames. Not in the registry: the window sends it on demand into the live recording
(the scene view shows everything under ``scene/``)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from pipeline.result import Result

from ..video import frame_index
from .boxes import boxes_columns
from .style import FOCUS_COLOUR


def log_focus(rec: rr.RecordingStream, result: Result, n: int) -> None:
    """Highlight sentence ``n``'s hands and objects (``scene/focus``) over its frames.

    Sent into the live recording when the window chooses a sentence: one row per
    frame of the clip (empty outside the sentence), so the newest focus replaces
    the previous one at every frame."""
    det, s = result.detections, result.sentences[n - 1]
    F = det.num_frames
    hands = [det.hands.index(h) for h in s.hands]
    objects = [det.tracks.index(t) for t in (s.tool, s.target) if t is not None]
    span = np.zeros(F, dtype=bool)
    span[s.start:s.end + 1] = True
    boxes = np.concatenate([det.hand_box[:, hands], det.object_box[:, objects]], axis=1)
    present = np.concatenate([det.hand_present[:, hands], det.object_present[:, objects]], axis=1) & span[:, None]
    names = [f"[{n}] {det.hands[h].token}" for h in hands] + \
        [f"[{n}] {result.pairing.label(det.labels, o)}_{det.tracks[o]}" for o in objects]
    labels = np.tile(np.array(names, dtype=object), (F, 1))
    colours = np.tile(np.array(FOCUS_COLOUR, dtype=np.uint8), (len(names), 1))
    rec.send_columns("scene/focus", indexes=frame_index(F), columns=boxes_columns(boxes, present, labels, colours))
    # outlined only: its labels (for hover) would sit on the placed ones
    rec.log("scene/focus", rr.Boxes2D.from_fields(radii=3.0, draw_order=30.0, show_labels=False), static=True)
