"""Something-Else hand and object boxes + Real2Sim contact phases → clip folders.

The Something-Else annotations (Materzynska et al., CVPR 2020) give, per
frame ``VIDEO/NNNN.jpg``, boxes drawn by people: ``category`` "hand" or the
object's class, ``gt_annotation`` "object hand" / "object 0" / "object 1".
The Real2Sim phase table gives each video's approach, action and leave spans
(1-based frame numbers, "first-last", "-" for none). A hand touches the
object in the action phase and not in approach or leave, so each video
becomes a clip folder with ``detections.json`` (collabviz.detections v1) and
``contact.json`` (collabviz.contact v1: the action span in contact, every
phase frame in which the hand was drawn as annotated).

Decisions the data leaves open:

* The videos are not included, only boxes, so a clip's frame size is the
  extent its boxes reach (Something-Something v2 frames are 240 px high and
  of varying width). This is how the baseline in ``../shared/README.md``
  was measured (recall 0.994, specificity 0.243 on the 32 given videos).
* The hand's side is not annotated: the first hand of a frame is person 0's
  right hand, a second one (never in the given data) the left.
* An annotator sometimes reuses an object id for two boxes in one frame
  (video 10207): both are kept, the extra one as its own track (id + 100),
  and each track takes the box nearest its previous box, so nothing drawn
  is lost and a box does not change identity when a duplicate appears.
"""

from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

from pipeline.boxes import centre_distance_at
from pipeline.detections import MAX_SIDE

from .base import BadInput, Imported, Importer, read_input, show
from .output import write_imported

FPS = 12.0
#: the largest frame number a name may carry (the v1 loader's limits hold the rest)
MAX_FRAME = 1_000_000
SIDES = ("right", "left")
#: track ids of the k-th box sharing an object id in one frame: id + k * DUPLICATE_STRIDE
DUPLICATE_STRIDE = 100


#: bad input: one line naming file, video/frame and field (the name older callers know)
ImportError_ = BadInput


@dataclass(frozen=True)
class Phases:
    approach: tuple[int, int] | None
    action: tuple[int, int] | None
    leave: tuple[int, int] | None

    def contains(self, frame: int) -> bool:
        """Whether ``frame`` lies in a phase (spans are never expanded: a CSV may say 3-999999999)."""
        return any(span and span[0] <= frame <= span[1] for span in (self.approach, self.action, self.leave))


def _span(text: str, where: str) -> tuple[int, int] | None:
    text = text.strip()
    if text == "-":
        return None
    m = re.fullmatch(r"(\d{1,9})-(\d{1,9})", text)  # a frame number, not 5,000 digits
    if not m or int(m[1]) < 1 or int(m[2]) < int(m[1]):
        raise ImportError_(f"{where}: expected 'first-last' (1-based) or '-', got {text!r}")
    return int(m[1]) - 1, int(m[2]) - 1  # 0-based frame indices, inclusive


def _read_text(path: Path, what: str) -> str:
    try:
        return read_input(Path(path)).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ImportError_(f"{path}: not UTF-8 text (byte {exc.start}): expected {what}") from None


def read_phases(path: Path) -> dict[str, Phases]:
    text = _read_text(path, "a CSV file")
    try:
        rows = list(csv.DictReader(text.splitlines()))
    except csv.Error as exc:
        raise ImportError_(f"{path}: not a CSV file: {exc}") from None
    need = {"video_id", "approach", "action", "leave"}
    if not rows or not need <= set(rows[0]):
        raise ImportError_(f"{path}: expected a CSV with columns {', '.join(sorted(need))}")
    out = {}
    for i, row in enumerate(rows, start=2):
        vid = (row["video_id"] or "").strip()
        if vid in out:
            raise ImportError_(f"{path}: line {i}: video_id: {vid!r} is listed twice")
        out[vid] = Phases(*(_span(row[k] or "", f"{path}: line {i}: {k}")
                            for k in ("approach", "action", "leave")))
    return out


