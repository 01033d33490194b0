"""A run as named layers, each with a key equal exactly when the layer would
log the same entities: what the live session re-uses across runs.

A panel change moves a few things and leaves the rest. A threshold change
re-pairs, but round 1's nearest-object distances and the cue values of the
same links stay; a K1 change leaves the tool links of most frames but not the
hand links; a q change leaves every pairing layer. Keyed per layer, a run
sends only the layers whose key the recording has not seen, and the
blueprint points every view at the root that holds its layer
(``recording.Roots``). Keys are digests of exactly the arrays a layer's log
function reads, so an equal key means equal entities.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Callable, Hashable

import numpy as np
import rerun as rr

from pipeline import cues as cue_registry
from pipeline.result import Result

from . import recording as rec_mod


@dataclass(frozen=True)
class Layer:
    name: str
    key: Hashable
    log: Callable[[rr.RecordingStream, str], None]  # logs the layer under a root


def layer(name: str, key: Hashable, log: Callable, *args) -> Layer:
    """A layer logged by ``log(rec, *args, root)``."""
    return Layer(name, key, lambda rec, root: log(rec, *args, root))


def digest(*parts) -> bytes:
    h = hashlib.sha1(usedforsecurity=False)  # the fastest digest here (2x blake2b)
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(repr((part.shape, part.dtype.str)).encode())
            h.update(np.ascontiguousarray(_narrow(part)).tobytes())
        else:
            h.update(repr(part).encode())
    return h.digest()


def _narrow(a: np.ndarray) -> np.ndarray:
    """Slot indices (-1 .. a few dozen) as int16: a quarter of the bytes to hash."""
    if a.dtype.kind == "i" and a.itemsize > 2 and a.size and -32768 <= a.min() and a.max() <= 32767:
        return a.astype(np.int16)
    return a


def pairing_layers(result: Result) -> list[Layer]:
    """What Alg. 1 decides and the views show: links, ownership, distances."""
    p, det = result.pairing, result.detections
    labels = p.belief.argmax(axis=1) if len(det.tracks) else np.empty(0, dtype=int)
    out = [layer("links/hand_object", digest(p.raw_object, p.kept_object), rec_mod.log_hand_links, result),
           layer("links/tool_object", digest(p.kept_object, p.raw_target, p.kept_target),
                 rec_mod.log_tool_links, result),
           layer("ownership", digest(result.holders, labels), rec_mod.log_ownership, result)]
    for branch in rec_mod.DISTANCE_BRANCHES:
        distances, threshold = rec_mod.branch_distances(result, branch)
        out.append(layer(f"distance/{branch}", digest(distances, float(threshold)),
                         rec_mod.log_distance_branch, result, branch))
    return out


def cue_layers(result: Result) -> list[Layer]:
    """What each contact cue that is switched on saw, but the papers' distances
    (the distance views show those). No view shows cues (the streams panel
    lists them) and they are a live run's bulk (~3 MB each at 18,000 frames),
    so a live run sends only these; an export holds every cue."""
    cues, params = result.pairing.cues, result.params
    shown = [c.name for c in cue_registry.CUES if c.active(params) and c.name not in ("distance", "tool_distance")]
    return [layer(f"cues/{name}", digest(cues[name]), rec_mod.log_cue, result, name) for name in shown]


def sentence_layers(result: Result, sentence_tabs: int, wrong=()) -> list[Layer]:
    """The timeline rows of every sentence (red where ``wrong``: not in the truth), and
    the first ``sentence_tabs`` sentences' trees, bars and summaries."""
    out = [layer(f"lanes/{row.row}", row, rec_mod.log_lane_row, row)
           for row in rec_mod.lane_rows(result.sentences, wrong)]
    for n, s in enumerate(result.sentences[:sentence_tabs], 1):
        view = rec_mod.sentence_view(n, s, result.actions.actions)
        out.append(layer(f"sentence/{n}", view, rec_mod.log_sentence_details, view))
    return out
