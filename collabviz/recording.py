"""Every stage of a run as one Rerun recording, built from the view registry.

Entity tree (one module per view in ``collabviz/views/``, listed in the order
of ``views.VIEWS``):

    scene/video                         the clip (AssetVideo + frame references, or JPEG frames)
    scene/hands, scene/objects          per-frame boxes, labelled (scene/labels: their placed names)
    scene/persons                       person boxes, when the detections carry them (real video)
    scene/hands/<hand>/keypoints        a hand detector's 21 landmarks as a skeleton (views/keypoints.py)
    scene/links/hand_object/{kept,dropped}   round 1 pairs (Alg. 1), kept vs removed by K1
    scene/links/tool_object/{kept,dropped}   round 2 pairs, kept vs removed by K2
    ownership/<label>_<track>           which hand holds each object, frame by frame
    distance/{hand_object,tool_object}/<hand>, .../threshold   nearest-object distance
    cues/<cue>/<hand>                   each contact cue's value (pipeline/cues/), per hand
    sentences/lanes/<n>                 each sentence's frame span on the timeline
    sentences/events                    a log line at each sentence's start
    sentences/<n>/tree, /actions, /summary   parse tree, eq. (1) distribution, text
    sentences/<n>/explain               the chain of evidence (pipeline.explain), one text document
    run/missing                         each expected sentence the run lacks: the stage that rejected it
    run/params, run/verdict             this run's parameters; truth and verdict
    sweep/<param>, sweep/summary        the panel's sweep, when the caller passes one

Per-frame data goes out with ``send_columns``: one call per entity for the
whole clip. Frame ``f`` is the ``frame`` sequence timeline; an empty batch
at a frame clears what the previous frame showed.

This module writes one-run recordings (``log_result``, ``write_rrd``); the live
tuning session (``session.py``) iterates the same registry into one recording
per clip. Nothing here reads process state: what a recording holds is what the
caller passes (``views.Content``).
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr

from pipeline.atomic import atomic_path
from pipeline.result import Result

from .layout import APP_ID, blueprint
from .truth import Verdict
from .views.base import Content
from .views.registry import VIEWS
from .views.sweep import SweepBands

# each name has one home: the views' own names (lane_rows, tree_layout, the colours,
# log_focus, Content, Roots) are imported from their view modules, the layout's from layout
__all__ = ("clip_chunks", "log_content", "log_result", "new_recording", "rrd_bytes", "write_rrd")


def new_recording(name: str) -> rr.RecordingStream:
    """A fresh recording per run: Rerun's Clear is not retroactive, so a re-run
    with new parameters must not share a recording with the old one."""
    import uuid
    rec = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()), send_properties=False)
    rec.set_log_time_enabled(False)  # the frame timeline is the only clock that means anything here
    rec.send_recording_name(name)
    return rec


def log_content(rec: rr.RecordingStream, content: Content) -> None:
    """Every view's layers, at the top: one complete, self-contained recording."""
    for view in VIEWS:
        for layer in view.layers(content):
            layer.log(rec, "")


def log_result(rec: rr.RecordingStream, result: Result, video: Path | None = None,
               truth: Verdict | None = None, sweep: SweepBands | None = None) -> None:
    """One complete, self-contained recording of a run (with ``sweep``, the panel's sweep of it)."""
    log_content(rec, Content(result, truth, video, sweep))


def clip_chunks(content: Content, embeds_input: bool | None = None) -> list:
    """The views no parameter changes (``live == "clip"``: the video and the boxes) as
    Rerun chunks, built once and sent to any number of recordings with ``send_chunks``
    (18,000 frames: 0.1 s to send, against 1.3 s to build the box columns again).
    ``embeds_input`` True or False: only the views that do or do not embed an input
    file (``View.embeds_input``; ``chunk_cache`` keeps the others on disk)."""
    import tempfile
    from rerun.chunk import RrdReader
    with tempfile.TemporaryDirectory(prefix="collabviz-clip-") as tmp:
        path = Path(tmp) / "clip.rrd"
        rec = rr.RecordingStream(APP_ID, send_properties=False)
        rec.set_log_time_enabled(False)
        rec.save(path)
        for view in VIEWS:
            if view.live == "clip" and embeds_input in (None, view.embeds_input):
                for layer in view.layers(content):
                    layer.log(rec, "")
        rec.flush()
        rec.disconnect()
        reader = RrdReader(str(path))
        return reader.store().stream().to_chunks() if reader.recordings() else []   # none: nothing logged (no video)


def rrd_bytes(result: Result, video: Path | None = None, truth: Verdict | None = None,
              sweep: SweepBands | None = None) -> bytes:
    """The recording as ``.rrd`` bytes, encoded in memory.

    Python, not Rerun's file sink, then writes them: that sink reports a full
    disk only as "File-writer thread shut down prematurely" on stderr and then
    stalls for seconds, where a Python write is an OSError naming the file."""
    content = Content(result, truth, video, sweep)
    rec = new_recording(result.detections.clip.name)
    stream = rec.binary_stream()
    # active as well as default: in the stream the recording comes first, and a viewer that
    # has already laid it out by its own heuristics does not switch to a later default
    rec.send_blueprint(blueprint(content), make_active=True, make_default=True)
    log_content(rec, content)
    data = stream.read(flush=True)
    rec.disconnect()
    return data or b""


def write_rrd(result: Result, path: Path, video: Path | None = None, truth: Verdict | None = None,
              sweep: SweepBands | None = None) -> Path:
    """Write the recording headless, atomically (temporary file, then rename)."""
    path = Path(path)
    data = rrd_bytes(result, video, truth, sweep)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path
