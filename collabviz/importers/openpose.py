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
import dataclasses
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .base import (BadInput, Imported, Importer, MAX_FRAME, add_clip_arguments, arrow_rows, clip_header, geometry,
                   listed, read_input, read_inputs, rounded, show, unit_interval)
from . import objects as object_sources
from .tracks import track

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


def frame_number(path: str | Path) -> int:
    m = _FRAME.search(os.path.basename(path))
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
    bad = next((v for v in values if isinstance(v, bool) or not isinstance(v, (int, float))), None)
    if bad is not None:  # numpy would take True and "1.0" as numbers
        raise BadInput(f"{where}: {field}: expected numbers, got {show(bad)}")
    arr = np.array(values, dtype=float).reshape(-1, 3)
    unusable = ~(np.isfinite(arr) & (np.abs(arr) <= 1e9))
    if unusable.any():
        k = int(np.flatnonzero(unusable.any(axis=1))[0])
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


def read_keypoints(path: Path, threshold: float, data: bytes | None = None):
    """One file's people, checked one by one (``read_person``): what names a problem."""
    data = read_input(path) if data is None else data
    from pipeline.inputfile import InputFileError, decode_json
    try:
        doc = decode_json(data, path)
    except InputFileError as exc:
        raise BadInput(str(exc)) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("people"), list):
        raise BadInput(f"{path}: people: expected an OpenPose keypoints object with a 'people' list")
    return [read_person(p, f"{path}: people[{i}]", threshold) for i, p in enumerate(doc["people"])]


@dataclass(frozen=True)
class People:
    """Every person of every file, as columns (one row per entry of ``people``, files in order)."""

    file: np.ndarray        # [P] index of the file it is in
    body: np.ndarray        # [P, 4] the seen keypoints' extent (NaN: none seen, no hand either)
    score: np.ndarray       # [P]
    hand_box: np.ndarray    # [P, 2, 4] left, right (NaN: no hand)
    hand_score: np.ndarray  # [P, 2]

    @staticmethod
    def of(rows: list[tuple[int, tuple]]) -> "People":
        """From ``read_person``'s answers: (file, (body, score, hands))."""
        P = len(rows)
        body, hand_box = np.full((P, 4), np.nan), np.full((P, 2, 4), np.nan)
        score, hand_score = np.zeros(P), np.full((P, 2), np.nan)
        for i, (_, (b, s, hands)) in enumerate(rows):
            if b is not None:
                body[i] = b
            score[i] = s
            for k, side in enumerate(("left", "right")):
                if side in hands:
                    hand_box[i, k], hand_score[i, k] = hands[side]
        return People(np.array([f for f, _ in rows], dtype=np.intp), body, score, hand_box, hand_score)


#: files read and turned into boxes at a time: memory stays that many files' worth, however many a folder holds
CHUNK = 4096


def read_people(paths: list, threshold: float, progress) -> People:
    """Every file's people, ``CHUNK`` files at a time: each chunk in one pass of Arrow's JSON
    reader and numpy (``_bulk_people``), or, when anything in it is unusual, file by file
    through ``read_person``, which names the file, person and field of the problem."""
    parts = []
    for start in range(0, len(paths), CHUNK):
        chunk = paths[start:start + CHUNK]
        datas = read_inputs(chunk, progress, start, len(paths))
        part = _bulk_people(datas, threshold)
        if part is None:
            part = People.of([(f, person) for f, (path, data) in enumerate(zip(chunk, datas))
                              for person in read_keypoints(path, threshold, data)])
        parts.append(dataclasses.replace(part, file=part.file + start))
    return People(*(np.concatenate([getattr(p, f.name) for p in parts])
                    for f in dataclasses.fields(People)))


_OBJECT_FIRST = re.compile(rb"[ \t\r\n]*\{")
_FIELDS = ("pose_keypoints_2d", "hand_left_keypoints_2d", "hand_right_keypoints_2d")


