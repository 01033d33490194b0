"""``ownership/<label>_<track>``: which hand holds each object, frame by frame."""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.result import Result

from ..video import TIMELINE
from .base import Content, Roots, View, digest, layer
from .style import person_colour, rgba


def log_ownership(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    """One lane per object: the hand(s) holding it, set only where it changes."""
    det = result.detections
    hand_tokens = [h.token for h in det.hands]
    for t, track in enumerate(det.tracks):
        codes = result.holders[:, t]
        if not np.any(codes):
            continue
        change = np.flatnonzero(np.diff(codes, prepend=-1))
        state = {int(c): "+".join(tok for h, tok in enumerate(hand_tokens) if c >> h & 1)
                 for c in np.unique(codes[change])}
        held = sorted(c for c in state if c)
        first_hand = [det.hands[int(c & -c).bit_length() - 1] for c in held]  # lowest set bit
        label = result.pairing.label(det.labels, t)
        path = f"{root}ownership/{label.replace(' ', '_')}_{track}"
        rec.log(path, rr.StateConfiguration(
            values=[state[c] for c in held], labels=[state[c] for c in held],
            colors=np.array([rgba(person_colour(h.person)) for h in first_hand], dtype=np.uint32)),
            static=True)
        rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=change)],
                         columns=rr.StateChange.columns(state=[state[int(c)] for c in codes[change]]))


def _layers(content: Content):
    result = content.result
    labels = result.pairing.top_labels
    return [layer("ownership", digest(result.holders, labels), log_ownership, result)]


def _parts(content: Content, roots: Roots):
    return [("pairing", rrb.StateTimelineView(origin=f"{roots.of('ownership')}ownership", name="who holds what"))]


VIEW = View("ownership", _layers, _parts, compact=True)
