"""Object boxes from other detectors' files: COCO detection results, MOT Challenge tracks.

* **COCO results** (what Detectron2, MMDetection, YOLOX and ultralytics'
  ``save_json`` write): a JSON list of ``image_id``, ``category_id``,
  ``bbox`` [x, y, w, h] (pixels), ``score`` (required, in [0, 1]). ``--categories`` is the COCO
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
from typing import NamedTuple

import numpy as np

from .base import BadInput, MAX_FRAME, arrow_rows, finite, read_input, refuse_special, rounded, show
from .tracks import track

AS_IS = "as-is"
#: the most detections one file may list (a file of this many is a mistake, said in one line)
MAX_ROWS = 20_000_000


class ObjectColumns(NamedTuple):
    """The v1 objects as written, one row per object, in frame order (as listed within a
    frame): box rounded to 3 decimals, score to 4, ``probs`` a belief over the labels."""

    frame: np.ndarray     # int64
    track: np.ndarray     # int64
    box: np.ndarray       # [N, 4]
    score: np.ndarray
    probs: np.ndarray     # [N, labels]


@dataclass(frozen=True)
class Objects:
    kind: str                        # "COCO results" | "MOT tracks"
    path: Path
    labels: list[str]
    columns: ObjectColumns
    size: tuple[int, int] | None     # frame size the file says (COCO images), if any

    @property
    def last(self) -> int:
        """The last frame with a box (-1: none)."""
        return int(self.columns.frame.max(initial=-1))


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


_TRAILING_NUMBER = re.compile(r"(\d+)$")


def _frame_of_name(name: str) -> int | None:
    """The number ``Path(name).stem`` ends with (string operations: a dataset lists 18,000 images)."""
    base = name.rstrip("/").rsplit("/", 1)[-1]
    dot = base.rfind(".")
    stem = base[:dot] if 0 < dot < len(base) - 1 else base
    m = _TRAILING_NUMBER.search(stem)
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
    labels = LabelMap(args.class_map, list(names.values()))
    data = read_input(path)
    results = _bulk_results(data, frame_of_image, names)
    if results is None:
        results = _careful_results(path, data, frame_of_image, names, args.categories)
    return Objects("COCO results", path, labels.labels, _tracked_columns(*_per_box(*results, labels)), size)


#: why a result without a score is refused, not scored 1: the COCO results format requires it (in [0, 1],
#: as Detectron2, MMDetection and ultralytics write it), and a list without scores is most likely
#: ground-truth annotations, whose boxes are no detector's
_NO_SCORE = (" (COCO detection results carry each box's score in [0, 1]; ground-truth annotations are not "
             "detection results)")

#: a COCO result as ``_per_box`` reads them: (frame, box x1 y1 x2 y2, class name index, score) columns
Results = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]


def _careful_results(path: Path, data: bytes, frame_of_image: dict, names: dict, categories) -> Results:
    """The results one by one: the first problem named by its place in the list and field."""
    from pipeline.inputfile import InputFileError, decode_json
    try:
        results = decode_json(data, path)
    except InputFileError as exc:
        raise BadInput(f"{exc} (expected a COCO results list)") from None
    if not isinstance(results, list):
        raise BadInput(f"{path}: expected a list of COCO results (image_id, category_id, bbox, score)")
    if len(results) > MAX_ROWS:
        raise BadInput(f"{path}: {len(results):,} results, more than {MAX_ROWS:,}; import a clip at a time")
    class_names = list(dict.fromkeys(names.values()))
    name_index = {n: k for k, n in enumerate(class_names)}
    rows = []
    for i, r in enumerate(results):
        where = f"{path}: [{i}]"
        if not isinstance(r, dict):
            raise BadInput(f"{where}: expected an object with image_id, category_id, bbox, score")
        for key in ("image_id", "category_id", "bbox", "score"):
            if key not in r:
                raise BadInput(f"{where}: {key}: missing{_NO_SCORE if key == 'score' else ''}")
        iid = r["image_id"]
        if iid not in frame_of_image or isinstance(iid, bool):
            raise BadInput(f"{where}: image_id: {show(iid)} is not an image of {categories}")
        cid = r["category_id"]
        if cid not in names or isinstance(cid, bool):
            raise BadInput(f"{where}: category_id: {show(cid)} is not a category of {categories}")
        box = _xywh(r["bbox"], where)
        score = finite(r["score"], where, "score", 0.0, 1.0)
        rows.append((frame_of_image[iid], box, name_index[names[cid]], score))
    return (np.array([r[0] for r in rows], dtype=np.int64), np.array([r[1] for r in rows], dtype=float).reshape(-1, 4),
            np.array([r[2] for r in rows], dtype=np.intp), np.array([r[3] for r in rows], dtype=float), class_names)


def _bulk_results(data: bytes, frame_of_image: dict, names: dict) -> Results | None:
    """Every result at once through Arrow's JSON reader and numpy, or None when anything
    is unusual (a missing or null field, an unknown image or category, a bad box or
    score, text that is not UTF-8): the careful path then names it."""
    import pyarrow as pa
    if not data.lstrip().startswith(b"["):
        return None
    schema = pa.schema([("results", pa.list_(pa.struct([
        ("image_id", pa.int64()), ("category_id", pa.int64()), ("bbox", pa.list_(pa.float64())),
        ("score", pa.float64())])))])
    table = arrow_rows(b'{"results":' + data + b"}", schema)   # the list as one row's field
    if table is None or table.num_rows != 1:
        return None
    column = table.column("results").combine_chunks()
    if column.null_count:
        return None
    rows = column.flatten()
    if rows.null_count or len(rows) > MAX_ROWS or any(rows.field(f).null_count for f in ("image_id", "category_id",
                                                                                        "bbox", "score")):
        return None
    bbox = rows.field("bbox")
    if bbox.values.null_count or not (np.diff(bbox.offsets.to_numpy()) == 4).all():
        return None
    xywh = bbox.values.to_numpy().reshape(-1, 4)
    score = rows.field("score").to_numpy()
    if (not np.isfinite(xywh).all() or (np.abs(xywh) > 1e9).any() or (xywh[:, 2:] < 0).any()
            or not np.isfinite(score).all() or (score < 0).any() or (score > 1).any()):
        return None
    frame = _looked_up(rows.field("image_id").to_numpy(), frame_of_image)
    class_names = list(dict.fromkeys(names.values()))
    name_index = {n: k for k, n in enumerate(class_names)}
    cls = _looked_up(rows.field("category_id").to_numpy(), {c: name_index[n] for c, n in names.items()})
    if frame is None or cls is None:
        return None
    box = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]], axis=1)
    return frame, box, cls, score, class_names


def _looked_up(keys: np.ndarray, table: dict[int, int]) -> np.ndarray | None:
    """``table[k]`` for every key, or None when one is not in it."""
    known = np.array(sorted(table), dtype=np.int64)
    at = np.searchsorted(known, keys)
    if not len(known) or (at >= len(known)).any() or (known[np.minimum(at, len(known) - 1)] != keys).any():
        return None if len(keys) else np.zeros(0, dtype=np.int64)
    return np.array([table[k] for k in known.tolist()], dtype=np.int64)[at]


def _positions(groups: np.ndarray) -> np.ndarray:
    """Each element's place within its group (``groups`` sorted, equal values adjacent)."""
    if not len(groups):
        return np.zeros(0, dtype=np.intp)
    starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
    return np.arange(len(groups)) - np.repeat(starts, np.diff(np.r_[starts, len(groups)]))