def _bulk_people(datas: list[bytes], threshold: float) -> People | None:
    """``read_person`` of every person of every file at once, or None when the careful path
    must look: the files as rows of one Arrow JSON read (only the fields read here, each a
    list of numbers), then the layouts, values and boxes checked and made in numpy."""
    import pyarrow as pa
    if not datas or not all(_OBJECT_FIRST.match(d) for d in datas):
        return None   # an empty file, or one not an object (pyarrow crashes on a top-level null)
    numbers = pa.list_(pa.float64())
    table = arrow_rows(b"\n".join(datas), pa.schema([("people", pa.list_(pa.struct([(f, numbers) for f in _FIELDS])))]))
    if table is None or table.num_rows != len(datas):
        return None
    people = table.column("people").combine_chunks()
    if people.null_count:
        return None
    persons = people.flatten()
    if persons.null_count:
        return None
    file = np.repeat(np.arange(len(datas)), np.diff(people.offsets.to_numpy()))
    lists = {}
    for name in _FIELDS:
        column = persons.field(name)
        if column.null_count or column.values.null_count:
            return None
        lengths = np.diff(column.offsets.to_numpy())
        values = column.values.to_numpy()
        if not np.isfinite(values).all() or (np.abs(values) > 1e9).any():
            return None
        lists[name] = (lengths, values, column.offsets.to_numpy()[:-1])
    pose_len = lists["pose_keypoints_2d"][0]
    if not np.isin(pose_len, (0, 3 * 18, 3 * 25)).all():
        return None
    if not all(np.isin(lists[f][0], (0, 3 * HAND_POINTS)).all() for f in _FIELDS[1:]):
        return None
    return _people_from_points(file, *(_padded(*lists[f], n) for f, n in
                                       zip(_FIELDS, (25, HAND_POINTS, HAND_POINTS))), pose_len // 3, threshold)


def _padded(lengths: np.ndarray, values: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    """Flat x, y, c lists of at most ``n`` keypoints as ``[P, n, 3]``, zeros (unseen) after each list's end."""
    out = np.zeros((len(lengths), 3 * n))
    cols = np.arange(3 * n)
    inside = cols[None] < lengths[:, None]
    out[inside] = values[(starts[:, None] + cols[None])[inside]]
    return out.reshape(-1, n, 3)


def _people_from_points(file: np.ndarray, pose: np.ndarray, left: np.ndarray, right: np.ndarray,
                        layout: np.ndarray, threshold: float) -> People:
    """``read_person``'s boxes and scores for every person at once (the same rules, in numpy)."""
    P = len(file)
    seen = pose[..., 2] > threshold                                # zero padding is never seen
    body = _extent(pose, seen)
    score = _mean(pose[..., 2], seen)
    hand_box, hand_score = np.full((P, 2, 4), np.nan), np.full((P, 2), np.nan)
    for k, points in enumerate((left, right)):
        ok = points[..., 2] > threshold
        found = ok.sum(axis=1) >= MIN_HAND_POINTS
        box = _extent(points, ok)
        pad = HAND_MARGIN * np.maximum(box[:, 2] - box[:, 0], box[:, 3] - box[:, 1])
        hand_box[found, k] = (box + pad[:, None] * np.array([-1, -1, 1, 1]))[found]
        hand_score[found, k] = _mean(points[..., 2], ok)[found]
    has_body = seen.any(axis=1)
    arms = np.flatnonzero(has_body & (layout > 0) & np.isnan(hand_score).any(axis=1))
    if len(arms):
        _hands_from_arms(pose[arms], body[arms], threshold, arms, hand_box, hand_score)
    hand_seen = ~np.isnan(hand_score)
    only_hands = ~has_body & hand_seen.any(axis=1)  # only a hand was seen: the person is where the hands are
    if only_hands.any():
        hb = hand_box[only_hands]
        body[only_hands] = np.concatenate([np.nanmin(hb[..., :2], axis=1), np.nanmax(hb[..., 2:], axis=1)], axis=1)
        score[only_hands] = np.nanmax(hand_score[only_hands], axis=1)
    score[~has_body & ~only_hands] = 0.0
    return People(file, body, score, hand_box, hand_score)


def _extent(points: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """[P, 4] x1, y1, x2, y2 of the ``ok`` points of each row (NaN where none)."""
    x, y = points[..., 0], points[..., 1]
    box = np.stack([np.where(ok, x, np.inf).min(axis=1), np.where(ok, y, np.inf).min(axis=1),
                    np.where(ok, x, -np.inf).max(axis=1), np.where(ok, y, -np.inf).max(axis=1)], axis=1)
    box[~ok.any(axis=1)] = np.nan
    return box


def _mean(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    count = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, np.where(ok, values, 0.0).sum(axis=1) / np.maximum(count, 1), np.nan)


def _hands_from_arms(pose, body, threshold, rows, hand_box, hand_score) -> None:
    """``hands_from_arms`` for the persons ``rows`` missing a hand: one call of ``perception.hands``."""
    from pipeline.perception.hands import hand_boxes
    from pipeline.perception.models import Poses
    kp = np.zeros((len(rows), 17, 3))
    for side, (wrist, elbow) in LAYOUTS[25][1].items():   # both layouts put the arms at the same indices
        kp[:, _COCO17[side][0]] = pose[:, wrist]
        kp[:, _COCO17[side][1]] = pose[:, elbow]
    for h in hand_boxes(Poses(kp, body, np.ones(len(rows))), threshold):
        k = ("left", "right").index(h.side)
        if np.isnan(hand_score[rows[h.person], k]):
            hand_box[rows[h.person], k], hand_score[rows[h.person], k] = h.box, h.score


def _read_both(files: list, args: argparse.Namespace, progress) -> tuple[People, object_sources.Objects]:
    """The keypoint files' people and the objects file, read at once: Arrow's JSON reader
    releases the GIL, so one input's parsing overlaps the other's work (18,000 frames: 72 MB
    of keypoints, 51 MB of COCO results). A problem in the objects file is named first, as
    when they were read one after the other."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(1, thread_name_prefix="import-objects") as pool:
        pending = pool.submit(object_sources.read, args)
        try:
            people = read_people(files, args.keypoint_score, progress)
        except BadInput:
            pending.result()
            raise
        return people, pending.result()


def read(args: argparse.Namespace, progress, out: Path) -> list[Imported]:
    folder = Path(args.keypoints)
    files = listed(folder, SUFFIX, "OpenPose keypoints (--write_json)")
    by_frame: dict[int, int] = {}
    for k, path in enumerate(files):
        n = frame_number(path)
        if n in by_frame:
            raise BadInput(f"{path}: file name: frame {n} is also {os.path.basename(files[by_frame[n]])}")
        by_frame[n] = k
    people, objects = _read_both(files, args, progress)
    g = geometry(args, objects.size, "--categories DATASET.json with image sizes" if objects.kind == "COCO results" else "")
    num_frames = max(max(by_frame), objects.last) + 1
    frame_of_file = np.empty(len(files), dtype=np.intp)
    frame_of_file[list(by_frame.values())] = list(by_frame)
    kept = np.flatnonzero(~np.isnan(people.body[:, 0]))
    frame = frame_of_file[people.file[kept]]
    body = people.body[kept]
    kept = kept[np.lexsort((body[:, 1], body[:, 0] + body[:, 2], frame))]   # left to right within a frame
    frame = frame_of_file[people.file[kept]]
    starts = np.searchsorted(frame, np.arange(num_frames + 1))
    person = Columns(frame, track(people.body[kept], starts), rounded(people.body[kept], 3),
                     rounded(people.score[kept], 4))
    has_hand = ~np.isnan(people.hand_score[kept])
    row, side = np.nonzero(has_hand)                                  # each person's left, then right
    hand = Columns(frame[row], person.id[row], rounded(people.hand_box[kept][row, side], 3),
                   rounded(people.hand_score[kept][row, side], 4))
    name = getattr(args, "name", None) or folder.resolve().name
    return [Imported(clip_header(name, g, num_frames, out), objects.labels, None,
                     f"OpenPose keypoints {folder} + {objects.kind} {objects.path}",
                     columns=_bulk(hand, side == 1, person, objects.columns, len(objects.labels)))]


@dataclass(frozen=True)
class Columns:
    """Entries of one kind (persons, hands) as written: frame, id, rounded box and score."""

    frame: np.ndarray
    id: np.ndarray
    box: np.ndarray
    score: np.ndarray


def _bulk(hand: Columns, right: np.ndarray, person: Columns, objects, num_labels: int):
    """The clip's entries as ``pipeline.bulk.Bulk``: what the file is written from
    (``v1_text``) and what the loader's checks run on in memory. A frame is listed when
    it has a person or an object (a hand comes with its person)."""
    from pipeline.bulk import Bulk
    ints = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    probs = objects.probs if len(objects.frame) else np.zeros((0, num_labels))
    return Bulk(np.union1d(ints(person.frame), ints(objects.frame)), ints(hand.frame), ints(hand.id), right,
                hand.box, hand.score, ints(objects.frame), ints(objects.track), objects.box, objects.score, probs,
                ints(person.frame), ints(person.id), person.box, person.score, np.full(len(hand.frame), np.nan))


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
