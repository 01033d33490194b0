"""``cues/<cue>/<hand>``: each contact cue's value (``pipeline/cues/``), per hand.

No view shows them (the streams panel lists them) and they are a live run's bulk
(~3 MB each at 18,000 frames): a live run sends, after its layout, only the cues
switched on but the papers' distances (the distance view shows those); an export
holds every cue, switched on or not."""

from __future__ import annotations

import rerun as rr

from pipeline import cues as cue_registry
from pipeline.result import Result

from .base import Content, View, digest, layer
from .series import log_hand_series


def log_cue(rec: rr.RecordingStream, result: Result, name: str, root: str = "") -> None:
    """One cue's values, one series per hand."""
    log_hand_series(rec, result.detections, f"{root}cues/{name}", result.pairing.cues[name])


def _layers(content: Content):
    cues, params = content.result.pairing.cues, content.result.params
    if content.live:
        names = [c.name for c in cue_registry.CUES
                 if c.active(params) and c.name not in ("distance", "tool_distance")]
    else:
        names = list(cues)
    return [layer(f"cues/{name}", digest(cues[name]), log_cue, content.result, name) for name in names]


VIEW = View("cues", _layers, live="after")