def _frame_index(name: str, where: str) -> tuple[str, int]:
    m = re.fullmatch(r"(.+)/(\d{1,9})\.jpg", str(name))
    if not m:
        raise ImportError_(f"{where}: name: expected 'VIDEO/NNNN.jpg' (frames 1 to {MAX_FRAME}), got {show(name)}")
    if not 1 <= int(m[2]) <= MAX_FRAME:
        raise ImportError_(f"{where}: name: frame numbers run from 1 to {MAX_FRAME}, got {show(name)}")
    return m[1], int(m[2]) - 1





def _box(label, where: str) -> list[float]:
    try:
        b = label["box2d"]
        x1, x2, y1, y2 = (float(b[k]) for k in ("x1", "x2", "y1", "y2"))
    except (KeyError, TypeError, ValueError):
        raise ImportError_(f"{where}: box2d: expected numbers x1, x2, y1, y2") from None
    if not all(math.isfinite(v) and abs(v) <= MAX_SIDE for v in (x1, x2, y1, y2)):
        raise ImportError_(f"{where}: box2d: coordinates must be finite and within ±{MAX_SIDE} px")
    return [min(x1, x2), min(y1, y2), max(x1, x2), max(y1, y2)]


def convert_video(video: str, frames: list, phases: Phases, source: str) -> Imported:
    """One video's frames → its clip (v1 frames, and the contact truth as ``contact.json``)."""
    per_frame: dict[int, dict] = {}
    labels: list[str] = []
    extent = [1.0, 1.0]
    for n, frame in enumerate(frames):
        where = f"{source}: video {video}: frame entry {n}"
        if not isinstance(frame, dict) or not isinstance(frame.get("labels"), list):
            raise ImportError_(f"{where}: expected an object with a 'labels' list")
        vid, index = _frame_index(frame.get("name"), where)
        if vid != video:
            raise ImportError_(f"{where}: name: {frame.get('name')!r} belongs to video {vid}")
        where = f"{source}: video {video}: frame {index + 1}"
        if index in per_frame:
            raise ImportError_(f"{where}: name: frame listed twice")
        hands, objects = [], []
        for i, label in enumerate(frame["labels"]):
            lwhere = f"{where}: labels[{i}]"
            box = _box(label, lwhere)
            extent = [max(extent[0], box[2]), max(extent[1], box[3])]
            category = str(label.get("category", "")).strip()
            if not category.isprintable():
                raise ImportError_(f"{lwhere}: category: expected a printable class name, got {show(category)}")
            if category == "hand":
                if len(hands) == len(SIDES):
                    raise ImportError_(f"{lwhere}: more than {len(SIDES)} hands in one frame")
                hands.append({"person": 0, "side": SIDES[len(hands)], "box": box, "score": 1.0})
                continue
            m = re.fullmatch(r"object (\d+)", str(label.get("gt_annotation", "")))
            if not m or not category:
                raise ImportError_(f"{lwhere}: gt_annotation/category: expected 'object N' "
                                   f"with a class, got {label.get('gt_annotation')!r}/{category!r}")
            if category not in labels:
                labels.append(category)
            objects.append((int(m[1]), box, category))
        per_frame[index] = {"hands": hands, "objects": objects}
    last: dict[int, list[float]] = {}  # each track's latest box, to keep duplicates' identities
    for index in sorted(per_frame):
        per_frame[index]["objects"] = _tracks(per_frame[index]["objects"], last)
    num_frames = max(per_frame) + 1 if per_frame else 1   # bounded by the annotations present
    out_frames = []
    for index in sorted(per_frame):
        entry = per_frame[index]
        objects = [{"track": o["track"], "box": [round(v, 3) for v in o["box"]], "score": 1.0,
                    "probs": [1.0 if lab == o["category"] else 0.0 for lab in labels]}
                   for o in entry["objects"]]
        hands = [{**h, "box": [round(v, 3) for v in h["box"]]} for h in entry["hands"]]
        out_frames.append({"index": index, "hands": hands, "objects": objects})
    clip = {"name": video, "fps": FPS, "width": math.ceil(extent[0]), "height": math.ceil(extent[1]),
            "num_frames": num_frames}
    contact = contact_truth(video, per_frame, phases)
    return Imported(clip, labels, out_frames, SOURCE,
                    extra={"contact.json": json.dumps(contact, indent=1) + "\n"})


SOURCE = "Something-Else annotations (Materzynska et al., CVPR 2020) via Real2Sim"


