"""A v1 clip re-expressed as OpenPose keypoints and COCO results: what the importers read back.

The round trip of ``tests/test_importers.py`` (every sample clip, people
shuffled per frame, ``person_id`` -1, objects without track ids, must give
the same sentences after ``collabviz import openpose``) and the ``import``
case of ``collabviz bench`` write their inputs with this; the importers'
own fixtures are written by hand from the formats' documentation, not by it.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

#: the importer's margin (HAND_MARGIN), inverted by hand below: box = extent widened by 0.1 × its larger side
MARGIN = 0.1


def openpose_number(v: float) -> float:
    """A keypoint value as OpenPose's JSON writer prints it: 6 significant digits
    (doc/02_output.md: ``582.349,507.866,0.845918``)."""
    return float(f"{v:.6g}")


def hand_points(box, score):
    """21 OpenPose hand keypoints whose extent, widened by MARGIN, is ``box``."""
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    side = max(w, h) / (1 + 2 * MARGIN)            # the extent's larger side
    pad = MARGIN * side
    ix1, iy1, ix2, iy2 = x1 + pad, y1 + pad, x2 - pad, y2 - pad
    pts = [(ix1, iy1), (ix2, iy2), (ix1, iy2), (ix2, iy1)]
    pts += [(ix1 + (ix2 - ix1) * (k % 4) / 3, iy1 + (iy2 - iy1) * (k // 4) / 4) for k in range(17)]
    return [openpose_number(v) for x, y in pts for v in (x, y, score)]


def body_points(anchor, hands):
    """BODY_25 (doc/02_output.md): 0 Nose, 1 Neck, 2 RShoulder, 3 RElbow, 4 RWrist, 5 LShoulder,
    6 LElbow, 7 LWrist, 8 MidHip, 9 RHip, 12 LHip; the rest unseen (0, 0, 0)."""
    ax, ay = anchor
    kp = [[0.0, 0.0, 0.0] for _ in range(25)]
    for i, (x, y) in {0: (ax, ay - 60), 1: (ax, ay - 40), 2: (ax - 25, ay - 40), 5: (ax + 25, ay - 40),
                      8: (ax, ay + 40), 9: (ax - 15, ay + 40), 12: (ax + 15, ay + 40)}.items():
        kp[i] = [x, y, 0.9]
    for side, (shoulder, elbow, wrist) in {"right": (2, 3, 4), "left": (5, 6, 7)}.items():
        if side in hands:
            box, score = hands[side]
            cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
            sx, sy = kp[shoulder][:2]
            kp[wrist] = [cx, cy, score]
            kp[elbow] = [(sx + cx) / 2, (sy + cy) / 2 + 10, score]
    return [openpose_number(v) for p in kp for v in p]


def to_openpose_and_coco(doc: dict, folder: Path, seed: int = 0, top: int | None = None) -> tuple[Path, Path, Path]:
    """``doc`` (v1) → an OpenPose --write_json folder, a COCO results list and its dataset file;
    ``top``: at most that many classes per box (a detector's top-k), else every one it believes."""
    rng = random.Random(seed)
    keypoints = folder / "keypoints"
    keypoints.mkdir(parents=True)
    by_frame = {f["index"]: f for f in doc["frames"]}
    anchors = {}
    for f in doc["frames"]:
        for h in f["hands"]:
            anchors.setdefault(h["person"], []).append(((h["box"][0] + h["box"][2]) / 2, (h["box"][1] + h["box"][3]) / 2))
    anchors = {p: (sum(x for x, _ in c) / len(c), sum(y for _, y in c) / len(c) - 30) for p, c in anchors.items()}
    labels = doc["labels"]
    categories = [{"id": 10 * (k + 1), "name": name, "supercategory": "kitchen"} for k, name in enumerate(labels)]
    images, results = [], []
    for index in range(doc["clip"]["num_frames"]):
        frame = by_frame.get(index, {"hands": [], "objects": []})
        people = []
        for person in sorted(anchors):
            hands = {h["side"]: (h["box"], h["score"]) for h in frame["hands"] if h["person"] == person}
            if not hands:
                continue
            people.append({
                "person_id": [-1], "pose_keypoints_2d": body_points(anchors[person], hands),
                "face_keypoints_2d": [],
                "hand_left_keypoints_2d": hand_points(*hands["left"]) if "left" in hands else [0] * 63,
                "hand_right_keypoints_2d": hand_points(*hands["right"]) if "right" in hands else [0] * 63,
                "pose_keypoints_3d": [], "face_keypoints_3d": [], "hand_left_keypoints_3d": [],
                "hand_right_keypoints_3d": []})
        rng.shuffle(people)
        (keypoints / f"clip_{index:012d}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": people}))
        image_id = 5000 + 7 * index
        images.append({"id": image_id, "file_name": f"frames/{index:06d}.jpg",
                       "width": doc["clip"]["width"], "height": doc["clip"]["height"]})
        for o in frame["objects"]:
            x1, y1, x2, y2 = o["box"]
            ranked = sorted(range(len(o["probs"])), key=lambda k: -o["probs"][k])[:top]
            for k in sorted(ranked):  # one entry per class with its score, no track id
                p = o["probs"][k]
                if p > 0:
                    results.append({"image_id": image_id, "category_id": categories[k]["id"],
                                    "bbox": [x1, y1, x2 - x1, y2 - y1], "score": o["score"] * p})
    rng.shuffle(results)
    (folder / "results.json").write_text(json.dumps(results))
    (folder / "dataset.json").write_text(json.dumps({"images": images, "categories": categories,
                                                     "annotations": []}))
    return keypoints, folder / "results.json", folder / "dataset.json"
