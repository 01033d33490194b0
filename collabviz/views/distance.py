"""``distance/{hand_object,tool_object}/<hand>`` and ``.../threshold``: each round's
nearest-object distance per hand, against its threshold, in one plot."""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.result import Result

from ..video import TIMELINE
from .base import Content, Roots, View, digest, layer
from .series import log_hand_series

DISTANCE_BRANCHES = ("hand_object", "tool_object")


def branch_distances(result: Result, branch: str) -> tuple[np.ndarray, float]:
    """``[frame, hand]`` nearest-object distances (pixels) of one round, and its threshold."""
    p, params = result.pairing, result.params
    if branch == "hand_object":
        return p.hand_distance, params.hand_object_threshold
    return p.tool_distance, params.tool_object_threshold


def log_distance_branch(rec: rr.RecordingStream, result: Result, branch: str, root: str = "") -> None:
    """Each hand's (round 2: held tool's) nearest-object distance, in frame-diagonal
    units like the thresholds, with the threshold drawn as a line."""
    det = result.detections
    F, diag = det.num_frames, det.clip.diagonal
    distances, threshold = branch_distances(result, branch)
    log_hand_series(rec, det, f"{root}distance/{branch}", distances / diag)
    path = f"{root}distance/{branch}/threshold"
    rec.log(path, rr.SeriesLines(colors=[(255, 255, 255)], names=["threshold"], widths=[1.0]), static=True)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=[0, max(F - 1, 0)])],
                     columns=rr.Scalars.columns(scalars=[threshold, threshold]))


def _layers(content: Content):
    out = []
    for branch in DISTANCE_BRANCHES:
        distances, threshold = branch_distances(content.result, branch)
        out.append(layer(f"distance/{branch}", digest(distances, float(threshold)),
                         log_distance_branch, content.result, branch))
    return out


def _axis_top(params) -> float:
    return max(0.05, 4 * max(params.hand_object_threshold, params.tool_object_threshold))


def _parts(content: Content, roots: Roots):
    where = dict(origin="distance") if not roots.live else \
        dict(origin="/", contents=[f"+ /{roots.of(f'distance/{b}')}distance/{b}/**" for b in DISTANCE_BRANCHES])
    return [("pairing", rrb.TimeSeriesView(name="distance to nearest object (× diagonal)",
                                           # zoomed on the thresholds: far-away hands would flatten them
                                           axis_y=rrb.ScalarAxis(range=(0.0, _axis_top(content.result.params))),
                                           # a legend of 4-8 lines covers a third of a short plot; hover names each line
                                           plot_legend=rrb.PlotLegend(visible=False),
                                           **where))]


VIEW = View("distance", _layers, _parts, compact=True)
