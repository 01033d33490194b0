"""A clip as the user names it: a directory (video + detections.json [+ truth.json]) or a detections file."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pipeline


@dataclass(frozen=True)
class ClipInput:
    detections_path: Path
    detections: pipeline.Detections
    video: Path | None
    truth: dict | None


def open_clip(arg: str | Path, detector_args=None) -> ClipInput:
    """``detector_args``: parsed CLI flags carrying detector settings, used when
    ``arg`` is a video or image (detect once, then the cache)."""
    from .errors import UserError
    path = Path(arg)
    if path.is_dir() and not (path / "detections.json").exists() or _is_media(path):
        path = _detections_for_media(path, detector_args)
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
    truth_path = path.parent / "truth.json"
    truth = None
    if truth_path.exists():
        try:
            truth = json.loads(truth_path.read_text())
            truth["expected"]
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            raise UserError(f"{truth_path}: not a collabviz.truth file ({exc})") from None
    return ClipInput(path, det, video, truth)


def _is_media(path: Path) -> bool:
    from pipeline.perception.detect import IMAGE_SUFFIXES, VIDEO_SUFFIXES
    return path.is_file() and path.suffix.lower() in VIDEO_SUFFIXES | IMAGE_SUFFIXES


def _detections_for_media(path: Path, detector_args) -> Path:
    """Cached detections of a video/image/folder: those of the given detector
    settings (detecting now if needed), else the newest cached ones."""
    from pipeline.perception.detect import newest_cache
    from .errors import UserError
    from .detect_cli import detect_input, settings_from
    settings = settings_from(detector_args) if detector_args is not None else None
    if settings is not None and (settings.objects or settings.poses):
        return detect_input(path, settings, quiet=getattr(detector_args, "quiet", False))[0]
    cached = newest_cache(path)
    if cached is None:
        raise UserError(f"{path}: no detections yet; run `collabviz detect {path} --objects MODEL "
                        f"--poses MODEL` (or pass --objects/--poses here)")
    return cached


def verdict(clip: ClipInput, result):
    """The eval verdict of ``result`` against the clip's truth, or None."""
    if clip.truth is None:
        return None
    from .evaluate import score_clip
    from .recording import Truth
    score = score_clip(clip.truth, result)
    return Truth(clip.truth.get("caption", ""), [e["tokens"] for e in clip.truth["expected"]],
                 score.correct, score.missing, score.extra)
