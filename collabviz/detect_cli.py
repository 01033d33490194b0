"""``collabviz detect``: real video (or images) → detections, cached."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from pipeline import params as params_mod

SETTINGS_TITLE = "detector settings"


def add_detector_arguments(parser) -> None:
    from pipeline.cachedirs import BESIDE, ENV, MODES
    from pipeline.perception.detect import DetectSettings
    params_mod.add_arguments(parser, DetectSettings, title=SETTINGS_TITLE)
    parser.add_argument_group("caches").add_argument(
        "--cache", choices=MODES, default=None,
        help=f"where detections and video web copies are kept: auto (default) {BESIDE}/ beside the input "
             f"when its folder takes writes (not read-only, owner write bit set), else the user cache "
             f"(~/.cache/collabviz); beside: only there; user: never in an input folder; off: nowhere "
             f"(also the {ENV} environment variable)")


def settings_from(args):
    """The detector settings the flags give. ``--cache`` goes to the environment, where
    every cache (and every batch worker process started from here) reads it."""
    import os
    from pipeline.cachedirs import ENV, mode
    from pipeline.perception.detect import DetectSettings
    if getattr(args, "cache", None):
        os.environ[ENV] = args.cache
    mode()  # a bad COLLABVIZ_CACHE is one line now, not after the work
    return params_mod.from_arguments(args, cls=DetectSettings)


def detector_inputs(args) -> dict[str, list[Path]]:
    """The model, class-name and class-map files the detector flags name (an output
    must not overwrite them)."""
    from pipeline.perception.detect import FILE_SETTINGS
    files = []
    for name in FILE_SETTINGS:
        value = getattr(args, f"param_{name}", None)
        if value:
            files.append(Path(value))
            if Path(value).suffix == ".cfg":
                files.append(Path(value).with_suffix(".weights"))
    return {"model file": files}


class Progress:
    """One line on stderr: things done and per second; redrawn in place on a terminal,
    otherwise a line every ``every`` things (None: every tenth of the total) and at the
    end. ``collabviz detect`` counts frames; ``collabviz import`` counts files."""

    def __init__(self, total: int | None, stream=sys.stderr, what: str = "detect", unit: str = "frames",
                 every: int | None = 50):
        self.total, self.stream = total, stream
        self.what, self.unit, self.every = what, unit, every
        self.tty = stream.isatty()
        self.last = 0

    def __call__(self, done: int, seconds: float) -> None:
        every = self.every or max(1, (self.total or 0) // 10)
        if not self.tty and done - self.last < every and done != self.total:
            return
        self.last = done
        rate = done / seconds if seconds > 0 else 0.0
        if self.total:
            width = max(10, min(40, shutil.get_terminal_size((80, 20)).columns - 40))
            filled = int(width * min(done / self.total, 1.0))
            bar = f"[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total}"
        else:
            bar = f"{done} {self.unit}"
        end = "\r" if self.tty else "\n"
        print(f"{self.what} {bar}  {rate:5.1f} {self.unit}/s", end=end, file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty and self.last:
            print(file=self.stream)
        self.last = 0  # closed: a second close prints nothing


def frame_count(path: Path) -> int | None:
    import cv2
    from pipeline.perception.detect import quiet_ffmpeg
    quiet_ffmpeg()
    cap = cv2.VideoCapture(str(path))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    return n if n > 0 else None


def detect_input(path: Path, settings, quiet: bool = False) -> tuple[Path, bool]:
    from pipeline.perception.detect import cached_detections
    total = frame_count(path) if path.is_file() else None
    if total and settings.max_frames:
        total = min(total, settings.max_frames)
    from .errors import warn
    progress = None if quiet else Progress(total)
    try:
        return cached_detections(path, settings, progress, warn=lambda line: _warn_after(progress, line, warn))
    finally:
        if progress is not None:
            progress.close()


def _warn_after(progress, line: str, warn) -> None:
    if progress is not None:
        progress.close()  # the warning starts its own line, not after a redrawn bar
    warn(line)


def add_commands(sub) -> None:
    p = sub.add_parser("detect", help="real perception: a video, image or image folder → detections.json")
    p.add_argument("input", help="video file, image file, or folder of images")
    p.add_argument("--out", metavar="detections.json", help="also copy the detections here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_detector_arguments(p)
    p.set_defaults(handler=cmd_detect)


def cmd_detect(args) -> int:
    import json
    import os
    from .outputs import describe, is_stdout, refuse_clashes, write_output
    from .samples import resolve
    source = resolve(args.input)
    files = sorted(p for p in source.iterdir() if p.is_file()) if source.is_dir() else [source]
    refuse_clashes({"--out": args.out}, {"input": files, **detector_inputs(args)})
    from pipeline.atomic import name_problem
    from .errors import UserError
    if args.out and not is_stdout(args.out) and name_problem(args.out):
        raise UserError(f"{args.out}: {name_problem(args.out)}")  # before the work, not after it
    path, cached = detect_input(source, settings_from(args), args.quiet or is_stdout(args.out))
    report = sys.stderr if is_stdout(args.out) else sys.stdout
    print(f"{'cached' if cached else 'detected'}: {path}", file=report)
    if args.out:
        from pipeline.perception.detect import strip_entry_header
        doc = strip_entry_header(json.loads(path.read_text()))
        if "video" in doc["clip"]:  # keep the video reachable from the new location
            video = (path.parent / doc["clip"]["video"]).resolve()
            where = Path.cwd() if is_stdout(args.out) else Path(args.out).resolve().parent
            doc["clip"]["video"] = os.path.relpath(video, where)
        write_output(args.out, json.dumps(doc, separators=(",", ":")))
        if describe(args.out):
            print(describe(args.out), file=report)
    return 0
