"""Video, image or image folder → ``collabviz.detections`` v1, with identities.

Per frame: objects (class distribution mapped onto the pipeline's labels),
persons (pose model) with their left and right hand boxes; objects and
persons keep their ids across frames through ``IoUTracker``. Each frame also
carries ``persons`` (id, box, score), an extra key of the v1 format, so the
person tracks themselves can be checked and shown. Results are
cached next to the input, keyed by the input's bytes, the models' bytes and
the settings, so detection runs once per input and settings.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ..atomic import write_text_atomic
from ..detections import document
from ..params import Knobs, knob
from .hands import hand_boxes
from .models import ModelError, OnnxPoseModel, load_object_detector, read_class_names
from .tracking import IoUTracker

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg"}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"}
CACHE_DIR = ".collabviz-cache"


@dataclass(frozen=True)
class DetectSettings(Knobs):
    objects: str | None = knob(None, help="object detector: YOLOX / ultralytics ONNX, or a Darknet .cfg "
                                          "(its .weights beside it)")
    poses: str | None = knob(None, help="pose model: MoveNet MultiPose or ultralytics-pose ONNX")
    classes: str | None = knob(None, help="class names of the object model, one per line "
                                          "(default: the model's metadata, else COCO's 80)")
    class_map: str | None = knob(None, help="TOML file mapping model classes to pipeline labels "
                                            "(default: the shipped COCO kitchen map)")
    object_score: float = knob(0.3, min=0.0, max=1.0, step=0.05, help="minimum object score")
    person_score: float = knob(0.25, min=0.0, max=1.0, step=0.05, help="minimum person score")
    keypoint_score: float = knob(0.2, min=0.0, max=1.0, step=0.05, help="minimum wrist/elbow confidence")
    max_frames: int = knob(0, min=0, max=10_000_000, step=1, help="stop after this many frames (0: all)")


class InputError(ValueError):
    """An input that cannot be read, with the file named."""


def load_class_map(path: str | Path | None) -> dict[str, str]:
    if path is None:
        text = (resources.files("pipeline") / "data" / "coco_classmap.toml").read_text()
        source = "coco_classmap.toml"
    else:
        try:
            text, source = Path(path).read_text(), str(path)
        except OSError as exc:
            raise InputError(f"{path}: cannot read class map ({exc.strerror})") from None
    try:
        table = tomllib.loads(text).get("classes", {})
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not TOML: {exc}") from None
    if not table or not all(isinstance(v, str) for v in table.values()):
        raise InputError(f"{source}: expected a [classes] table of model class = label")
    return dict(table)


@dataclass(frozen=True)
class FrameSource:
    path: Path
    kind: str           # video | image | folder
    fps: float
    width: int
    height: int
    frames: Callable[[], Iterator[np.ndarray]]


def quiet_ffmpeg() -> None:
    """FFmpeg's own warnings on a broken file would bury our one-line error."""
    import os
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


def open_source(path: str | Path) -> FrameSource:
    import cv2
    quiet_ffmpeg()
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if path.is_dir():
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise InputError(f"{path}: no images in this folder ({', '.join(sorted(IMAGE_SUFFIXES))})")
        first = _read_image(images[0])
        return FrameSource(path, "folder", 1.0, first.shape[1], first.shape[0],
                           lambda: (_read_image(p) for p in images))
    if path.suffix.lower() in IMAGE_SUFFIXES:
        image = _read_image(path)
        return FrameSource(path, "image", 1.0, image.shape[1], image.shape[0], lambda: iter([image]))
    cap = cv2.VideoCapture(str(path))
    ok, frame = cap.read() if cap.isOpened() else (False, None)
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    cap.release()
    if not ok:
        raise InputError(f"{path}: cannot decode a frame (not a video OpenCV can read, or corrupt)")

    def frames() -> Iterator[np.ndarray]:
        cap = cv2.VideoCapture(str(path))
        try:
            while True:
                ok, frame = cap.read()
                if not ok:
                    return
                yield frame
        finally:
            cap.release()
    return FrameSource(path, "video", float(fps), frame.shape[1], frame.shape[0], frames)


def _read_image(path: Path) -> np.ndarray:
    import cv2
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: cannot decode this image")
    return image


