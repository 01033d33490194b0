"""EPIC-KITCHENS-100 hand-object detections (100DOH, Shan et al. CVPR 2020) → one clip.

As published (github.com/epic-kitchens/epic-kitchens-100-hand-object-bboxes):
one pickle per video holding a list of serialised protobuf ``Detections``
messages, one per frame (``types.proto``: ``video_id``, ``frame_number``,
``hands[]`` with ``bbox``, ``score``, ``state``, ``object_offset``, ``side``;
``objects[]`` with ``bbox``, ``score``). Boxes are fractions of the frame
(the library scales them by the image size to draw), frame numbers count
from 1 (``frame_0000000001.jpg``).

* The pickle is read by ``SafeUnpickler``: it builds lists and bytes and
  nothing else. A pickle naming any function (``os.system``, a class to
  construct) is refused before it is called: a file from a stranger does
  not run code.
* Egocentric video: every hand is the camera wearer's (person 0), on the side
  the detector says; of two hands of one side in a frame the likelier stays.
* The contact state is kept on the hand as ``contact``: ``N`` no contact,
  ``S`` self, ``O`` other person, ``P`` portable object, ``F`` stationary
  (fixed) object (the published letters). ``object_offset`` is not read.
* Objects are class-agnostic: ``--labels`` names them (one label for all, or
  a JSON map of track id → label with ``"*"`` for the rest); they are
  tracked (``tracks.NearestTracker``). Boxes below ``--hand-score`` /
  ``--object-score`` are dropped (the files keep hands from 0.1 and objects
  from 0.01, so that users choose).
"""

from __future__ import annotations

import argparse
import io
import pickle
from pathlib import Path

import numpy as np

from pipeline.types import CONTACT_STATES

from .base import (BadInput, Imported, Importer, MAX_FRAME, add_clip_arguments, clip_header, geometry, read_input, show,
                   unit_interval)
from .tracks import NearestTracker

#: HandDetection.HandState by value (NO_CONTACT = 0 .. STATIONARY_OBJECT = 4), as the published
#: letters: the v1 format's own ``hands[].contact`` states, in the same order
STATES = CONTACT_STATES
SIDES = ("left", "right")            # HandDetection.HandSide: LEFT = 0, RIGHT = 1
#: the largest file read (the published ones are a few MB per video)
MAX_BYTES = 1 << 30


class SafeUnpickler(pickle.Unpickler):
    """Unpickles lists, bytes, strings and numbers only.

    ``find_class`` is the one way a pickle reaches code (``GLOBAL`` /
    ``STACK_GLOBAL``, then ``REDUCE`` calls it); the only global allowed is
    ``_codecs.encode``, which protocol 2 pickles use to spell ``bytes``.
    """

    ALLOWED = {("_codecs", "encode")}

    def find_class(self, module: str, name: str):
        if (module, name) in self.ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"it names {module}.{name} (code to run), which EPIC-KITCHENS "
                                     f"hand-object detections never do; refused, nothing was run")

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("it refers to persistent objects, which EPIC-KITCHENS detections never do")


def load_frames(path: Path) -> list[bytes]:
    """The pickle's list of serialised ``Detections`` messages, read without running anything."""
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise BadInput(f"{path}: {size:,} bytes, more than {MAX_BYTES:,}: not one video's detections")
    except OSError as exc:
        raise BadInput(f"{path}: cannot read: {exc.strerror or exc}") from None
    data = read_input(path)
    try:
        frames = SafeUnpickler(io.BytesIO(data)).load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, IndexError, KeyError,
            AttributeError, MemoryError, RecursionError, UnicodeDecodeError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BadInput(f"{path}: not an EPIC-KITCHENS hand-object detections pickle: {text}") from None
    if not isinstance(frames, list) or not all(isinstance(f, bytes) for f in frames):
        raise BadInput(f"{path}: expected a pickled list of serialised Detections (bytes), "
                       f"got {type(frames).__name__}")
    if not frames:
        raise BadInput(f"{path}: the list of frames is empty")
    return frames


_MESSAGE = None


