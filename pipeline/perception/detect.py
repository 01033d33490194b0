"""Video, image or image folder → ``collabviz.detections`` v1, with identities.

Per frame: objects (class distribution mapped onto the pipeline's labels),
persons (pose model) with their left and right hand boxes, and hands of a
hand detector (MediaPipe's palm and landmark models: ``hand_tracking``), each
given a person and side by ``owners`` (the rule that did it is stored in the
hand's ``assigned``); objects, persons and hands keep their ids across frames
through ``IoUTracker``. Each frame also carries ``persons`` (id, box, score),
an extra key of the v1 format, so the person tracks themselves can be checked
and shown.

The models of a frame run concurrently, one thread each (onnxruntime releases
the GIL), so a frame takes about as long as its slowest model, not their sum;
each session gets its share of the cores (``models.share_threads``). Given a
budget of one thread (a batch worker's share of the cores), they run one after
the other instead, so parallel workers do not oversubscribe the cores.

Results are cached (``.collabviz-cache/`` beside the input, or the user cache:
``pipeline.cachedirs`` decides where, before the work), so detection runs once
per input and settings. An entry's name carries its key, a hash of all it
depends on: the input's bytes, the detector's code, every model file's bytes
and the settings; the entry's first bytes repeat the key and the input's
digest, so a swapped, truncated or otherwise damaged entry is recognised on
read, removed and made again. Without models, the entry made from the input's
current bytes is the one used: never merely the newest.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import time
import tomllib
from contextlib import closing
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

import numpy as np

from ..atomic import write_text_atomic
from ..cachedirs import CachePlaceError, entry_stem, note, read_folders, write_folder
from ..detections import document
from ..inputfile import not_a_regular_file
from .hands import hand_boxes
from .models import THREADS, OnnxPoseModel, load_object_detector, read_class_names, share_threads
from .owners import Wrist, group_by_track, wrist_owners
from .read_ahead import read_ahead
from .settings import FILE_SETTINGS, DetectSettings, cache_stamp
from .tracking import IoUTracker

if TYPE_CHECKING:   # the hand models load with a Detector that has a palm detector, not at import
    from .hand_tracking import FoundHand, HandFinder

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg"}
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"}
ENTRY_SCHEMA = 2  # the layout of a cache entry


class InputError(ValueError):
    """An input that cannot be read, with the file named."""


class SettingsError(ValueError):
    """Detector settings that do not go together, or that are missing. The pipeline knows
    its settings by their field names, not by a command line's flags: ``template`` names
    each setting as ``{field}``, and ``worded(name)`` says them as the caller knows them
    (``collabviz`` words them as its flags). ``str()`` names the fields themselves."""

    def __init__(self, template: str):
        import string
        self.template = template
        self.settings = tuple(dict.fromkeys(f for _, f, _, _ in string.Formatter().parse(template) if f))
        super().__init__(self.worded(lambda name: f"DetectSettings.{name}"))

    def worded(self, name: Callable[[str], str]) -> str:
        """The message with each setting said as ``name(field)``."""
        return self.template.format_map({s: name(s) for s in self.settings})


def load_class_map(path: str | Path | None) -> dict[str, str]:
    from ..inputfile import InputFileError, read_text
    if path is None:
        text = (resources.files("pipeline") / "data" / "coco_classmap.toml").read_text()
        source = "coco_classmap.toml"
    else:
        try:
            text, source = read_text(path), str(path)
        except InputFileError as exc:
            raise InputError(f"{exc.path}: class map: {exc.problem}") from None
    try:
        table = tomllib.loads(text).get("classes", {})
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not TOML: {exc}") from None
    except RecursionError:
        raise InputError(f"{source}: not TOML this tool reads: nested too deeply") from None
    if not isinstance(table, dict) or not table or \
            not all(isinstance(v, str) and v.strip() and v.isprintable() for v in table.values()):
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
    listed_frames: int | None = None   # what the container says it holds (a video), if it says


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
    problem = not_a_regular_file(path)
    if problem:  # a FIFO would block the decoder forever, /dev/zero spin it
        raise InputError(f"{path}: {problem}")
    if path.is_dir():
        images = source_files(path)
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
    listed = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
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
    return FrameSource(path, "video", float(fps), frame.shape[1], frame.shape[0], frames,
                       listed if listed > 0 else None)


def _read_image(path: Path) -> np.ndarray:
    import cv2
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"{path}: cannot decode this image")
    return image


class Detector:
    """The models of one ``DetectSettings``, loaded once."""

    def __init__(self, settings: DetectSettings):
        if settings.hand_landmarks and not settings.hands:
            raise SettingsError("{hand_landmarks} needs the palm detector too ({hands})")
        if not settings.has_models:
            raise SettingsError("give an object model ({objects}), a pose model ({poses}), a palm detector "
                                "({hands}), or several")
        self.settings = settings
        with share_threads(sum(bool(m) for m in (settings.objects, settings.poses, settings.hands))) as lanes:
            self.model_lanes = lanes  # how many of the models run at once
            self.intra_op_threads = THREADS["intra_op"]  # each ONNX session's threads (0: one per core)
            classes = read_class_names(settings.classes) if settings.classes else None
            self.objects = load_object_detector(settings.objects, classes) if settings.objects else None
            self.poses = OnnxPoseModel(Path(settings.poses)) if settings.poses else None
            self.palms = self.landmarks = None
            if settings.hands:
                from .landmarks import LandmarkModel
                from .palms import PalmDetector
                self.palms = PalmDetector(settings.hands)
                self.landmarks = LandmarkModel(settings.hand_landmarks) if settings.hand_landmarks else None
        self._pool = None
        mapping = load_class_map(settings.class_map)
        self.labels = tuple(dict.fromkeys(mapping.values()))
        if self.objects is not None:
            unknown = sorted(set(mapping) - set(self.objects.classes))
            if unknown:
                raise InputError(f"class map names classes the model does not have: {', '.join(unknown[:8])}")
            # model class index -> label index (-1: not a pipeline object)
            self.to_label = np.array([self.labels.index(mapping[c]) if c in mapping else -1
                                      for c in self.objects.classes])

    def hand_finder(self) -> HandFinder | None:
        """A new video's hand state (tracks, the crops its landmarks give), or None without a palm detector."""
        if self.palms is None:
            return None
        from .hand_tracking import HandFinder
        s = self.settings
        return HandFinder(self.palms, self.landmarks, s.hand_score, s.hand_presence, s.palm_interval, s.max_hands)

    def run_models(self, image: np.ndarray, hand_finder: HandFinder | None) -> tuple:
        """Each model's raw output for ``image``; the models run concurrently when the
        thread budget has room for more than one at once (``model_lanes``)."""
        s = self.settings
        jobs = {}
        if self.objects is not None:
            jobs["objects"] = lambda: self.objects(image, s.object_score)
        if self.poses is not None:
            jobs["poses"] = lambda: self.poses(image, s.person_score)
        if hand_finder is not None:
            jobs["hands"] = lambda: hand_finder(image)
        if len(jobs) > 1 and self.model_lanes > 1:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor
                self._pool = ThreadPoolExecutor(self.model_lanes, thread_name_prefix="detect")
            futures = {name: self._pool.submit(job) for name, job in jobs.items()}
            out = {name: f.result() for name, f in futures.items()}
        else:
            out = {name: job() for name, job in jobs.items()}
        return out.get("objects"), out.get("poses"), out.get("hands")

    def frame(self, image: np.ndarray, object_tracker: IoUTracker, person_tracker: IoUTracker,
              hand_finder: HandFinder | None = None) -> dict:
        """One frame's detections; hands no pose wrist claims are left in ``loose``
        (``finish_hands`` gives them persons once the whole clip is seen)."""
        s = self.settings
        objects, hands, loose = [], [], []
        found, poses, found_hands = self.run_models(image, hand_finder)
        if self.objects is not None:
            keep = self.to_label[found.probs.argmax(axis=1)] >= 0 if len(found.scores) else np.zeros(0, bool)
            boxes, scores, probs = found.boxes[keep], found.scores[keep], found.probs[keep]
            label_probs = np.zeros((len(boxes), len(self.labels)))
            mapped = self.to_label >= 0
            np.add.at(label_probs.T, self.to_label[mapped], probs[:, mapped].T)
            total = label_probs.sum(axis=1, keepdims=True)  # 0 only for a box of no class at all
            label_probs /= np.where(total > 0, total, 1.0)
            for track, box, score, p in zip(object_tracker.update(boxes), boxes, scores, label_probs):
                objects.append({"track": int(track), "box": _r(box), "score": round(float(score), 4),
                                "probs": _probs(p)})
        persons, guessed = [], []
        if self.poses is not None:
            ids = person_tracker.update(poses.boxes)
            persons = [{"id": int(i), "box": _r(b), "score": round(float(sc), 4)}
                       for i, b, sc in zip(ids, poses.boxes, poses.scores)]
            guessed = [(int(ids[h.person]), h) for h in hand_boxes(poses, s.keypoint_score)]
        if found_hands is not None:
            wrists = [Wrist(person, h.side, *h.wrist) for person, h in guessed]
            owners = wrist_owners(np.array([h.box for h in found_hands]), wrists, s.wrist_reach)
            taken = set()
            for hand, owner in zip(found_hands, owners):
                if owner is None:
                    loose.append(_found_entry(hand))
                    continue
                wrist = wrists[owner[0]]
                taken.add((wrist.person, wrist.side))
                entry = {k: v for k, v in _found_entry(hand).items() if k not in LOOSE_ONLY}
                hands.append({**entry, "person": wrist.person, "side": wrist.side, "assigned": owner[1]})
            guessed = [(p, h) for p, h in guessed if (p, h.side) not in taken]
        for person, hand in guessed:
            entry = {"person": person, "side": hand.side, "box": _r(hand.box), "score": round(hand.score, 4)}
            if found_hands is not None:  # beside detected hands, say which boxes are only the wrist's guess
                entry["assigned"] = "wrist-box"
            hands.append(entry)
        out = {"hands": hands, "objects": objects, "persons": persons}
        if found_hands is not None:
            out["loose"] = loose
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


