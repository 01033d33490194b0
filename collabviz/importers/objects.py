"""Object boxes from other detectors' files: COCO detection results, MOT Challenge tracks.

* **COCO results** (what Detectron2, MMDetection, YOLOX and ultralytics'
  ``save_json`` write): a JSON list of ``image_id``, ``category_id``,
  ``bbox`` [x, y, w, h] (pixels), ``score``. ``--categories`` is the COCO
  dataset file the detector ran on: ``images[]`` (``id``, ``file_name``,
  ``width``, ``height``) puts each image at a frame (the number its file
  name ends with, or with ``--frame-of order`` its place in ``images``), and
  ``categories[]`` (``id``, ``name``) names the classes. A box listed once
  per class (detectors that keep every class above a threshold) is one
  object whose class belief is those scores, normalised.
* **MOT Challenge** text (``frame, id, bb_left, bb_top, bb_width, bb_height,
  conf, class, ...``; frames from 1): ``--classes`` names the classes (one
  per line, class k on line k), or ``--label`` gives one label to all.

Class names go through the class map as ``collabviz detect``'s do (default
the shipped COCO kitchen map; ``--class-map as-is`` keeps the detector's own
names): an object whose most likely class is unmapped is dropped. Boxes
without a track id are tracked (``tracks.NearestTracker``: the nearest box, by an
optimal assignment per frame).
"""

from __future__ import annotations

import argparse
import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .base import BadInput, MAX_FRAME, finite, refuse_special, show
from .tracks import NearestTracker

AS_IS = "as-is"
#: the most detections one file may list (a file of this many is a mistake, said in one line)
MAX_ROWS = 20_000_000


@dataclass(frozen=True)
class Objects:
    kind: str                        # "COCO results" | "MOT tracks"
    path: Path
    labels: list[str]
    frames: dict[int, list[dict]]    # frame → v1 objects
    last: int                        # the last frame with a box (-1: none)
    size: tuple[int, int] | None     # frame size the file says (COCO images), if any


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--objects", metavar="RESULTS", required=True,
                   help="COCO detection results (.json) or MOT Challenge tracks (.txt)")
    p.add_argument("--categories", metavar="DATASET.json",
                   help="COCO results: the dataset file (images, categories) the detector ran on")
    p.add_argument("--frame-of", choices=("number", "order"), default="number",
                   help="COCO results: an image's frame is the number its file name ends with (default), "
                        "or its place in the dataset's images list")
    p.add_argument("--classes", metavar="NAMES.txt", help="MOT tracks: class names, one per line (class 1 first)")
    p.add_argument("--label", help="MOT tracks: one label for every box (instead of --classes)")
    p.add_argument("--class-map", metavar="MAP.toml",
                   help="model class = label table (default: the shipped COCO kitchen map, as `collabviz "
                        f"detect`); '{AS_IS}': the detector's class names are the labels")


def read(args: argparse.Namespace) -> Objects:
    path = Path(args.objects)
    head = _head(path)
    if head.lstrip().startswith(b"["):
        return read_coco(path, args)
    return read_mot(path, args)


def _head(path: Path) -> bytes:
    refuse_special(path)
    try:
        with open(path, "rb") as f:
            return f.read(64)
    except OSError as exc:
        raise BadInput(f"{path}: cannot read: {exc.strerror or exc}") from None


class LabelMap:
    """Detector class names → the clip's labels, as ``collabviz detect`` maps them."""

    def __init__(self, option: str | None, names: list[str]):
        if option == AS_IS:
            self.map = {n: n for n in names}
        else:
            from pipeline.perception.detect import InputError, load_class_map
            try:
                self.map = load_class_map(option)
            except (InputError, OSError) as exc:
                raise BadInput(f"--class-map {exc}") from None
        self.labels = list(dict.fromkeys(self.map.values()))
        self.index = {name: self.labels.index(label) for name, label in self.map.items()}

    def probs(self, scores: dict[str, float]) -> tuple[float, list[float]] | None:
        """(score, belief over labels) from per-class scores of one box; None when its most likely
        class is not mapped (the box is not an object of the pipeline)."""
        best = max(scores, key=scores.get)
        if best not in self.index:
            return None
        p = np.zeros(len(self.labels))
        for name, s in scores.items():
            if name in self.index:
                p[self.index[name]] += s
        total = p.sum()
        if total <= 0:
            p[self.index[best]] = 1.0
            total = 1.0
        p = p / total
        out = [round(float(v), 6) for v in p]
        out[int(np.argmax(out))] += round(1.0 - sum(out), 6)
        return min(1.0, float(sum(scores.values()))), out


def _json(path: Path, what: str):
    from pipeline.inputfile import InputFileError, read_json
    try:
        return read_json(path)
    except InputFileError as exc:
        raise BadInput(f"{exc} (expected {what})") from None