def detections_message():
    """The ``Detections`` protobuf class, built from ``types.proto``'s fields (the
    enums read as their integer values)."""
    global _MESSAGE
    if _MESSAGE is None:
        try:
            from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
        except ImportError:
            raise BadInput("epic-hoa needs the protobuf package: pip install 'collabviz[epic]'") from None
        F = descriptor_pb2.FieldDescriptorProto
        fdp = descriptor_pb2.FileDescriptorProto(name="collabviz/epic_hoa_types.proto", package="model.detections",
                                                 syntax="proto3")

        def message(name, *fields):
            m = fdp.message_type.add(name=name)
            for field_name, number, kind, type_name, repeated in fields:
                m.field.add(name=field_name, number=number, type=kind,
                            label=F.LABEL_REPEATED if repeated else F.LABEL_OPTIONAL,
                            **({"type_name": f".model.detections.{type_name}"} if type_name else {}))
        message("FloatVector", ("x", 1, F.TYPE_FLOAT, None, False), ("y", 2, F.TYPE_FLOAT, None, False))
        message("BBox", *((n, i, F.TYPE_FLOAT, None, False) for i, n in
                          enumerate(("left", "top", "right", "bottom"), start=1)))
        message("HandDetection", ("bbox", 1, F.TYPE_MESSAGE, "BBox", False), ("score", 2, F.TYPE_FLOAT, None, False),
                ("state", 3, F.TYPE_INT32, None, False), ("object_offset", 4, F.TYPE_MESSAGE, "FloatVector", False),
                ("side", 5, F.TYPE_INT32, None, False))
        message("ObjectDetection", ("bbox", 1, F.TYPE_MESSAGE, "BBox", False), ("score", 2, F.TYPE_FLOAT, None, False))
        message("Detections", ("video_id", 1, F.TYPE_STRING, None, False), ("frame_number", 2, F.TYPE_INT32, None, False),
                ("hands", 3, F.TYPE_MESSAGE, "HandDetection", True),
                ("objects", 4, F.TYPE_MESSAGE, "ObjectDetection", True))
        pool = descriptor_pool.DescriptorPool()
        pool.Add(fdp)
        _MESSAGE = message_factory.GetMessageClass(pool.FindMessageTypeByName("model.detections.Detections"))
    return _MESSAGE


def _box(b, where: str, w: int, h: int) -> list[float]:
    values = (b.left, b.top, b.right, b.bottom)
    if not all(np.isfinite(v) and -1.0 <= v <= 2.0 for v in values):
        raise BadInput(f"{where}: bbox: expected fractions of the frame (0 to 1), got {[round(v, 4) for v in values]}")
    x1, x2 = sorted((b.left * w, b.right * w))
    y1, y2 = sorted((b.top * h, b.bottom * h))
    return [round(x1, 3), round(y1, 3), round(x2, 3), round(y2, 3)]


def _score(value: float, where: str, field: str) -> float:
    if not np.isfinite(value) or value < 0:
        raise BadInput(f"{where}: {field}: expected a non-negative number, got {value!r}")
    return round(float(value), 4)


def read_labels(option: str) -> tuple[list[str], dict[int, str], str | None]:
    """(labels, track → label, label of the rest) from ``--labels``: a name, or a JSON map file."""
    if not option.lower().endswith(".json"):
        if not option.strip() or not option.isprintable():
            raise BadInput(f"--labels: expected a label or a JSON map file, got {show(option)}")
        return [option], {}, option
    from pipeline.inputfile import InputFileError, read_json
    try:
        doc = read_json(option)
    except InputFileError as exc:
        raise BadInput(str(exc)) from None
    if not isinstance(doc, dict) or not doc:
        raise BadInput(f"{option}: expected an object of track id → label (\"*\": every other track)")
    by_track, rest = {}, None
    for key, label in doc.items():
        if not isinstance(label, str) or not label.strip() or not label.isprintable():
            raise BadInput(f"{option}: {show(key)}: expected a printable label, got {show(label)}")
        if key == "*":
            rest = label
        elif key.isdigit():
            by_track[int(key)] = label
        else:
            raise BadInput(f"{option}: {show(key)}: expected a track id (an integer) or \"*\"")
    return list(dict.fromkeys([*by_track.values(), *([rest] if rest else [])])), by_track, rest