LOOSE_ONLY = ("track", "right", "drop")  # what owners.group_by_track reads and writes, not the v1 format's


def _found_entry(hand: FoundHand) -> dict:
    """A detected hand as a v1 hand entry (person and side still to be given); ``track``
    and ``right`` are only for ``owners.group_by_track`` and are dropped after it."""
    entry = {"box": _r(hand.box), "score": round(hand.score, 4), "track": hand.track, "right": hand.right}
    if hand.keypoints is not None:
        entry["keypoints"] = [round(float(v), 2) for v in hand.keypoints.reshape(-1)]
    return entry


def finish_hands(frames: list[dict], width: float, persons: int) -> None:
    """Give the clip's loose hands persons and sides (``owners.group_by_track``), in place:
    they join their frame's ``hands``; numbered after every pose person id."""
    loose = [fr.pop("loose", []) for fr in frames]
    if not any(loose):
        return
    ids = [p["id"] for fr in frames for p in fr.get("persons", [])]
    ids += [h["person"] for fr in frames for h in fr["hands"]]
    group_by_track(loose, max(ids, default=-1) + 1, width, persons or None)
    for fr, hands in zip(frames, loose):
        fr["hands"].extend({k: v for k, v in h.items() if k not in LOOSE_ONLY}
                           for h in hands if not h.get("drop"))