def _first_seen_groups(*keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(group of each row, first row of each group) for rows equal in every key, groups
    numbered in the order their first row comes."""
    n = len(keys[0])
    if not n:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    order = np.lexsort(keys[::-1])                           # stable: a group's first row comes first
    new = np.ones(n, dtype=bool)
    new[1:] = np.any([k[order][1:] != k[order][:-1] for k in keys], axis=0)
    sorted_group = np.cumsum(new) - 1
    first = order[new]                                       # first row of each group (sorted order)
    rank = np.empty(len(first), dtype=np.intp)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    group = np.empty(n, dtype=np.intp)
    group[order] = rank[sorted_group]
    return group, np.sort(first)


def _per_box(frame, box, cls, score, class_names: list[str], labels: "LabelMap"):
    """One object per distinct box of a frame (boxes in the order first listed), its score
    and class belief ``LabelMap.probs`` of its per-class scores (a class listed twice for
    one box adds up), computed for all boxes at once in the same order of additions; boxes
    whose most likely class is unmapped are dropped. Returns the columns ``_tracked_columns`` reads."""
    b, first_of_box = _first_seen_groups(frame, *box.T)      # -0.0 == 0.0 here too, as in a dict
    c, first_of_class = _first_seen_groups(b, cls)           # one (box, class) per group, first-listed order
    by_class = np.argsort(c, kind="stable")                  # a class's entries in list order
    class_score = np.zeros(len(first_of_class))
    pos = _positions(c[by_class])
    for k in range(int(pos.max(initial=-1)) + 1):            # sums in list order, as ``+=`` per entry
        at = by_class[pos == k]
        class_score[c[at]] += score[at]
    by_box = np.lexsort((first_of_class, b[first_of_class]))   # each box's classes together, first listed first
    class_score, first_of_class = class_score[by_box], first_of_class[by_box]
    class_box, class_cls = b[first_of_class], cls[first_of_class]
    B, L = len(first_of_box), len(labels.labels)
    label_of = np.array([labels.index.get(n, -1) for n in class_names], dtype=np.intp)
    total, best, best_score = np.zeros(B), np.full(B, -1), np.full(B, -np.inf)
    probs = np.zeros((B, L))
    pos = _positions(class_box)
    for k in range(int(pos.max(initial=-1)) + 1):            # each box's classes in first-listed order
        at = np.flatnonzero(pos == k)
        rows, s, lab = class_box[at], class_score[at], label_of[class_cls[at]]
        total[rows] += s
        better = s > best_score[rows]                        # ``max``: the first of equal scores wins
        best[rows[better]], best_score[rows[better]] = class_cls[at][better], s[better]
        mapped = lab >= 0
        probs[rows[mapped], lab[mapped]] += s[mapped]
    keep = label_of[best] >= 0
    probs, total_all, best = probs[keep], total[keep], best[keep]
    sums = probs.sum(axis=1)
    none = sums <= 0
    probs[none, label_of[best[none]]] = 1.0
    sums[none] = 1.0
    out = rounded(probs / sums[:, None], 6)
    top = np.argmax(out, axis=1)
    out[np.arange(len(out)), top] += rounded(1.0 - np.cumsum(out, axis=1)[:, -1], 6) if len(out) else 0.0
    rows = first_of_box[keep]
    return frame[rows], box[rows], np.minimum(1.0, total_all), out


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
        return Objects("MOT tracks", path, labels.labels, _columns_of(frames, len(labels.labels)), None)
    first = max((r[0] for r in given), default=-1) + 1
    untracked = {f: [(box, found) for tid, box, found in rs if tid < 0] for f, rs in rows.items()}
    frames = _tracked(untracked, first)
    for f, rs in rows.items():
        frames.setdefault(f, [])[:0] = [_object(tid, box, *found) for tid, box, found in rs
                                        if tid >= 0 and found is not None]
    return Objects("MOT tracks", path, labels.labels, _columns_of(frames, len(labels.labels)), None)


def _columns_of(frames: dict[int, list[dict]], num_labels: int) -> ObjectColumns:
    """v1 objects by frame as columns, frames in order, each frame's objects as listed."""
    rows = [(f, o) for f in sorted(frames) for o in frames[f]]
    return ObjectColumns(np.array([f for f, _ in rows], dtype=np.int64),
                         np.array([o["track"] for _, o in rows], dtype=np.int64),
                         np.array([o["box"] for _, o in rows], dtype=float).reshape(-1, 4),
                         np.array([o["score"] for _, o in rows], dtype=float),
                         np.array([o["probs"] for _, o in rows], dtype=float).reshape(-1, num_labels))


def _object(track: int, box, score: float, probs: list[float]) -> dict:
    return {"track": int(track), "box": [round(float(v), 3) for v in box], "score": round(score, 4), "probs": probs}


def _tracked(per_frame: dict[int, list], first_id: int = 0) -> dict[int, list[dict]]:
    """Track ids for untracked boxes (frame → [(box, (score, probs) or None)]), as v1 objects by frame."""
    rows = [(f, box, found) for f in sorted(per_frame) for box, found in per_frame[f] if found is not None]
    c = _tracked_columns(np.array([r[0] for r in rows], dtype=np.int64),
                         np.array([r[1] for r in rows], dtype=float).reshape(-1, 4),
                         np.array([r[2][0] for r in rows], dtype=float),
                         [r[2][1] for r in rows], first_id)
    out: dict[int, list[dict]] = {}
    for f, tid, b, s, p in zip(c.frame.tolist(), c.track.tolist(), c.box.tolist(), c.score.tolist(),
                               c.probs.tolist()):
        out.setdefault(f, []).append({"track": tid, "box": b, "score": s, "probs": p})
    return out


def _tracked_columns(frame: np.ndarray, box: np.ndarray, score: np.ndarray, probs, first_id: int = 0) -> ObjectColumns:
    """Track ids for untracked boxes (rows in frame order, as listed within a frame), frame
    by frame through every frame between (a track survives gaps up to the tracker's age;
    ``tracks.track``); the objects as columns, box and score rounded as written."""
    if not len(frame):
        empty = np.zeros(0, dtype=np.int64)
        return ObjectColumns(empty, empty, np.zeros((0, 4)), np.zeros(0), np.zeros((0, 0)))
    order = np.argsort(frame, kind="stable")
    frame, box, score = np.asarray(frame, dtype=np.int64)[order], box[order], score[order]
    probs = np.asarray(probs, dtype=float).reshape(len(order), -1)[order]
    first = int(frame[0])
    starts = np.searchsorted(frame, np.arange(first, int(frame[-1]) + 2))
    ids = (track(box, starts) + first_id).astype(np.int64)
    return ObjectColumns(frame, ids, rounded(box, 3), rounded(score, 4), probs)
