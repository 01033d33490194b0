"""Identities over time: IoU tracking with an optimal assignment per frame.

Each frame's detections are matched to the live tracks by maximum total IoU
(``lap.lapjv``, the Jonker–Volgenant solver ByteTrack-style trackers use),
pairs below ``min_iou`` refused. A track survives ``max_age`` frames
without a match, predicted at constant velocity meanwhile, so a person
walking behind a pole keeps their id.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return inter / np.where(union > 0, union, 1)


def assign(cost: np.ndarray, limit: float) -> list[tuple[int, int]]:
    """Optimal row→column matching with costs above ``limit`` refused."""
    import lap
    if cost.size == 0:
        return []
    _, rows, _ = lap.lapjv(cost, extend_cost=True, cost_limit=limit)
    return [(r, int(c)) for r, c in enumerate(rows) if c >= 0]


@dataclass
class _Track:
    id: int
    box: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(4))
    missed: int = 0


class IoUTracker:
    def __init__(self, min_iou: float = 0.2, max_age: int = 15):
        self.min_iou, self.max_age = min_iou, max_age
        self.tracks: list[_Track] = []
        self.next_id = 0

    def update(self, boxes: np.ndarray) -> list[int]:
        """Track ids for this frame's boxes, in their order."""
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        predicted = np.array([t.box + t.velocity * (1 + t.missed) for t in self.tracks]).reshape(-1, 4)
        pairs = assign(1 - iou_matrix(boxes, predicted), 1 - self.min_iou)
        ids = [-1] * len(boxes)
        matched = set()
        for d, t in pairs:
            track = self.tracks[t]
            track.velocity = 0.5 * track.velocity + 0.5 * (boxes[d] - track.box) / (1 + track.missed)
            track.box, track.missed = boxes[d], 0
            ids[d] = track.id
            matched.add(t)
        for t, track in enumerate(self.tracks):
            if t not in matched:
                track.missed += 1
        self.tracks = [t for t in self.tracks if t.missed <= self.max_age]
        for d, tid in enumerate(ids):
            if tid < 0:
                self.tracks.append(_Track(self.next_id, boxes[d]))
                ids[d] = self.next_id
                self.next_id += 1
        return ids


def id_switches(frames: list[dict], key: str = "persons", id_key: str = "id",
                gap: int = 15, min_iou: float = 0.3) -> int:
    """Track fragmentations: a new id whose first box overlaps the last box of
    an id that vanished at most ``gap`` frames before — the same thing, renamed."""
    first, last = {}, {}
    for fr in frames:
        for item in fr.get(key, []):
            tid = item[id_key]
            first.setdefault(tid, (fr["index"], item["box"]))
            last[tid] = (fr["index"], item["box"])
    switches = 0
    for tid, (start, box) in first.items():
        for other, (end, other_box) in last.items():
            if other != tid and 0 < start - end <= gap and \
                    iou_matrix(np.array([box]), np.array([other_box]))[0, 0] >= min_iou:
                switches += 1
                break
    return switches