def _r(box) -> list[float]:
    return [round(float(v), 2) for v in box]


def _probs(p: np.ndarray) -> list[float]:
    out = [round(float(v), 6) for v in p]
    out[int(np.argmax(out))] += round(1.0 - sum(out), 6)
    return out


def detect(source: FrameSource, settings: DetectSettings,
           progress: Callable[[int, float], None] | None = None, video_ref: str | None = None,
           detector: Detector | None = None, warn: Callable[[str], None] | None = None) -> dict:
    """Run the detectors over every frame; the v1 document. ``detector``: models
    already loaded for ``settings`` (a batch worker loads them once). ``warn`` hears
    of a video that ends before the frame count its container lists (a truncated file)."""
    own = detector is None
    detector = detector or Detector(settings)
    try:
        return _detect(source, settings, progress, video_ref, detector, warn)
    finally:
        if own:
            detector.close()


def _first(frames, n: int | None):
    """The first ``n`` of ``frames`` (all for None), as a generator whose ``close``
    closes ``frames`` where they can be closed (a decoder; an image folder's list
    iterator cannot; an ``islice`` has no ``close``), so read-ahead's reader thread
    closes the decoder where it reads it, at the limit or on an error."""
    try:
        yield from islice(frames, n)
    finally:
        close = getattr(frames, "close", None)
        if close is not None:
            close()


