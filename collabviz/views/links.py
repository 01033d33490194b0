"""``scene/links/hand_object/{kept,dropped}`` (round 1 of Alg. 1, kept or removed by
K1) and ``scene/links/tool_object/{kept,dropped}`` (round 2, K2): one view each, drawn
in the scene view."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr

from pipeline.detections import Detections
from pipeline.pairing import NONE
from pipeline.result import Result

from ..compat.rerun import line_strip_type
from ..video import frame_index
from .base import Content, View, digest, layer
from .style import DROPPED, person_colour


def _links_columns(start: np.ndarray, end: np.ndarray, mask: np.ndarray, colours: np.ndarray):
    """One two-point line strip per masked (frame, hand), coloured ``colours[hand]``."""
    f_idx, h_idx = np.nonzero(mask)
    strips = np.stack([start[f_idx, h_idx], end[f_idx, h_idx]], axis=1)
    cols = rr.LineStrips2D.columns(strips=_two_point_strips(strips), colors=colours[h_idx])
    return cols.partition(mask.sum(axis=1))


_STRIPS = line_strip_type()


def _two_point_strips(strips: np.ndarray) -> pa.Array:
    """``[n, 2, 2]`` points as the Arrow line-strip array, built directly: the SDK's
    own conversion walks the strips in Python (76 ms for 40,000 links, this 2 ms)."""
    points = pa.FixedSizeListArray.from_arrays(pa.array(strips.reshape(-1), type=pa.float32()),
                                               type=_STRIPS.value_type)
    offsets = pa.array(np.arange(0, 2 * len(strips) + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, points, type=_STRIPS)


def _link_colours(det: Detections) -> tuple[np.ndarray, np.ndarray]:
    """Kept links in their person's colour, dropped ones dimmed, per hand."""
    colours = np.array([(*person_colour(h.person), 255) for h in det.hands], dtype=np.uint8)
    return colours, np.tile(np.array(DROPPED, dtype=np.uint8), (len(det.hands), 1))


def log_hand_links(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Round 1: hand → object, kept (K1) and dropped."""
    det, p = result.detections, result.pairing
    if det.hands and det.tracks:
        _log_round_links(rec, det, f"{root}scene/links/hand_object", det.hand_centre,
                         _object_at(det, p.raw_object), p.raw_object, p.kept_object, radius=2.5)


def log_tool_links(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """Round 2: held tool → the object it acts on, kept (K2) and dropped."""
    det, p = result.detections, result.pairing
    if det.hands and det.tracks:
        _log_round_links(rec, det, f"{root}scene/links/tool_object", _object_at(det, p.kept_object),
                         _object_at(det, p.raw_target), p.raw_target, p.kept_target, radius=2.0)


def _object_at(det: Detections, slots: np.ndarray) -> np.ndarray:
    """``[frame, hand, 2]`` centres of the objects in ``slots`` (any object where -1: masked later)."""
    return det.object_centre[np.arange(det.num_frames)[:, None], np.maximum(slots, 0)]


def _log_round_links(rec: rr.RecordingStream, det: Detections, path: str, start: np.ndarray, end: np.ndarray,
                     raw: np.ndarray, kept: np.ndarray, radius: float) -> None:
    colours, dim = _link_colours(det)
    for name, mask, colour in (("kept", kept != NONE, colours), ("dropped", (raw != NONE) & (kept == NONE), dim)):
        rec.send_columns(f"{path}/{name}", indexes=frame_index(det.num_frames),
                         columns=_links_columns(start, end, mask, colour))
    rec.log(f"{path}/kept", rr.LineStrips2D.from_fields(radii=radius), static=True)
    rec.log(f"{path}/dropped", rr.LineStrips2D.from_fields(radii=1.0), static=True)



def _scene(name: str):
    """The links' entities, wherever the run that logged them put them, in the scene view."""
    return lambda content, roots: [("scene", f"+ /{roots.of(name)}scene/{name}/**")]


def _hand_layers(content: Content):
    p = content.result.pairing
    return [layer("links/hand_object", digest(p.raw_object, p.kept_object), log_hand_links, content.result)]


def _tool_layers(content: Content):
    p = content.result.pairing
    return [layer("links/tool_object", digest(p.kept_object, p.raw_target, p.kept_target), log_tool_links,
                  content.result)]


HAND_LINKS = View("links/hand_object", _hand_layers, _scene("links/hand_object"), compact=True)
TOOL_LINKS = View("links/tool_object", _tool_layers, _scene("links/tool_object"), compact=True)
