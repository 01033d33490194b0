"""Palms in a frame: MediaPipe's palm detector (``palm_detection_full``), decoded as MediaPipe does.

The model is an SSD: 2016 anchors, each with a box offset, 7 palm keypoints
and a score logit. This module re-implements the three MediaPipe calculators
the hand graph runs after the model, with the options of
``palm_detection_full.pbtxt`` (mediapipe 0.10.21):

- ``SsdAnchorsCalculator`` (``ssd_anchors``): 4 layers, strides 8, 16, 16, 16,
  scales 0.1484375–0.75, one aspect ratio plus the interpolated scale, offset
  0.5, fixed anchor size; consecutive layers of one stride share a grid, so
  stride 8 gives 24×24 cells × 2 anchors and stride 16 gives 12×12 × 6.
- ``TensorsToDetectionsCalculator`` (``decode``): centre = raw / 192 + the
  anchor's centre, size = raw / 192, keypoints likewise; score = sigmoid of the
  logit clipped to ±100.
- ``NonMaxSuppressionCalculator`` with ``algorithm: WEIGHTED`` (``weighted_nms``):
  a palm's overlapping duplicates (IoU > 0.3) are not just dropped but averaged
  into it, weighted by score. The two palms of a clasped pair of hands differ
  little in position; averaging the cluster steadies the box and keypoints the
  crop is built from, which plain NMS (the best single anchor) does not.

The image is letterboxed to a centred square (zeros), as MediaPipe's
``ImageToTensorCalculator`` with ``keep_aspect_ratio`` does, and the detections
mapped back to frame pixels. ``palm_rect`` turns a palm into the rotated crop
the landmark model reads (rotation from the wrist to the middle finger's base).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..boxes import centre_at
from .models import image_model_session, run_session

INPUT_SIZE = 192
NUM_ANCHORS = 2016
NUM_KEYPOINTS = 7          # wrist, index/middle/ring/pinky bases, thumb base, thumb joint
WRIST, MIDDLE_BASE = 0, 2  # the keypoints the crop's rotation is taken from
NMS_OVERLAP = 0.3
MIN_SCORE = 0.5
#: ``palm_detection_full.pbtxt``'s RectTransformationCalculator: the palm box grown into a hand crop
PALM_TO_CROP_SCALE, PALM_TO_CROP_SHIFT = 2.6, -0.5


@dataclass(frozen=True)
class Palms:
    boxes: np.ndarray       # [n, 4] x1 y1 x2 y2, frame pixels; not clipped: a palm at the edge runs past it
    keypoints: np.ndarray   # [n, 7, 2] frame pixels
    scores: np.ndarray      # [n]


@dataclass(frozen=True)
class RotatedRect:
    """A square crop in frame pixels: centre, side, rotation (radians, clockwise in image coordinates)."""
    cx: float
    cy: float
    side: float
    angle: float


def ssd_anchors(input_size: int = INPUT_SIZE, strides=(8, 16, 16, 16), min_scale: float = 0.1484375,
                max_scale: float = 0.75, offset: float = 0.5) -> np.ndarray:
    """Anchor centres [n, 2] in [0, 1], in the model's output order (``SsdAnchorsCalculator``
    with ``fixed_anchor_size``: every anchor is 1 × 1, so only the centres matter)."""
    num_layers = len(strides)

    def scale(i: int) -> float:
        return min_scale + (max_scale - min_scale) * i / (num_layers - 1) if num_layers > 1 else min_scale

    centres, layer = [], 0
    while layer < num_layers:
        per_cell = 0
        last = layer
        while last < num_layers and strides[last] == strides[layer]:
            per_cell += 2  # aspect ratio 1.0, then the scale interpolated with the next layer's
            last += 1
        grid = math.ceil(input_size / strides[layer])
        y, x = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")
        cells = np.stack([(x.ravel() + offset) / grid, (y.ravel() + offset) / grid], axis=1)
        centres.append(np.repeat(cells, per_cell, axis=0))
        layer = last
    return np.concatenate(centres).astype(np.float32)


ANCHORS = ssd_anchors()


def decode(raw: np.ndarray, logits: np.ndarray, anchors: np.ndarray = ANCHORS,
           min_score: float = MIN_SCORE, input_size: int = INPUT_SIZE) -> Palms:
    """Model outputs → palms in the model's normalised input square, scored, not yet suppressed."""
    scores = 1.0 / (1.0 + np.exp(-np.clip(logits.reshape(-1), -100.0, 100.0)))
    keep = scores >= min_score
    raw, scores, anchors = raw[keep], scores[keep], anchors[keep]
    centre = raw[:, :2] / input_size + anchors
    half = raw[:, 2:4] / input_size / 2
    boxes = np.concatenate([centre - half, centre + half], axis=1)
    keypoints = raw[:, 4:4 + 2 * NUM_KEYPOINTS].reshape(-1, NUM_KEYPOINTS, 2) / input_size + anchors[:, None]
    return Palms(boxes, keypoints, scores)


