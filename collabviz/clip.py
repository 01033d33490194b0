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


def open_clip(arg: str | Path) -> ClipInput:
    from .cli import UserError
    path = Path(arg)
    if path.is_dir():
        path = path / "detections.json"
    if not path.exists():
        raise UserError(f"{arg}: no such file (expected a detections JSON or a clip directory)")
    det = pipeline.load_detections(path)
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


def verdict(clip: ClipInput, result):
    """The eval verdict of ``result`` against the clip's truth, or None."""
    if clip.truth is None:
        return None
    from .evaluate import score_clip
    from .recording import Truth
    score = score_clip(clip.truth, result)
    return Truth(clip.truth.get("caption", ""), [e["tokens"] for e in clip.truth["expected"]],
                 score.correct, score.missing, score.extra)