def _detect(source, settings, progress, video_ref, detector, warn) -> dict:
    object_tracker, person_tracker, hand_finder = IoUTracker(), IoUTracker(), detector.hand_finder()
    frames, start, count = [], time.perf_counter(), 0
    decoded = _first(source.frames(), settings.max_frames or None)
    with closing(read_ahead(decoded)) as images:  # the next frame decodes while the models run
        for image in images:
            found = detector.frame(image, object_tracker, person_tracker, hand_finder)
            if found["hands"] or found["objects"] or found["persons"] or found.get("loose"):
                frames.append({"index": count, **found})
            count += 1
            if progress is not None:
                progress(count, time.perf_counter() - start)
    finish_hands(frames, source.width, settings.persons)
    wanted = min(source.listed_frames, settings.max_frames or source.listed_frames) \
        if source.listed_frames else None
    if wanted and count < wanted and warn is not None:
        warn(f"{source.path}: decoded only {count} of the {source.listed_frames} frames its container lists "
             f"(truncated or corrupt?); the detections cover frames 0-{count - 1}")
    clip = {"name": source.path.stem, "fps": source.fps, "width": source.width,
            "height": source.height, "num_frames": max(count, 1)}
    if video_ref is not None:
        clip["video"] = video_ref
    return document(clip, list(detector.labels), frames,
                    detector={k: v for k, v in settings.to_dict().items() if v is not None})


@lru_cache(maxsize=256)
def _digest(path: str, size: int, mtime_ns: int, inode: int, ctime_ns: int) -> str:
    """The bytes' SHA-1, once per file version: the stat fields are only the memo's key
    (``ctime`` changes on any write or replacement, which ``touch -r`` cannot hide)."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha1").hexdigest()


def file_digest(path: Path) -> str:
    st = path.stat()
    return _digest(str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, st.st_ctime_ns)


def source_files(source: Path) -> list[Path]:
    """The files an input is: a video or image itself, or a folder's images in frame order."""
    if not source.is_dir():
        return [source]
    return sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def input_digest(source: Path) -> str:
    """What the input is, by its bytes (a folder: its images' names and bytes, in order)."""
    if not source.is_dir():
        return file_digest(source)
    h = hashlib.sha1(b"folder")
    for p in source_files(source):
        h.update(f"{p.name}\0{file_digest(p)}\0".encode())
    return h.hexdigest()


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The detector's own source and the shipped class map: a change to how frames
    become detections invalidates every entry."""
    from . import hand_tracking, hands, landmarks, models, owners, palms, settings, tracking
    from . import read_ahead as ahead
    from .. import detections
    h = hashlib.sha1(f"entry {ENTRY_SCHEMA}".encode())
    for module in (sys.modules[__name__], hands, models, tracking, detections, palms, landmarks,
                   hand_tracking, owners, settings, ahead):
        h.update(Path(module.__file__).read_bytes())
    h.update((resources.files("pipeline") / "data" / "coco_classmap.toml").read_bytes())
    return h.hexdigest()


def model_files(settings: DetectSettings) -> dict[str, list[Path]]:
    """The files each file-naming setting points at (a Darknet .cfg brings its .weights)."""
    files = {}
    for name in FILE_SETTINGS:
        value = getattr(settings, name)
        if value:
            model = Path(value)
            files[name] = [model] + ([model.with_suffix(".weights")] if model.suffix == ".cfg" else [])
    return files


def cache_key(source: Path, settings: DetectSettings) -> str:
    """Everything an entry depends on: the input's bytes, the detector's code, every
    model file's bytes and the other settings (40 hex digits; names use the first 16)."""
    models = {name: [file_digest(p) if p.is_file() else str(p) for p in paths]
              for name, paths in model_files(settings).items()}
    numbers = {k: v for k, v in settings.to_dict().items() if k not in FILE_SETTINGS}
    doc = {"code": code_fingerprint(), "input": input_digest(source), "models": models, "settings": numbers}
    return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _base_and_stem(source: Path) -> tuple[Path, str]:
    return (source.parent, source.stem) if not source.is_dir() else (source, source.name)


def _entry_name(stem: str, key: str) -> str:
    return f"{entry_stem(stem)}-{key[:16]}.json"


#: an entry's first bytes: the key it was written under and the input it was made from
_HEADER = re.compile(rb'\{"cache":\{"key":"([0-9a-f]{40})","input":"([0-9a-f]{40})"\}')


def entry_header(entry: Path) -> tuple[str, str] | None:
    """(key, input digest) an entry says it holds, or None if it is not one of ours."""
    try:
        with open(entry, "rb") as fh:
            found = _HEADER.match(fh.read(160))
    except OSError:
        return None
    return (found[1].decode(), found[2].decode()) if found else None


