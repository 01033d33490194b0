"""Hands over a video without a body: palm detection, landmarks, and landmark re-use between frames.

As MediaPipe's hand graph does, a hand whose landmarks were found in one frame
is looked for in the next frame in the crop those landmarks give
(``landmarks.landmark_rect``), so the palm detector — the costlier model, on
the whole frame — is not needed for it. The palm detector runs on a frame
when:

- no hand is tracked (the first frame, or every hand was lost);
- a tracked hand was lost in this frame (its presence fell below
  ``min_presence``), to find it again at once;
- every ``palm_interval`` frames while fewer than ``max_hands`` hands are
  tracked, so a hand that enters the picture is found within that many
  frames (1: every frame, MediaPipe's behaviour with fewer hands than its
  maximum; 0: never, only on lost tracks).

A new palm whose centre lies in a tracked hand's box is that hand, not a new
one. Without the landmark model there is nothing to re-use: every frame is a
palm frame, and a hand's box is its palm box grown towards the fingers.
Identities over frames come from ``tracking.IoUTracker`` on the hand boxes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..boxes import centre_at, centres
from .landmarks import LandmarkModel, landmark_rect
from .palms import PalmDetector, RotatedRect, grown_rect, palm_rect, upright_angle
from .tracking import IoUTracker, iou_matrix

#: without landmarks: the palm box grown into the whole hand (measured on COCO 294 against the landmarks' extent)
PALM_TO_HAND_SCALE, PALM_TO_HAND_SHIFT = 1.6, -0.3
DUPLICATE_IOU = 0.5  # two crops that converged on one hand


@dataclass(frozen=True)
class FoundHand:
    track: int
    box: tuple[float, float, float, float]
    score: float                    # hand presence (landmarks), else the palm's score
    right: float | None             # probability it is the person's right hand (None: no landmark model)
    keypoints: np.ndarray | None    # [21, 2] frame pixels (None: no landmark model)
    from_palm: bool                 # found by the palm detector this frame (else: re-used landmarks)


@dataclass
class HandFinder:
    """The hands of one video, frame after frame (it keeps the last frame's crops)."""

    palms: PalmDetector
    landmarks: LandmarkModel | None = None
    min_palm_score: float = 0.5
    min_presence: float = 0.5
    palm_interval: int = 10
    max_hands: int = 4
    tracker: IoUTracker = field(default_factory=IoUTracker)
    crops: list[RotatedRect] = field(default_factory=list)
    frames: int = 0
    palm_frames: int = 0   # frames on which the palm detector ran

    def __call__(self, frame: np.ndarray) -> list[FoundHand]:
        kept: list[tuple] = []   # (box, score, right, keypoints, from_palm)
        lost = False
        for rect in self.crops:
            hand = self._landmarks(frame, rect, from_palm=False)
            if hand is None:
                lost = True
            else:
                kept.append(hand)
        kept = _without_duplicates(kept)
        due = self.palm_interval > 0 and self.frames % self.palm_interval == 0 and len(kept) < self.max_hands
        if self.landmarks is None or not kept or lost or due:
            self.palm_frames += 1
            palms = self.palms(frame, self.min_palm_score)
            for box, points, score in zip(palms.boxes, palms.keypoints, palms.scores):
                centre = centres(box)
                if any(_inside(centre, k[0]) for k in kept):
                    continue
                if self.landmarks is None:
                    kept.append((_clipped(_palm_hand_box(box, points), frame), float(score), None, None, True))
                else:
                    hand = self._landmarks(frame, palm_rect(box, points), from_palm=True)
                    if hand is not None:
                        kept.append(hand)
            kept = _without_duplicates(kept)[:self.max_hands]
        self.frames += 1
        self.crops = [landmark_rect(k[3]) for k in kept if k[3] is not None]
        ids = self.tracker.update(np.array([k[0] for k in kept]).reshape(-1, 4))
        return [FoundHand(int(i), k[0], k[1], k[2], k[3], k[4]) for i, k in zip(ids, kept)]

    def _landmarks(self, frame, rect: RotatedRect, from_palm: bool):
        found = self.landmarks(frame, rect)
        if found.presence < self.min_presence:
            return None
        box = _clipped(found.box, frame)
        if box[2] <= box[0] or box[3] <= box[1]:
            return None  # landmarks wholly outside the frame
        return box, found.presence, found.right, found.points, from_palm


def _clipped(box, frame: np.ndarray) -> tuple[float, float, float, float]:
    h, w = frame.shape[:2]
    return max(0.0, box[0]), max(0.0, box[1]), min(float(w), box[2]), min(float(h), box[3])


def _inside(point: np.ndarray, box) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


def _without_duplicates(hands: list[tuple]) -> list[tuple]:
    """Best first; a hand overlapping a better one by more than ``DUPLICATE_IOU`` is the same hand."""
    hands = sorted(hands, key=lambda k: -k[1])
    if len(hands) < 2:
        return hands
    iou = iou_matrix(np.array([k[0] for k in hands]), np.array([k[0] for k in hands]))
    out = []
    for i, hand in enumerate(hands):
        if all(iou[i, j] <= DUPLICATE_IOU for j in out):
            out.append(i)
    return [hands[i] for i in out]


def _palm_hand_box(box: np.ndarray, keypoints: np.ndarray) -> tuple[float, float, float, float]:
    """A hand's box from its palm alone: the palm square moved towards the fingers and grown."""
    import math
    from .palms import MIDDLE_BASE, WRIST
    angle = upright_angle(keypoints[WRIST], keypoints[MIDDLE_BASE])
    rect = grown_rect(*centre_at(box), box[2] - box[0], box[3] - box[1],
                      angle, PALM_TO_HAND_SCALE, PALM_TO_HAND_SHIFT)
    half = rect.side / 2 * (abs(math.cos(angle)) + abs(math.sin(angle)))  # the turned square's extent
    return (float(rect.cx - half), float(rect.cy - half), float(rect.cx + half), float(rect.cy + half))
