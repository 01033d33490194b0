"""21 hand keypoints from an upright crop: MediaPipe's hand-landmark model (``hand_landmark_full``).

The crop is a rotated square (``palms.RotatedRect``) warped to 224×224 so the
hand points up, as MediaPipe's hand graph does; the model gives 21 landmarks in
crop pixels (projected back into the frame here), a hand-presence score and a
handedness score. Landmarks follow MediaPipe's order: 0 wrist, then four per
finger from its base to its tip (thumb 1–4, index 5–8, middle 9–12, ring
13–16, little 17–20); ``HAND_SKELETON`` lists the bones.

Handedness: MediaPipe's documentation says its label assumes a mirrored
(selfie) image. Checked on COCO 294, an ordinary photo: the model's score is
0.01 on the man's left hand (his wedding ring; MoveNet's left wrist) and 0.76
on his right, and mirroring the crop turns them to 0.98 and 0.04. So on an
unmirrored image the score (> 0.5) means the person's own right hand, as used here.

``landmark_rect`` is MediaPipe's ``HandLandmarksToRectCalculator`` followed by
its RectTransformation (scale 2.0, shift −0.1): the next frame's crop from this
frame's landmarks, so a tracked hand needs no palm detection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..types import HAND_KEYPOINTS
from .models import image_model_session, run_session
from .palms import RotatedRect, grown_rect, upright_angle

INPUT_SIZE = 224
NUM_LANDMARKS = HAND_KEYPOINTS
WRIST, INDEX_BASE, MIDDLE_BASE, RING_BASE = 0, 5, 9, 13
#: the landmarks MediaPipe's ``HandLandmarksToRectCalculator`` measures the hand by (no fingertips:
#: they swing the box as fingers curl)
RECT_LANDMARKS = (0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18)
LANDMARK_TO_CROP_SCALE, LANDMARK_TO_CROP_SHIFT = 2.0, -0.1

#: bones as (from, to) landmark pairs: palm, then each finger from its base
HAND_SKELETON = ((0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
                 (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (0, 17),
                 (17, 18), (18, 19), (19, 20))
LANDMARK_NAMES = ("wrist", "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip", "index_mcp", "index_pip",
                  "index_dip", "index_tip", "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
                  "ring_mcp", "ring_pip", "ring_dip", "ring_tip", "little_mcp", "little_pip", "little_dip",
                  "little_tip")


@dataclass(frozen=True)
class Landmarks:
    points: np.ndarray   # [21, 2] frame pixels
    presence: float      # the model's hand-presence score in [0, 1]
    right: float         # probability that this is the person's own right hand

    @property
    def box(self) -> tuple[float, float, float, float]:
        """The hand's box: the landmarks' extent."""
        (x1, y1), (x2, y2) = self.points.min(axis=0), self.points.max(axis=0)
        return float(x1), float(y1), float(x2), float(y2)


def crop_matrix(rect: RotatedRect, size: int) -> np.ndarray:
    """The 2×3 affine map from crop pixels (0..size) to frame pixels."""
    c, s = math.cos(rect.angle), math.sin(rect.angle)
    k = rect.side / size
    return np.array([[c * k, -s * k, rect.cx - rect.side / 2 * (c - s)],
                     [s * k, c * k, rect.cy - rect.side / 2 * (s + c)]])


def upright_crop(frame: np.ndarray, rect: RotatedRect, size: int = INPUT_SIZE) -> np.ndarray:
    """The rotated square of a BGR frame as an upright RGB crop in [0, 1] (outside: black)."""
    import cv2
    crop = cv2.warpAffine(frame, crop_matrix(rect, size), (size, size),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT)
    return crop[:, :, ::-1].astype(np.float32) / 255.0


def landmark_rect(points: np.ndarray) -> RotatedRect:
    """Where the hand of these landmarks will be next frame: their rotated extent, grown."""
    p = points[list(RECT_LANDMARKS)]
    wrist = points[WRIST]
    towards = ((points[INDEX_BASE] + points[RING_BASE]) / 2 + points[MIDDLE_BASE]) / 2
    angle = upright_angle(wrist, towards)
    centre = (p.min(axis=0) + p.max(axis=0)) / 2
    c, s = math.cos(-angle), math.sin(-angle)
    d = p - centre
    turned = np.stack([d[:, 0] * c - d[:, 1] * s, d[:, 0] * s + d[:, 1] * c], axis=1)
    lo, hi = turned.min(axis=0), turned.max(axis=0)
    mid = (lo + hi) / 2
    c, s = math.cos(angle), math.sin(angle)
    cx, cy = mid[0] * c - mid[1] * s + centre[0], mid[0] * s + mid[1] * c + centre[1]
    width, height = hi - lo
    return grown_rect(cx, cy, float(width), float(height), angle, LANDMARK_TO_CROP_SCALE, LANDMARK_TO_CROP_SHIFT)


class LandmarkModel:
    """``hand_landmark_full.onnx``: a frame and a crop rectangle → 21 landmarks."""

    OUTPUTS = ([1, 3 * NUM_LANDMARKS], [1, 1], [1, 1], [1, 3 * NUM_LANDMARKS])

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.session, self.input_name, _ = image_model_session(
            self.path, INPUT_SIZE, lambda shapes: shapes == list(self.OUTPUTS), "a MediaPipe hand-landmark model",
            "1×63 landmarks, 1×1 presence, 1×1 handedness, 1×63 world")

    def __call__(self, frame: np.ndarray, rect: RotatedRect) -> Landmarks:
        crop = upright_crop(frame, rect)
        raw, presence, handedness, _ = run_session(self.session, self.path, self.input_name, crop[None])
        xy = raw.reshape(NUM_LANDMARKS, 3)[:, :2]
        m = crop_matrix(rect, INPUT_SIZE)
        points = xy @ m[:, :2].T + m[:, 2]
        return Landmarks(points, float(presence.reshape(-1)[0]), float(handedness.reshape(-1)[0]))
