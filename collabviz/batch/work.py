"""One input of a batch, start to end, inside a worker.

A worker (a pool process or a Ray actor) holds one ``Worker``: the detector
models and the action table are loaded once and reused for every input it is
given. ``Worker.process`` never raises for a bad input: the error comes back
as one line in a failed ``Outcome`` so the batch goes on. It does let
``BaseException`` through (Ctrl-C, termination), so the temporary files of the
atomic writes under way are removed on the way out.

Workers write nothing into the batch's output folder: they return the result
(JSON text, recording bytes) and the driver writes it. Only the detection
cache beside each input is written here, as ``collabviz detect`` does.
"""

from __future__ import annotations

import functools
import hashlib
import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pipeline import Params
from pipeline.perception.detect import DetectSettings

# bump when what a finished input holds changes: finished inputs are redone
BATCH_VERSION = 1
REPORT_EVERY_S = 0.25


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The source of the pipeline and of the tool (which writes the recordings and
    judges the truth): a fixed bug or a changed rule redoes every finished input,
    as a bumped ``BATCH_VERSION`` does for a changed result layout."""
    import collabviz
    import pipeline
    digest = hashlib.sha1()
    for package in (pipeline, collabviz):
        root = Path(package.__file__).parent
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{package.__name__}/{path.relative_to(root).as_posix()}".encode() + b"\0"
                          + path.read_bytes())
    return digest.hexdigest()[:16]


@dataclass(frozen=True)
class WorkerConfig:
    """What every worker needs once, before its first input."""

    settings: DetectSettings
    params: Params
    actions_table: str | None = None
    rrd: bool = False
    threads: int = 0  # inference threads per worker; 0: the libraries' default


@dataclass(frozen=True)
class Task:
    index: int                  # position in the batch (rows are ordered by it)
    input: str                  # the path as the user named it
    name: str                   # DIR/<name>/
    previous_key: str | None    # key of the finished result already in DIR/<name>/, if any


@dataclass
class Outcome:
    index: int
    status: str                 # ok | skipped | failed
    key: str | None = None
    error: str | None = None    # one line, naming the file
    result_json: str | None = None
    rrd: bytes | None = None
    clip: str | None = None
    fps: float | None = None
    frames: int = 0
    detected: bool = False      # the detectors ran (not the cache)
    correct: bool | None = None  # verdict against the clip's truth.json, if it has one
    partial: dict[str, int] | None = None  # the video ended early: {"frames": decoded, "listed": in its container}
    seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)


def sha1_file(path: Path) -> str:
    h = hashlib.sha1()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def params_hash(params: Params) -> str:
    return hashlib.sha1(json.dumps(params.to_dict(), sort_keys=True).encode()).hexdigest()[:12]


def is_media(path: Path) -> bool:
    """A video, an image, or a folder of images (not a clip folder with detections.json)."""
    from pipeline.perception.detect import IMAGE_SUFFIXES, VIDEO_SUFFIXES
    if path.is_dir():
        return not (path / "detections.json").exists()
    return path.suffix.lower() in VIDEO_SUFFIXES | IMAGE_SUFFIXES


def detections_file(path: Path) -> Path:
    return path / "detections.json" if path.is_dir() else path


def named_video(detections: Path) -> Path | None:
    """The file ``clip.video`` of a detections file names (relative to it), if it is
    one: the recording shows it, so a replaced video redoes the result. A file that
    does not parse names none (the run then fails on it with the loader's words)."""
    from pipeline.detections_cache import load_detections_cached
    try:   # the cached arrays (0.15 s for 18,000 frames, not a 3 s parse), which open_clip reads next
        name = load_detections_cached(detections).clip.video
    except (OSError, ValueError):
        return None
    video = detections.parent / name if name else None
    return video if video is not None and video.is_file() else None


def one_line(exc: BaseException, source: str) -> str:
    """The error as one line that names the file (classified as the CLI does:
    ``errors.classify``); the first problem of many, counted."""
    from ..errors import classify
    lines, _ = classify(exc)
    more = len(lines) - 1
    line = lines[0] + (f" (and {more} more problem{'s' * (more > 1)})" if more else "")
    return line if source in line else f"{source}: {line}"


class Worker:
    """Models loaded once; ``process`` one input after another."""

    def __init__(self, config: WorkerConfig, report: Callable[[int, int], None] | None = None):
        from pipeline.perception.models import set_threads
        from ..errors import load_action_model
        self.config = config
        self.report = report
        if config.threads:
            set_threads(config.threads)
        self.actions = load_action_model(config.actions_table)
        self.actions_key = sha1_file(Path(config.actions_table)) if config.actions_table else "shipped"
        self._detector = None

    @property
    def detector(self):
        """The detector models, loaded on the first input that needs them."""
        if self._detector is None:
            from pipeline.perception.detect import Detector
            self._detector = Detector(self.config.settings)
        return self._detector

    def key(self, path: Path) -> str:
        """What a finished result depends on: the input's bytes (for a video or
        images: the detection cache key, which covers the models and detector
        settings too), the video the recording shows, the parameters, the action
        table and the code (``code_fingerprint``, the detector's included)."""
        settings = self.config.settings
        if not path.exists():
            from pipeline.perception.detect import InputError
            raise InputError(f"{path}: no such file or directory")
        if is_media(path):
            from pipeline.perception.detect import cache_key, cached_entry
            if settings.has_models:
                source = "detect:" + cache_key(path, settings)
            else:
                cached = cached_entry(path)
                if cached is None:
                    from pipeline.perception.detect import InputError
                    raise InputError(f"{path}: no detections yet; pass --objects/--poses/--hands "
                                     f"(or run `collabviz detect` on it first)")
                media = [path] if path.is_file() else sorted(p for p in path.iterdir() if p.is_file())
                source = "cache:" + sha1_file(cached) + ",media:" + ",".join(sha1_file(p) for p in media)
        else:  # the detections, the truth beside them and the video they name
            det = detections_file(path)
            files = [det, *(p for p in (det.parent / "truth.json",) if p.is_file())]
            video = named_video(det)
            source = "clip:" + ",".join(sha1_file(p) for p in files) + \
                     ",video:" + (sha1_file(video) if video is not None else "none")
        doc = {"batch": BATCH_VERSION, "code": code_fingerprint(), "input": source,
               "params": self.config.params.to_dict(), "actions": self.actions_key}
        return hashlib.sha1(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]

    def process(self, task: Task) -> Outcome:
        """``task`` run to its Outcome. numpy's floating-point warnings (an empty mean,
        a 0/0 on a degenerate box) are arithmetic the stages already handle: they
        would only scatter lines over the progress bar, so they are not shown."""
        import warnings
        import numpy as np
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            return self._process(task)

    def _process(self, task: Task) -> Outcome:
        start = time.perf_counter()
        try:
            path = Path(task.input)
            key = self.key(path)
            if key == task.previous_key:
                return Outcome(task.index, "skipped", key, seconds=time.perf_counter() - start)
            outcome = self._run(task, path)
            outcome.key = key
        except Exception as exc:  # noqa: BLE001 - one bad input must not stop the batch
            return Outcome(task.index, "failed", error=one_line(exc, task.input),
                           seconds=time.perf_counter() - start)
        outcome.seconds = time.perf_counter() - start
        return outcome

    def _run(self, task: Task, path: Path) -> Outcome:
        import pipeline
        from ..clip import open_clip, verdict
        detected = False
        if is_media(path):
            path, detected = self._detections(task, path)
        clip = open_clip(path)
        t = time.perf_counter()
        result = pipeline.run(clip.detections, self.config.params, self.actions)
        truth = verdict(clip, result)
        timings = {"pipeline_s": time.perf_counter() - t}
        rrd = None
        if self.config.rrd:
            from ..recording import write_rrd
            t = time.perf_counter()
            with tempfile.TemporaryDirectory(prefix="collabviz-batch-") as tmp:
                out = write_rrd(result, Path(tmp) / "result.rrd", clip.video, truth)
                rrd = out.read_bytes()
            timings["rrd_s"] = time.perf_counter() - t
        det = clip.detections
        return Outcome(task.index, "ok", result_json=result.to_json(indent=1), rrd=rrd,
                       clip=det.clip.name, fps=det.clip.fps, frames=det.num_frames, detected=detected,
                       correct=None if truth is None else truth.correct, timings=timings,
                       partial=self._partial(Path(task.input), det.num_frames))

    def _partial(self, path: Path, frames: int) -> dict[str, int] | None:
        """A video input whose detections end before the frames its container lists
        (and ``--max-frames`` asks for): a truncated or corrupt file, decoded in part."""
        from pipeline.perception.detect import VIDEO_SUFFIXES, open_source
        if not (path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES):
            return None
        listed = open_source(path).listed_frames
        limit = self.config.settings.max_frames
        wanted = min(listed, limit) if listed and limit else listed
        return {"frames": frames, "listed": listed} if wanted and frames < wanted else None

    def _detections(self, task: Task, path: Path) -> tuple[Path, bool]:
        """Through the detection cache: detect (with this worker's models) only when it misses."""
        from pipeline.perception.detect import cache_path, cached_detections, cached_entry
        settings = self.config.settings
        if not settings.has_models:
            return cached_entry(path), False
        known = cache_path(path, settings)
        if known.exists():  # the models need not be loaded at all
            return known, False
        last = [0.0]

        def progress(done: int, seconds: float) -> None:
            now = time.monotonic()
            if self.report is not None and now - last[0] >= REPORT_EVERY_S:
                last[0] = now
                self.report(task.index, done)
        found, cached = cached_detections(path, settings, progress, detector=self.detector)
        return found, not cached