def entry_problem(entry: Path, key: str | None = None) -> str | None:
    """Why ``entry`` must not be used (None: it is sound): not a cache entry, written
    under another key (``key``, else the one its name carries), or not valid detections."""
    header = entry_header(entry)
    if header is None:
        return "not an entry this version wrote (an older collabviz's, or damaged)"
    if not header[0].startswith(entry.stem[-16:]) or key is not None and header[0] != key:
        return "holds detections of another input or settings (its key does not match)"
    from ..detections import DetectionsError
    from ..detections_cache import load_detections_cached
    try:
        load_detections_cached(entry)  # validated once per content, then kept as arrays
    except DetectionsError as exc:
        return "damaged: " + str(exc).splitlines()[0].removeprefix(f"{entry}: ")
    return None


def sound_entry(entry: Path, key: str | None = None, note: Callable[[str], None] = note) -> bool:
    """Whether ``entry`` exists and is sound; a damaged one is removed (never trusted)."""
    if not entry.is_file():
        return False
    problem = entry_problem(entry, key)
    if problem is None:
        return True
    try:
        entry.unlink(missing_ok=True)
        note(f"{entry}: {problem}; removed, it will be made again")
    except OSError:  # in a folder we may not write: passed over (a new entry goes elsewhere)
        note(f"{entry}: {problem}; ignored (cannot remove it here)")
    return False


def cache_path(source: Path, settings: DetectSettings, note: Callable[[str], None] = note) -> Path:
    """The entry of ``source`` under ``settings``: a sound existing one (a damaged one
    is removed on the way), else where a new one goes, decided now, before the work
    (``cachedirs``: beside the input when that folder takes it, else the user cache)."""
    return _locate(Path(source), settings, note)[0]


def _locate(source: Path, settings: DetectSettings, note: Callable[[str], None]) -> tuple[Path, str]:
    """``cache_path`` and the key it is named by."""
    base, stem = _base_and_stem(source)
    key = cache_key(source, settings)
    name = _entry_name(stem, key)
    for folder in read_folders(base):
        if sound_entry(folder / name, key, note):
            return folder / name, key
    try:
        return write_folder(base) / name, key
    except CachePlaceError as exc:  # --cache beside on a read-only folder: this input's problem
        raise InputError(str(exc)) from None


def cached_detections(source: str | Path, settings: DetectSettings,
                      progress: Callable[[int, float], None] | None = None,
                      detector: Detector | None = None,
                      warn: Callable[[str], None] | None = None) -> tuple[Path, bool]:
    """The cached detections file for ``source``; detects first if there is none.
    Returns (path, whether it was already cached)."""
    import os
    src = open_source(source)
    path, key = _locate(src.path, settings, warn or note)
    if path.exists():
        return path, True
    ref = os.path.relpath(src.path, path.parent) if src.kind == "video" else None
    doc = detect(src, settings, progress, video_ref=ref, detector=detector, warn=warn)
    stamp = json.dumps(cache_stamp(key, input_digest(src.path)), separators=(",", ":"))
    write_text_atomic(path, stamp[:-1] + "," + json.dumps(doc, separators=(",", ":"))[1:])
    return path, False


def strip_entry_header(doc: dict) -> dict:
    """A cache entry's document as a detections file of its own (``detect --out``)."""
    return {k: v for k, v in doc.items() if k != "cache"}


def cached_entry(source: str | Path, note: Callable[[str], None] = note) -> Path | None:
    """The sound cache entry made from exactly ``source``'s current bytes, whatever
    the detector settings, or None. Never the newest by time: a replaced video must
    not get the old one's boxes. Several (other settings) are refused: which one is
    meant only the detector flags can say."""
    source = Path(source)
    base, stem = _base_and_stem(source)
    digest = input_digest(source)
    pattern = re.compile(re.escape(entry_stem(stem)) + r"-[0-9a-f]{16}\.json")
    found = []
    for folder in read_folders(base):
        for entry in sorted(folder.glob("*.json")) if folder.is_dir() else ():
            if not pattern.fullmatch(entry.name):
                continue
            header = entry_header(entry)
            if header and header[0].startswith(entry.stem[-16:]) and header[1] != digest:
                continue  # made from another version of the file
            if sound_entry(entry, note=note):  # ours and sound, or damaged and removed
                found.append(entry)
    if len(found) > 1:
        where = str(source).replace("{", "{{").replace("}", "}}")  # a path's braces are not settings
        raise SettingsError(f"{where}: {len(found)} cached detections of this input, made with different "
                            "detector settings; name the models ({objects}/{poses}/{hands}) and any other "
                            "detector settings to choose one")
    return found[0] if found else None