def _tracks(objects: list[tuple[int, list[float], str]], last: dict[int, list[float]]) -> list[dict]:
    """Track ids for one frame's boxes. An id drawn k times gets tracks id,
    id + 100, id + 200, ...: each track takes the unassigned box nearest its
    previous box (the leftmost when it has none), so a box keeps its track
    when a duplicate appears beside it."""
    by_id: dict[int, list[tuple[list[float], str]]] = {}
    for oid, box, category in objects:
        by_id.setdefault(oid, []).append((box, category))
    out = []
    for oid in sorted(by_id):
        boxes = sorted(by_id[oid], key=lambda bc: bc[0][0])
        for k in range(len(boxes)):
            track = oid + k * DUPLICATE_STRIDE
            prev = last.get(track)
            pick = 0 if prev is None else min(range(len(boxes)), key=lambda i: centre_distance_at(boxes[i][0], prev))
            box, category = boxes.pop(pick)
            last[track] = box
            out.append({"track": track, "box": box, "score": 1.0, "category": category})
    return out


def contact_truth(video: str, per_frame: dict[int, dict], phases: Phases) -> dict:
    """The action phase is contact; approach and leave are not. Only phase frames in
    which the hand was drawn are annotated (elsewhere nothing is known)."""
    hands = {}
    last = max(per_frame, default=0)
    for s, side in enumerate(SIDES):
        seen = sorted(i for i, e in per_frame.items() if len(e["hands"]) > s and phases.contains(i))
        if not seen:
            continue
        token = f"{side[0].upper()}H_P1"
        contact = []
        if phases.action:
            start, end = phases.action
            inside = [i for i in seen if start <= i <= end]
            if inside:
                contact.append({"start": start, "end": min(end, last)})
        hands[token] = {"annotated": to_spans(seen), "contact": contact}
    return {"format": "collabviz.contact", "version": 1, "clip": video, "hands": hands,
            "phases": {k: (None if v is None else list(v))
                       for k, v in (("approach", phases.approach), ("action", phases.action),
                                    ("leave", phases.leave))}}


def to_spans(frames: list[int]) -> list[list[int]]:
    spans: list[list[int]] = []
    for f in frames:
        if spans and f == spans[-1][1] + 1:
            spans[-1][1] = f
        else:
            spans.append([f, f])
    return spans


def read(annots: Path, phases_csv: Path) -> list[Imported]:
    """Every video in both files, converted (nothing is written before all are)."""
    phases = read_phases(phases_csv)
    text = _read_text(annots, "the Something-Else annotations JSON")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ImportError_(f"{annots}: not JSON: {exc.msg} at line {exc.lineno}") from None
    except RecursionError:
        raise ImportError_(f"{annots}: not JSON this importer reads: nested too deeply") from None
    if not isinstance(doc, dict):
        raise ImportError_(f"{annots}: expected an object mapping video ids to frame lists")
    videos = [v for v in doc if v in phases]
    if not videos:
        raise ImportError_(f"{annots}: no video also listed in {phases_csv}")
    clips = []
    for v in videos:
        if not isinstance(doc[v], list):
            raise ImportError_(f"{annots}: video {v}: expected a list of frames")
        clips.append(convert_video(v, doc[v], phases[v], str(annots)))
    return clips


def import_something_else(annots: Path, phases_csv: Path, out: Path) -> dict[str, Path]:
    """Write ``out/FOLDER/{detections,contact}.json`` for every video in both files (FOLDER:
    the video id, or ``output.folder_name`` of it); returns video id → folder. All or nothing."""
    return write_imported(read(Path(annots), Path(phases_csv)), Path(out), f"import {IMPORTER.name}", one_clip=False)


def _add_arguments(p) -> None:
    p.add_argument("annots", metavar="ANNOTS", help="Something-Else annotations JSON")
    p.add_argument("phases", metavar="PHASES", help="phase CSV (video_id, approach, action, leave)")


IMPORTER = Importer(
    "something-else", "Something-Else boxes + Real2Sim contact phases → one clip folder per video "
    "(detections.json, contact.json)",
    _add_arguments, lambda args, progress, out: read(Path(args.annots), Path(args.phases)),
    one_clip=False, description=__doc__.split("\n\n")[0])
