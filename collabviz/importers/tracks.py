"""Identities over frames for imported boxes that carry none (persons, objects).

``collabviz detect``'s IoU tracker (``pipeline/perception/tracking.py``)
predicts each box at constant velocity and needs the new box to overlap the
prediction. Imported boxes break both: a spoon 10 px wide stirring back and
forth, missed for two frames, comes back beside its predicted box, not over
it; a person's box from OpenPose keypoints stretches and shrinks as an arm
reaches out and back. Either becomes two tracks, and one stirring or one
handover becomes two. Matching each box to the nearest last box, by centre distance relative to the box's size, keeps them, and the
optimal assignment (the same ``tracking.assign``) keeps two neighbours apart.
"""

from __future__ import annotations

import numpy as np


class NearestTracker:
    """Track ids for boxes that carry none, frame by frame: the live track whose last box is nearest, centre to centre, within ``max_shift`` of the
    larger box's diagonal (the optimal assignment per frame, ``tracking.assign``);
    a track lives ``max_age`` frames unseen. ``update`` returns ids in the boxes' order."""

    def __init__(self, max_shift: float = 1.0, max_age: int = 15):
        self.max_shift, self.max_age = max_shift, max_age
        self.boxes = np.zeros((0, 4))
        self.ids = np.zeros(0, dtype=int)
        self.missed = np.zeros(0, dtype=int)
        self.next_id = 0

    def update(self, boxes: np.ndarray) -> list[int]:
        from pipeline.perception.tracking import assign
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        from pipeline.geometry import centre_distance
        diag = lambda b: np.hypot(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1])  # noqa: E731
        shift = centre_distance(boxes[:, None], self.boxes[None])
        scale = np.maximum(np.maximum(diag(boxes)[:, None], diag(self.boxes)[None]), 1e-9)
        cost = shift / scale
        ids = np.full(len(boxes), -1)
        for d, t in assign(cost, self.max_shift):
            ids[d] = self.ids[t]
            self.boxes[t], self.missed[t] = boxes[d], -1
        self.missed += 1
        alive = self.missed <= self.max_age
        new = ids < 0
        ids[new] = np.arange(self.next_id, self.next_id + new.sum())
        self.next_id += int(new.sum())
        self.boxes = np.concatenate([self.boxes[alive], boxes[new]])
        self.ids = np.concatenate([self.ids[alive], ids[new]])
        self.missed = np.concatenate([self.missed[alive], np.zeros(int(new.sum()), dtype=int)])
        return ids.tolist()
