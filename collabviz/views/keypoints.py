"""A hand detector's landmarks in the recording: ``scene/hands/<hand>/keypoints``.

One ``Points2D`` entity per hand slot (``RH_P1``), 21 points a frame with
keypoint ids 0–20, drawn as a skeleton through the ``AnnotationContext``
logged at ``scene/hands`` (it applies to every entity below it): the class
"hand" names each landmark (hover shows "index_tip") and lists the bones
(``pipeline.perception.landmarks.HAND_SKELETON``). Nothing is logged when no
hand carries keypoints (``Detections.hand_keypoints`` is None).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from pipeline.detections import Detections
from pipeline.perception.landmarks import HAND_SKELETON, LANDMARK_NAMES

from ..video import frame_index
from .base import Content, View, layer
from .style import person_colour

HAND_CLASS = 0


def hand_annotation() -> rr.AnnotationContext:
    return rr.AnnotationContext([rr.ClassDescription(
        info=rr.AnnotationInfo(id=HAND_CLASS, label="hand"),
        keypoint_annotations=[rr.AnnotationInfo(id=i, label=name) for i, name in enumerate(LANDMARK_NAMES)],
        keypoint_connections=list(HAND_SKELETON))])


def log_hand_keypoints(rec: rr.RecordingStream, det: Detections, root: str = "") -> None:
    """Every hand slot's landmarks over the clip (one ``send_columns`` per slot)."""
    if det.hand_keypoints is None:
        return
    indexes = frame_index(det.num_frames)
    rec.log("scene/hands", hand_annotation(), static=True)
    n = det.hand_keypoints.shape[2]
    for h, hand in enumerate(det.hands):
        points = det.hand_keypoints[:, h]                # [F, 21, 2]
        present = ~np.isnan(points[:, 0, 0])
        if not present.any():
            continue
        path = f"scene/hands/{hand.token}/keypoints"
        shown = points[present].reshape(-1, 2)
        columns = rr.Points2D.columns(positions=shown, keypoint_ids=np.tile(np.arange(n), int(present.sum())),
                                      class_ids=np.full(len(shown), HAND_CLASS))
        rec.send_columns(path, indexes=indexes, columns=columns.partition(np.where(present, n, 0)))
        rec.log(path, rr.Points2D.from_fields(colors=[person_colour(hand.person)], radii=rr.Radius.ui_points(2.0),
                                              draw_order=12.0), static=True)


def _layers(content: Content):
    det = content.result.detections
    return [] if det.hand_keypoints is None else [layer("keypoints", None, log_hand_keypoints, det)]


# no blueprint item: the scene view shows everything under scene/
VIEW = View("keypoints", _layers, live="clip")
