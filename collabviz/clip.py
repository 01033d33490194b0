"""A clip as the user names it: a directory (video + detections.json [+ truth.json]) or a detections file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pipeline

from .truth import FILENAME, Truth, TruthError, Verdict, load_truth


@dataclass(frozen=True)
class ClipInput:
    detections_path: Path
    detections: pipeline.Detections
    video: Path | None
    truth: Truth | None


def open_clip(arg: str | Path, detector_args=None) -> ClipInput:
    """``detector_args``: parsed CLI flags carrying detector settings, used when
    ``arg`` is a video or image (detect once, then the cache)."""
    from .errors import UserError, warn
    from .samples import resolve
    from .detect_cli import settings_from
    settings = settings_from(detector_args) if detector_args is not None else None  # --cache too
    path = resolve(arg)
    if path.is_dir() and not (path / "detections.json").exists() or _is_media(path):
        path = _detections_for_media(path, settings, detector_args)
    elif path.is_dir():
        path = path / "detections.json"
    if not path.exists():
        raise UserError(f"{arg}: no such file (expected a clip directory, detections JSON, or video)")
    from pipeline.detections_cache import load_detections_cached
    det = load_detections_cached(path)  # validated once per file content, then arrays
    video = None
    if det.clip.video:
        video = path.parent / det.clip.video
        if not video.exists():
            raise UserError(f"{path}: clip.video: {video} does not exist")
        if not video.is_file():
            warn(f"{path}: clip.video: {video} is not a file (a directory?); recordings will have no video")
            video = None
    truth_path = path.parent / FILENAME
    truth = None
    if truth_path.exists():
        try:
            truth = load_truth(truth_path)
        except TruthError as exc:  # someone else's truth.json beside the detections: run anyway
            warn(f"{exc}; running without a verdict")
    return ClipInput(path, det, video, truth)


def input_files(clip: ClipInput) -> dict[str, Path | None]:
    """The files a run on ``clip`` reads (an output must not be one of them)."""
    truth = clip.detections_path.parent / FILENAME
    return {"detections": clip.detections_path, "video": clip.video,
            "truth file": truth if truth.exists() else None}


def _is_media(path: Path) -> bool:
    from pipeline.perception.detect import IMAGE_SUFFIXES, VIDEO_SUFFIXES
    return path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES | IMAGE_SUFFIXES


def _detections_for_media(path: Path, settings, detector_args) -> Path:
    """Cached detections of a video/image/folder: those of the given detector
    settings (detecting now if needed), else the one cache entry made from this
    input's current bytes (never merely the newest: the video may have been replaced)."""
    from pipeline.perception.detect import cached_entry
    from .errors import UserError, warn
    from .detect_cli import detect_input
    if settings is not None and settings.has_models:
        return detect_input(path, settings, quiet=getattr(detector_args, "quiet", False))[0]
    unused = _unused_detector_flags(settings)
    if unused:
        raise UserError(f"{path}: {', '.join(unused)} set how to detect, but no model is named to detect "
                        f"with (--objects, --poses, --hands); name one, or drop them to use the cached detections")
    cached = cached_entry(path, note=warn)
    if cached is None:
        raise UserError(f"{path}: no detections of this file's current content; pass --objects MODEL, "
                        f"--poses MODEL and/or --hands MODEL to detect (or run `collabviz detect {path} ...`)")
    return cached


def _unused_detector_flags(settings) -> list[str]:
    """The detector flags given a value other than their default (``--persons 1``)
    when no model is named: the cached detections would silently ignore them."""
    import dataclasses
    from pipeline.params import flag
    if settings is None:
        return []
    defaults = type(settings)()
    return [flag(f) for f in dataclasses.fields(settings)
            if getattr(settings, f.name) != getattr(defaults, f.name)]


def verdict(clip: ClipInput, result) -> Verdict | None:
    """The eval verdict of ``result`` against the clip's truth, or None."""
    if clip.truth is None:
        return None
    from .evaluate import score_clip
    return score_clip(clip.truth, result)