def _int(value, where: str, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadInput(f"{where}: {field}: expected an integer, got {show(value)}")
    return value


def _frame_of_name(name: str) -> int | None:
    m = re.search(r"(\d+)$", Path(name).stem)
    return int(m[1]) if m else None


def read_categories(path: Path, frame_of: str):
    """(image id → frame, category id → name, frame size or None) from a COCO dataset file."""
    doc = _json(path, "a COCO dataset file with images and categories")
    if not isinstance(doc, dict):
        raise BadInput(f"{path}: expected a COCO dataset object with images and categories")
    for key in ("images", "categories"):
        if not isinstance(doc.get(key), list):
            raise BadInput(f"{path}: {key}: missing (expected a list)")
    names: dict[int, str] = {}
    for i, c in enumerate(doc["categories"]):
        where = f"{path}: categories[{i}]"
        if not isinstance(c, dict):
            raise BadInput(f"{where}: expected an object with id and name")
        cid = _int(c.get("id"), where, "id")
        name = c.get("name")
        if not isinstance(name, str) or not name.strip() or not name.isprintable():
            raise BadInput(f"{where}: name: expected a printable class name, got {show(name)}")
        if cid in names:
            raise BadInput(f"{where}: id: category {cid} is listed twice")
        names[cid] = name
    frames: dict[int, int] = {}
    sizes = set()
    for i, im in enumerate(doc["images"]):
        where = f"{path}: images[{i}]"
        if not isinstance(im, dict):
            raise BadInput(f"{where}: expected an object with id, file_name, width, height")
        iid = _int(im.get("id"), where, "id")
        if iid in frames:
            raise BadInput(f"{where}: id: image {iid} is listed twice")
        if frame_of == "order":
            frames[iid] = i
        else:
            name = im.get("file_name")
            if not isinstance(name, str):
                raise BadInput(f"{where}: file_name: expected a string, got {show(name)}")
            n = _frame_of_name(name)
            if n is None or n > MAX_FRAME:
                raise BadInput(f"{where}: file_name: {show(name)} does not end with a frame number "
                               f"(up to {MAX_FRAME:,}); --frame-of order takes the images' order instead")
            frames[iid] = n
        if "width" in im or "height" in im:
            sizes.add((_int(im.get("width"), where, "width"), _int(im.get("height"), where, "height")))
    if len(set(frames.values())) < len(frames):
        raise BadInput(f"{path}: images: two images end with the same frame number; "
                       f"--frame-of order takes the images' order instead")
    if len(sizes) > 1:
        raise BadInput(f"{path}: images: frames of different sizes {sorted(sizes)[:2]}: not one clip")
    size = sizes.pop() if sizes else None
    if size is not None and not all(0 < v <= 1_000_000 for v in size):
        raise BadInput(f"{path}: images: width/height: expected positive sizes, got {size}")
    return frames, names, size


def read_coco(path: Path, args: argparse.Namespace) -> Objects:
    if not args.categories:
        raise BadInput(f"{path}: COCO results name images and categories by id: give --categories DATASET.json")
    frame_of_image, names, size = read_categories(Path(args.categories), args.frame_of)
    results = _json(path, "a COCO results list")
    if not isinstance(results, list):
        raise BadInput(f"{path}: expected a list of COCO results (image_id, category_id, bbox, score)")
    if len(results) > MAX_ROWS:
        raise BadInput(f"{path}: {len(results):,} results, more than {MAX_ROWS:,}; import a clip at a time")
    labels = LabelMap(args.class_map, list(names.values()))
    boxes: dict[int, dict[tuple, dict[str, float]]] = {}   # frame → box → class → score
    for i, r in enumerate(results):
        where = f"{path}: [{i}]"
        if not isinstance(r, dict):
            raise BadInput(f"{where}: expected an object with image_id, category_id, bbox, score")
        for key in ("image_id", "category_id", "bbox"):
            if key not in r:
                raise BadInput(f"{where}: {key}: missing")
        iid = r["image_id"]
        if iid not in frame_of_image or isinstance(iid, bool):
            raise BadInput(f"{where}: image_id: {show(iid)} is not an image of {args.categories}")
        cid = r["category_id"]
        if cid not in names or isinstance(cid, bool):
            raise BadInput(f"{where}: category_id: {show(cid)} is not a category of {args.categories}")
        box = _xywh(r["bbox"], where)
        score = finite(r.get("score", 1.0), where, "score", 0.0, 1e6)
        per_class = boxes.setdefault(frame_of_image[iid], {}).setdefault(box, {})
        per_class[names[cid]] = per_class.get(names[cid], 0.0) + score
    frames = _tracked({f: [(b, labels.probs(s)) for b, s in by_box.items()] for f, by_box in boxes.items()})
    return Objects("COCO results", path, labels.labels, frames, max(frames, default=-1), size)


def _xywh(bbox, where: str) -> tuple[float, float, float, float]:
    if not isinstance(bbox, list) or len(bbox) != 4:
        raise BadInput(f"{where}: bbox: expected [x, y, width, height], got {show(bbox)}")
    x, y, w, h = (finite(v, where, "bbox") for v in bbox)
    if w < 0 or h < 0:
        raise BadInput(f"{where}: bbox: width and height must not be negative, got {show(bbox)}")
    return x, y, x + w, y + h


def read_mot(path: Path, args: argparse.Namespace) -> Objects:
    if bool(args.classes) == bool(args.label):
        raise BadInput(f"{path}: MOT tracks carry class numbers only: give --classes NAMES.txt or --label NAME")
    if args.classes:
        from pipeline.inputfile import InputFileError, read_text
        try:
            class_names = [line.strip() for line in read_text(args.classes).splitlines() if line.strip()]
        except InputFileError as exc:
            raise BadInput(str(exc)) from None
        if not class_names:
            raise BadInput(f"{args.classes}: no class names in this file")
    else:
        class_names = [args.label]
    labels = LabelMap(args.class_map, class_names)
    from pipeline.inputfile import InputFileError, read_text
    try:
        text = read_text(path)
    except InputFileError as exc:
        raise BadInput(f"{exc} (expected MOT Challenge text, or COCO results JSON)") from None
    rows: dict[int, list] = {}
    for n, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or not "".join(row).strip():
            continue
        where = f"{path}: line {n}"
        if n > MAX_ROWS:
            raise BadInput(f"{where}: more than {MAX_ROWS:,} lines; import a clip at a time")
        if len(row) < 7:
            raise BadInput(f"{where}: expected frame, id, bb_left, bb_top, bb_width, bb_height, conf[, class, ...], "
                           f"got {len(row)} fields")
        values = []
        for k, cell in enumerate(row[:8]):
            try:
                values.append(float(cell))
            except ValueError:
                field = ("frame", "id", "bb_left", "bb_top", "bb_width", "bb_height", "conf", "class")[k]
                raise BadInput(f"{where}: {field}: expected a number, got {show(cell.strip())}") from None
        frame, tid, x, y, w, h, conf = values[:7]
        if not frame.is_integer() or not 1 <= frame <= MAX_FRAME:
            raise BadInput(f"{where}: frame: expected a frame number from 1 to {MAX_FRAME:,}, got {show(row[0].strip())}")
        if not tid.is_integer():
            raise BadInput(f"{where}: id: expected an integer track id (-1: none), got {show(row[1].strip())}")
        box = tuple(finite(v, where, "bb_left/bb_top/bb_width/bb_height") for v in (x, y, x + w, y + h))
        if w < 0 or h < 0:
            raise BadInput(f"{where}: bb_width/bb_height: must not be negative")
        if not math.isfinite(conf):
            raise BadInput(f"{where}: conf: expected a finite number")
        if args.label:
            name = args.label
        else:
            cls = values[7] if len(values) > 7 else -1.0
            if not cls.is_integer() or not 1 <= cls <= len(class_names):
                raise BadInput(f"{where}: class: {show(row[7].strip() if len(row) > 7 else None)} is not a "
                               f"class of {args.classes} (1 to {len(class_names)})")
            name = class_names[int(cls) - 1]
        score = conf if 0.0 <= conf <= 1.0 else 1.0   # MOT ground truth's 1 and detections' -1: no score
        rows.setdefault(int(frame) - 1, []).append((int(tid), box, labels.probs({name: score})))
    return _mot_objects(path, labels, rows)


def _mot_objects(path: Path, labels: LabelMap, rows: dict[int, list]) -> Objects:
    given = [r for rs in rows.values() for r in rs if r[0] >= 0]
    if len(given) == sum(len(rs) for rs in rows.values()):   # every box tracked already
        frames: dict[int, list[dict]] = {}
        for f in sorted(rows):
            seen = set()
            for tid, box, found in rows[f]:
                if tid in seen:
                    raise BadInput(f"{path}: frame {f + 1}: id: track {tid} appears twice in one frame")
                seen.add(tid)
                if found is not None:
                    frames.setdefault(f, []).append(_object(tid, box, *found))
        return Objects("MOT tracks", path, labels.labels, frames, max(frames, default=-1), None)
    first = max((r[0] for r in given), default=-1) + 1
    untracked = {f: [(box, found) for tid, box, found in rs if tid < 0] for f, rs in rows.items()}
    frames = _tracked(untracked, first)
    for f, rs in rows.items():
        frames.setdefault(f, [])[:0] = [_object(tid, box, *found) for tid, box, found in rs
                                        if tid >= 0 and found is not None]
    frames = {f: objs for f, objs in frames.items() if objs}
    return Objects("MOT tracks", path, labels.labels, frames, max(frames, default=-1), None)


def _object(track: int, box, score: float, probs: list[float]) -> dict:
    return {"track": int(track), "box": [round(float(v), 3) for v in box], "score": round(score, 4), "probs": probs}


def _tracked(per_frame: dict[int, list], first_id: int = 0) -> dict[int, list[dict]]:
    """Track ids for untracked boxes (frame → [(box, (score, probs) or None)]), frame by frame
    through every frame between (a track survives gaps up to the tracker's age)."""
    tracker = NearestTracker()
    out: dict[int, list[dict]] = {}
    for f in range(min(per_frame, default=0), max(per_frame, default=-1) + 1):
        kept = [(box, found) for box, found in per_frame.get(f, []) if found is not None]
        ids = tracker.update(np.array([b for b, _ in kept]).reshape(-1, 4))
        if kept:
            out[f] = [_object(first_id + tid, box, *found) for tid, (box, found) in zip(ids, kept)]
    return out
