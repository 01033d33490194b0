"""Hand boxes from body keypoints, the way OpenPose crops hands.

OpenPose's body-to-hand step places the hand beyond the wrist along the
forearm and sizes it from the forearm's length. Here: centre = wrist +
0.35 · (wrist − elbow), side = 1.2 · |wrist − elbow| (clamped to 3–25 % of
the person's box height); without a visible elbow, a box of 20 % of the
person's height centred on the wrist. The score is the wrist's confidence.
Keypoints 9/10 are the person's own left/right wrist, 7/8 the elbows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .models import Poses

LEFT_ELBOW, RIGHT_ELBOW, LEFT_WRIST, RIGHT_WRIST = 7, 8, 9, 10
BEYOND_WRIST = 0.35
SIZE_PER_FOREARM = 1.2


@dataclass(frozen=True)
class HandBox:
    person: int          # index into the frame's poses
    side: str            # "left" | "right"
    box: tuple[float, float, float, float]
    score: float
    wrist: tuple[float, float]  # the wrist keypoint the box was placed from


def hand_boxes(poses: Poses, keypoint_threshold: float = 0.2) -> list[HandBox]:
    out = []
    for i, (kp, pbox) in enumerate(zip(poses.keypoints, poses.boxes)):
        height = max(float(pbox[3] - pbox[1]), 1.0)
        for side, wrist_i, elbow_i in (("left", LEFT_WRIST, LEFT_ELBOW), ("right", RIGHT_WRIST, RIGHT_ELBOW)):
            wx, wy, wc = kp[wrist_i]
            if wc < keypoint_threshold:
                continue
            ex, ey, ec = kp[elbow_i]
            if ec >= keypoint_threshold:
                dx, dy = wx - ex, wy - ey
                cx, cy = wx + BEYOND_WRIST * dx, wy + BEYOND_WRIST * dy
                size = float(np.clip(SIZE_PER_FOREARM * np.hypot(dx, dy), 0.03 * height, 0.25 * height))
            else:
                cx, cy, size = wx, wy, 0.2 * height
            half = size / 2
            out.append(HandBox(i, side, (cx - half, cy - half, cx + half, cy + half), float(wc),
                               (float(wx), float(wy))))
    return out
