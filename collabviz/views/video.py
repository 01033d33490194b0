"""``scene/video``: the clip itself (``collabviz.video``), the same for every run."""

from __future__ import annotations

from ..video import log_video
from .base import Content, View, layer


def _layers(content: Content):
    return [layer("video", None, lambda rec, det, video, root: log_video(rec, det.num_frames, video),
                  content.result.detections, content.video)]


# no blueprint item: the scene view shows everything under scene/
VIEW = View("video", _layers, live="clip", embeds_input=True)   # the asset holds the video's bytes