def weighted_nms(palms: Palms, overlap: float = NMS_OVERLAP) -> Palms:
    """MediaPipe's weighted non-maximum suppression: best first, each palm's cluster
    (IoU above ``overlap``, itself included) averaged by score; the best's score kept."""
    from .tracking import iou_matrix
    order = np.argsort(-palms.scores, kind="stable")
    remaining = list(order)
    boxes, keypoints, scores = [], [], []
    iou = iou_matrix(palms.boxes, palms.boxes)
    while remaining:
        best = remaining[0]
        cluster = [i for i in remaining if iou[best, i] > overlap or i == best]
        weights = palms.scores[cluster][:, None]
        total = float(weights.sum())
        boxes.append((palms.boxes[cluster] * weights).sum(axis=0) / total)
        keypoints.append((palms.keypoints[cluster] * weights[:, :, None]).sum(axis=0) / total)
        scores.append(float(palms.scores[best]))
        remaining = [i for i in remaining if i not in set(cluster)]
    if not scores:
        return Palms(np.zeros((0, 4)), np.zeros((0, NUM_KEYPOINTS, 2)), np.zeros(0))
    return Palms(np.array(boxes), np.array(keypoints), np.array(scores))


def letterbox_square(frame: np.ndarray, size: int) -> tuple[np.ndarray, float, tuple[float, float]]:
    """The frame centred in a black square of ``size``, RGB in [0, 1]; (image, frame px per
    input px, where the frame's top-left lands in the square's normalised coordinates)."""
    import cv2
    h, w = frame.shape[:2]
    side = max(h, w)
    r = size / side
    nh, nw = max(1, round(h * r)), max(1, round(w * r))
    canvas = np.zeros((size, size, 3), np.float32)
    top, left = (size - nh) // 2, (size - nw) // 2
    canvas[top:top + nh, left:left + nw] = cv2.resize(frame, (nw, nh), interpolation=cv2.INTER_LINEAR)[:, :, ::-1] / 255.0
    return canvas, 1.0 / r, (left / size, top / size)


class PalmDetector:
    """``palm_detection_full.onnx``: a BGR frame → palms in frame pixels.

    The boxes are not clipped to the frame: MediaPipe builds the landmark crop from
    the detection as the model gives it, and a palm cut by the frame's edge keeps its
    whole extent and centre that way (clipped, the crop would slide into the frame,
    away from the hand). Whatever is shown of a hand is clipped later, in ``hand_tracking``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        wanted = sorted([[1, NUM_ANCHORS, 4 + 2 * NUM_KEYPOINTS], [1, NUM_ANCHORS, 1]])
        self.session, self.input_name, shapes = image_model_session(
            self.path, INPUT_SIZE, lambda shapes: sorted(shapes) == wanted, "a MediaPipe palm detector",
            "1×2016×18 boxes and 1×2016×1 scores")
        self.box_output = 0 if shapes[0][2] == 4 + 2 * NUM_KEYPOINTS else 1

    def __call__(self, frame: np.ndarray, min_score: float = MIN_SCORE) -> Palms:
        blob, px, (left, top) = letterbox_square(frame, INPUT_SIZE)
        out = run_session(self.session, self.path, self.input_name, blob[None])
        raw, logits = out[self.box_output][0], out[1 - self.box_output][0]
        palms = weighted_nms(decode(raw, logits, min_score=min_score))
        scale = px * INPUT_SIZE  # normalised square → frame pixels
        boxes = (palms.boxes - [left, top, left, top]) * scale
        keypoints = (palms.keypoints - [left, top]) * scale
        return Palms(boxes, keypoints, palms.scores)


def upright_angle(start: np.ndarray, end: np.ndarray) -> float:
    """The rotation that turns the ``start`` → ``end`` direction to point up
    (MediaPipe's ``ComputeRotation`` with a target angle of 90°), in (-π, π]."""
    angle = math.pi / 2 - math.atan2(-(end[1] - start[1]), end[0] - start[0])
    return angle - 2 * math.pi * math.floor((angle + math.pi) / (2 * math.pi))


def grown_rect(cx: float, cy: float, width: float, height: float, angle: float,
               scale: float, shift_y: float) -> RotatedRect:
    """``RectTransformationCalculator`` with ``square_long``: shifted along the rotated
    vertical by ``shift_y`` × height, made square on its long side, scaled."""
    cx += -height * shift_y * math.sin(angle)
    cy += height * shift_y * math.cos(angle)
    return RotatedRect(cx, cy, max(width, height) * scale, angle)


def palm_rect(box: np.ndarray, keypoints: np.ndarray) -> RotatedRect:
    """The landmark model's crop for one palm: its box, turned upright from the wrist to the
    middle finger's base, moved towards the fingers and grown 2.6× (MediaPipe's hand graph)."""
    angle = upright_angle(keypoints[WRIST], keypoints[MIDDLE_BASE])
    cx, cy = centre_at(box)
    return grown_rect(cx, cy, box[2] - box[0], box[3] - box[1], angle, PALM_TO_CROP_SCALE, PALM_TO_CROP_SHIFT)