class Detector:
    """The models of one ``DetectSettings``, loaded once."""

    def __init__(self, settings: DetectSettings):
        if not settings.objects and not settings.poses:
            raise ModelError("give an object model (--objects), a pose model (--poses), or both")
        self.settings = settings
        classes = read_class_names(settings.classes) if settings.classes else None
        self.objects = load_object_detector(settings.objects, classes) if settings.objects else None
        self.poses = OnnxPoseModel(Path(settings.poses)) if settings.poses else None
        mapping = load_class_map(settings.class_map)
        self.labels = tuple(dict.fromkeys(mapping.values()))
        if self.objects is not None:
            unknown = sorted(set(mapping) - set(self.objects.classes))
            if unknown:
                raise InputError(f"class map names classes the model does not have: {', '.join(unknown[:8])}")
            # model class index -> label index (-1: not a pipeline object)
            self.to_label = np.array([self.labels.index(mapping[c]) if c in mapping else -1
                                      for c in self.objects.classes])

    def frame(self, image: np.ndarray, object_tracker: IoUTracker, person_tracker: IoUTracker) -> dict:
        s = self.settings
        objects, hands = [], []
        if self.objects is not None:
            found = self.objects(image, s.object_score)
            keep = self.to_label[found.probs.argmax(axis=1)] >= 0 if len(found.scores) else np.zeros(0, bool)
            boxes, scores, probs = found.boxes[keep], found.scores[keep], found.probs[keep]
            label_probs = np.zeros((len(boxes), len(self.labels)))
            mapped = self.to_label >= 0
            np.add.at(label_probs.T, self.to_label[mapped], probs[:, mapped].T)
            label_probs /= label_probs.sum(axis=1, keepdims=True)
            for track, box, score, p in zip(object_tracker.update(boxes), boxes, scores, label_probs):
                objects.append({"track": int(track), "box": _r(box), "score": round(float(score), 4),
                                "probs": _probs(p)})
        persons = []
        if self.poses is not None:
            poses = self.poses(image, s.person_score)
            ids = person_tracker.update(poses.boxes)
            persons = [{"id": int(i), "box": _r(b), "score": round(float(sc), 4)}
                       for i, b, sc in zip(ids, poses.boxes, poses.scores)]
            for hand in hand_boxes(poses, s.keypoint_score):
                hands.append({"person": int(ids[hand.person]), "side": hand.side, "box": _r(hand.box),
                              "score": round(hand.score, 4)})
        return {"hands": hands, "objects": objects, "persons": persons}


def _r(box) -> list[float]:
    return [round(float(v), 2) for v in box]


def _probs(p: np.ndarray) -> list[float]:
    out = [round(float(v), 6) for v in p]
    out[int(np.argmax(out))] += round(1.0 - sum(out), 6)
    return out


def detect(source: FrameSource, settings: DetectSettings,
           progress: Callable[[int, float], None] | None = None, video_ref: str | None = None,
           detector: Detector | None = None) -> dict:
    """Run the detectors over every frame; the v1 document. ``detector``: models
    already loaded for ``settings`` (a batch worker loads them once)."""
    detector = detector or Detector(settings)
    object_tracker, person_tracker = IoUTracker(), IoUTracker()
    frames, start, count = [], time.perf_counter(), 0
    for image in source.frames():
        if settings.max_frames and count >= settings.max_frames:
            break
        found = detector.frame(image, object_tracker, person_tracker)
        if found["hands"] or found["objects"] or found["persons"]:
            frames.append({"index": count, **found})
        count += 1
        if progress is not None:
            progress(count, time.perf_counter() - start)
    clip = {"name": source.path.stem, "fps": source.fps, "width": source.width,
            "height": source.height, "num_frames": max(count, 1)}
    if video_ref is not None:
        clip["video"] = video_ref
    return document(clip, list(detector.labels), frames,
                    detector={k: v for k, v in settings.to_dict().items() if v is not None})


def _sha1(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_key(source: Path, settings: DetectSettings) -> str:
    """Hash of the input's bytes, every model file's bytes and the settings."""
    h = hashlib.sha1()
    files = [source] if source.is_file() else sorted(p for p in source.iterdir() if p.is_file())
    for p in files:
        h.update(_sha1(p).encode())
    for name in ("objects", "poses", "classes", "class_map"):
        value = getattr(settings, name)
        if value:
            model = Path(value)
            h.update(_sha1(model).encode() if model.is_file() else value.encode())
            if model.suffix == ".cfg" and model.with_suffix(".weights").is_file():
                h.update(_sha1(model.with_suffix(".weights")).encode())
    numbers = {k: v for k, v in settings.to_dict().items() if k not in ("objects", "poses", "classes", "class_map")}
    h.update(json.dumps(numbers, sort_keys=True).encode())
    return h.hexdigest()[:16]


def _cache_dir_and_stem(source: Path) -> tuple[Path, str]:
    return (source.parent, source.stem) if source.is_file() else (source, source.name)


def cache_path(source: Path, settings: DetectSettings) -> Path:
    base, stem = _cache_dir_and_stem(source)
    return base / CACHE_DIR / f"{stem}-{cache_key(source, settings)}.json"


def cached_detections(source: str | Path, settings: DetectSettings,
                      progress: Callable[[int, float], None] | None = None,
                      detector: Detector | None = None) -> tuple[Path, bool]:
    """The cached detections file for ``source``; detects first if there is none.
    Returns (path, whether it was already cached)."""
    import os
    src = open_source(source)
    path = cache_path(src.path, settings)
    if path.exists():
        return path, True
    ref = os.path.relpath(src.path, path.parent) if src.kind == "video" else None
    doc = detect(src, settings, progress, video_ref=ref, detector=detector)
    write_text_atomic(path, json.dumps(doc, separators=(",", ":")))
    return path, False


def newest_cache(source: str | Path) -> Path | None:
    """The most recent cache entry of exactly this input: ``street.mp4`` must not
    match ``street-people.mp4``'s entries, so the key part is checked too."""
    base, stem = _cache_dir_and_stem(Path(source))
    pattern = re.compile(re.escape(stem) + r"-[0-9a-f]{16}\.json")
    found = sorted((p for p in (base / CACHE_DIR).glob(f"{stem}-*.json") if pattern.fullmatch(p.name)),
                   key=lambda p: p.stat().st_mtime)
    return found[-1] if found else None
