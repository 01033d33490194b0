"""OpenPose keypoint folders (hands) + COCO results or MOT tracks (objects) → one clip.

OpenPose ``--write_json`` writes one ``*_keypoints.json`` per frame
(doc/02_output.md of CMU-Perceptual-Computing-Lab/openpose): ``version``,
``people[]`` with flat ``x, y, c`` lists ``pose_keypoints_2d`` (BODY_25: 25
points, COCO: 18), ``hand_left_keypoints_2d`` and ``hand_right_keypoints_2d``
(21 points each; all zero where no hand was found). Left and right are the
person's own, as in collabviz. The frame is the number the file name ends
with before ``_keypoints.json`` (12 digits when OpenPose read a video; an
image folder's own numbers otherwise).

Decisions the format leaves open:

* A hand's box is the extent of its keypoints above ``--keypoint-score``,
  widened by ``HAND_MARGIN`` of its larger side on every side; its score the
  mean confidence of those points. With fewer than ``MIN_HAND_POINTS`` such
  points, the hand comes from the wrist and elbow as ``collabviz detect``'s
  does (``pipeline/perception/hands.py``), with this layout's indices.
* ``person_id`` is ``[-1]`` unless OpenPose's tracker ran, and ``people``
  comes in any order, so persons are tracked over frames on their body
  keypoints' extent (``tracks.NearestTracker``: why not the IoU tracker),
  and numbered in order of first appearance (left to right within one frame).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

from .base import (BadInput, Imported, Importer, MAX_FRAME, add_clip_arguments, clip_header, geometry, listed, read_input,
                   show, unit_interval)
from . import objects as object_sources
from .tracks import NearestTracker

SUFFIX = "_keypoints.json"
#: (wrist, elbow) per side in each body layout (doc/02_output.md; both start Nose, Neck, RShoulder, RElbow, ...)
LAYOUTS = {25: ("BODY_25", {"right": (4, 3), "left": (7, 6)}),
           18: ("COCO", {"right": (4, 3), "left": (7, 6)})}
HAND_POINTS = 21
#: fewer confident hand keypoints than this: the hand box comes from wrist and elbow instead
MIN_HAND_POINTS = 3
#: the hand box: the keypoints' extent widened by this fraction of its larger side, on each side
HAND_MARGIN = 0.1
#: the COCO-17 indices ``pipeline.perception.hands`` reads (elbows 7/8, wrists 9/10: left, right)
_COCO17 = {"left": (9, 7), "right": (10, 8)}
_FRAME = re.compile(r"(\d+)" + re.escape(SUFFIX) + r"$")


def frame_number(path: Path) -> int:
    m = _FRAME.search(path.name)
    if not m:
        raise BadInput(f"{path}: file name: expected NAME_<frame number>{SUFFIX} (OpenPose --write_json)")
    n = int(m[1][-12:]) if len(m[1]) > 12 else int(m[1])
    if n > MAX_FRAME:
        raise BadInput(f"{path}: file name: frame number {n} is beyond {MAX_FRAME:,}")
    return n


def _points(values, where: str, field: str, count: int | None) -> np.ndarray:
    """A flat ``x, y, c`` list as ``[n, 3]``, checked."""
    if not isinstance(values, list):
        raise BadInput(f"{where}: {field}: expected a list of x, y, c numbers, got {type(values).__name__}")
    if count is not None and len(values) not in (0, 3 * count):
        raise BadInput(f"{where}: {field}: expected {3 * count} numbers ({count} keypoints × x, y, c), "
                       f"got {len(values)}")
    if len(values) % 3:
        raise BadInput(f"{where}: {field}: {len(values)} numbers is not a whole number of x, y, c keypoints")
    try:
        arr = np.array(values, dtype=float).reshape(-1, 3)
    except (TypeError, ValueError):
        bad = next(v for v in values if isinstance(v, bool) or not isinstance(v, (int, float)))
        raise BadInput(f"{where}: {field}: expected numbers, got {show(bad)}") from None
    if not np.isfinite(arr).all() or (np.abs(arr) > 1e9).any():
        k = int(np.flatnonzero(~(np.isfinite(arr) & (np.abs(arr) <= 1e9)).any(axis=1))[0])
        raise BadInput(f"{where}: {field}: keypoint {k}: expected finite numbers, got {arr[k].tolist()}")
    return arr


def hand_from_keypoints(points: np.ndarray, threshold: float) -> tuple[list[float], float] | None:
    """(box, score) from 21 hand keypoints, or None when too few are confident."""
    ok = points[:, 2] > threshold
    if ok.sum() < MIN_HAND_POINTS:
        return None
    xy = points[ok, :2]
    (x1, y1), (x2, y2) = xy.min(axis=0), xy.max(axis=0)
    pad = HAND_MARGIN * max(x2 - x1, y2 - y1)
    return [x1 - pad, y1 - pad, x2 + pad, y2 + pad], float(points[ok, 2].mean())


def hands_from_arms(pose: np.ndarray, layout: dict, box: np.ndarray, threshold: float) -> dict[str, tuple]:
    """side → (box, score) from wrist and elbow: ``perception.hands`` on the COCO-17 points it reads."""
    from pipeline.perception.hands import hand_boxes
    from pipeline.perception.models import Poses
    kp = np.zeros((1, 17, 3))
    for side, (wrist, elbow) in layout.items():
        kp[0, _COCO17[side][0]] = pose[wrist]
        kp[0, _COCO17[side][1]] = pose[elbow]
    found = hand_boxes(Poses(kp, box[None], np.ones(1)), threshold)
    return {h.side: (list(h.box), h.score) for h in found}


def read_person(person, where: str, threshold: float):
    """One entry of ``people``: (body box or None, body score, {side: (box, score)})."""
    if not isinstance(person, dict):
        raise BadInput(f"{where}: expected an object with pose_keypoints_2d")
    if "pose_keypoints_2d" not in person:
        raise BadInput(f"{where}: pose_keypoints_2d: missing")
    pose = _points(person["pose_keypoints_2d"], where, "pose_keypoints_2d", None)
    if len(pose) and len(pose) not in LAYOUTS:
        raise BadInput(f"{where}: pose_keypoints_2d: {len(pose)} keypoints; expected 25 (BODY_25) "
                       f"or 18 (COCO) × x, y, c")
    seen = pose[pose[:, 2] > threshold] if len(pose) else pose
    body = None
    if len(seen):
        (x1, y1), (x2, y2) = seen[:, :2].min(axis=0), seen[:, :2].max(axis=0)
        body = np.array([x1, y1, x2, y2])
    hands = {}
    for side in ("left", "right"):
        key = f"hand_{side}_keypoints_2d"
        points = _points(person.get(key, []), where, key, HAND_POINTS)
        found = hand_from_keypoints(points, threshold) if len(points) else None
        if found is not None:
            hands[side] = found
    missing = [s for s in ("left", "right") if s not in hands]
    if missing and body is not None and len(pose):
        arms = hands_from_arms(pose, LAYOUTS[len(pose)][1], body, threshold)
        hands.update({s: arms[s] for s in missing if s in arms})
    if body is None and hands:  # only a hand was seen: the person is where the hands are
        boxes = np.array([b for b, _ in hands.values()])
        body = np.array([*boxes[:, :2].min(axis=0), *boxes[:, 2:].max(axis=0)])
    score = float(seen[:, 2].mean()) if len(seen) else max((s for _, s in hands.values()), default=0.0)
    return body, score, hands


def read_keypoints(path: Path, threshold: float):
    data = read_input(path)
    from pipeline.inputfile import InputFileError, decode_json
    try:
        doc = decode_json(data, path)
    except InputFileError as exc:
        raise BadInput(str(exc)) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("people"), list):
        raise BadInput(f"{path}: people: expected an OpenPose keypoints object with a 'people' list")
    return [read_person(p, f"{path}: people[{i}]", threshold) for i, p in enumerate(doc["people"])]


def read(args: argparse.Namespace, progress, out: Path) -> list[Imported]:
    folder = Path(args.keypoints)
    files = listed(folder, SUFFIX, "OpenPose keypoints (--write_json)")
    by_frame: dict[int, Path] = {}
    for path in files:
        n = frame_number(path)
        if n in by_frame:
            raise BadInput(f"{path}: file name: frame {n} is also {by_frame[n].name}")
        by_frame[n] = path
    objects = object_sources.read(args)
    g = geometry(args, objects.size, "--categories DATASET.json with image sizes" if objects.kind == "COCO results" else "")
    num_frames = max(max(by_frame), objects.last) + 1
    tracker = NearestTracker()
    frames = []
    for done, index in enumerate(range(num_frames)):
        people = read_keypoints(by_frame[index], args.keypoint_score) if index in by_frame else []
        people = sorted((p for p in people if p[0] is not None), key=lambda p: (p[0][0] + p[0][2], p[0][1]))
        ids = tracker.update(np.array([p[0] for p in people]).reshape(-1, 4))
        hands = [{"person": int(pid), "side": side, "box": _r(box), "score": round(score, 4)}
                 for pid, (_, _, found) in zip(ids, people) for side, (box, score) in sorted(found.items())]
        persons = [{"id": int(pid), "box": _r(body), "score": round(score, 4)}
                   for pid, (body, score, _) in zip(ids, people)]
        objs = objects.frames.get(index, [])
        if hands or objs or persons:
            frames.append({"index": index, "hands": hands, "objects": objs, "persons": persons})
        if index in by_frame:
            progress(done + 1, num_frames)
    name = getattr(args, "name", None) or folder.resolve().name
    return [Imported(clip_header(name, g, num_frames, out), objects.labels, frames,
                     f"OpenPose keypoints {folder} + {objects.kind} {objects.path}")]


def _r(box) -> list[float]:
    return [round(float(v), 3) for v in box]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("keypoints", metavar="KEYPOINTS_DIR", help="OpenPose --write_json folder (*_keypoints.json)")
    object_sources.add_arguments(p)
    add_clip_arguments(p, " (default: the video's, else the image sizes of --categories)",
                       "the keypoints folder's")
    p.add_argument("--keypoint-score", type=unit_interval, default=0.2, metavar="C",
                   help="keypoints below this confidence are not seen (default 0.2, as `collabviz detect`)")


IMPORTER = Importer(
    "openpose", "OpenPose keypoint folders (hands) + COCO detection results or MOT tracks (objects) → one clip",
    _add_arguments, read, one_clip=True, description=__doc__)