def read(args: argparse.Namespace, progress, out: Path) -> list[Imported]:
    path = Path(args.detections)
    raw = load_frames(path)
    labels, by_track, rest = read_labels(args.labels)
    g = geometry(args)
    message = detections_message()
    from google.protobuf.message import DecodeError
    per_frame: dict[int, tuple[list, list]] = {}
    video = None
    for i, blob in enumerate(raw):
        where = f"{path}: frames[{i}]"
        msg = message()
        try:
            msg.ParseFromString(blob)
        except DecodeError as exc:
            raise BadInput(f"{where}: not a serialised Detections message ({exc})") from None
        if video is None:
            video = msg.video_id
        elif msg.video_id != video:
            raise BadInput(f"{where}: video_id: {show(msg.video_id)}, but frames[0] is of {show(video)}: one video per file")
        if not 1 <= msg.frame_number <= MAX_FRAME:
            raise BadInput(f"{where}: frame_number: expected 1 to {MAX_FRAME:,} (frames count from 1), got {msg.frame_number}")
        index = msg.frame_number - 1
        where = f"{path}: frame {msg.frame_number}"
        if index in per_frame:
            raise BadInput(f"{where}: frame_number: listed twice")
        hands: dict[str, dict] = {}
        for k, hand in enumerate(msg.hands):
            hwhere = f"{where}: hands[{k}]"
            if hand.side not in (0, 1):
                raise BadInput(f"{hwhere}: side: expected 0 (LEFT) or 1 (RIGHT), got {hand.side}")
            if hand.state not in range(len(STATES)):
                raise BadInput(f"{hwhere}: state: expected 0-4 (NO_CONTACT .. STATIONARY_OBJECT), got {hand.state}")
            score = _score(hand.score, hwhere, "score")
            side = SIDES[hand.side]
            if score < args.hand_score or (side in hands and hands[side]["score"] >= score):
                continue
            hands[side] = {"person": 0, "side": side, "box": _box(hand.bbox, hwhere, g.width, g.height),
                           "score": score, "contact": STATES[hand.state]}
        objects = []
        for k, obj in enumerate(msg.objects):
            owhere = f"{where}: objects[{k}]"
            score = _score(obj.score, owhere, "score")
            if score >= args.object_score:
                objects.append((_box(obj.bbox, owhere, g.width, g.height), score))
        per_frame[index] = ([hands[s] for s in SIDES if s in hands], objects)
        progress(i + 1, len(raw))
    frames = []
    tracker = NearestTracker()
    for index in range(max(per_frame) + 1):
        hands, objects = per_frame.get(index, ([], []))
        ids = tracker.update(np.array([b for b, _ in objects]).reshape(-1, 4))
        objs = []
        for tid, (box, score) in zip(ids, objects):
            label = by_track.get(tid, rest)
            if label is None:
                continue  # a track the map leaves out and no "*": not an object of the clip
            objs.append({"track": int(tid), "box": box, "score": score,
                         "probs": [1.0 if lab == label else 0.0 for lab in labels]})
        if hands or objs:
            frames.append({"index": index, "hands": hands, "objects": objs})
    name = getattr(args, "name", None) or video or path.stem
    return [Imported(clip_header(name, g, max(per_frame) + 1, out), labels, frames,
                     f"EPIC-KITCHENS-100 hand-object detections {path}")]


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("detections", metavar="DETECTIONS", help="one video's detections pickle (e.g. P01_101.pkl)")
    p.add_argument("--labels", required=True, metavar="LABEL|MAP.json",
                   help="the objects' label (100DOH objects are class-agnostic): one for all, or a JSON map "
                        "of track id → label (\"*\": the rest)")
    add_clip_arguments(p, " (boxes are fractions of it)", "the file's video_id")
    p.add_argument("--hand-score", type=unit_interval, default=0.1, metavar="S", help="drop hands below this (default 0.1)")
    p.add_argument("--object-score", type=unit_interval, default=0.1, metavar="S",
                   help="drop objects below this (default 0.1; the files go down to 0.01)")


IMPORTER = Importer(
    "epic-hoa", "EPIC-KITCHENS-100 hand-object detections (100DOH: hand side, contact state, objects) → one clip",
    _add_arguments, read, one_clip=True, description=__doc__)
