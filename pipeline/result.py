"""The result of one run, with every intermediate, and its JSON form.

Arrays stay arrays (the viewer logs them as columns); the per-frame JSON lists
are built only when asked for.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .actions import ActionModel
from .atomic import write_text_atomic
from .detections import Detections
from .interactions import Found, Interaction
from .pairing import NONE, Pairing
from .params import Params
from . import runs
from .sentences import Sentence, Told
from .types import GRASP_TYPES

FORMAT = "collabviz.result"
VERSION = 1


@dataclass(frozen=True)
class OwnershipSpan:
    start: int
    end: int  # inclusive
    hand: str


@dataclass(eq=False)
class Result:
    params: Params
    detections: Detections
    pairing: Pairing
    interactions: list[Interaction]
    sentences: list[Sentence]
    actions: ActionModel
    timings: dict[str, float] = field(default_factory=dict)
    #: Alg. 2's masks and runs (``interactions.detect``), None from stages that keep none
    found: Found | None = None
    #: what sentence construction made of each interaction (``sentences.compose``)
    told: list[Told] | None = None

    @cached_property
    def holders(self) -> np.ndarray:
        """``[frame, track]`` bitmask of the hand slots holding each track."""
        return holders(self.pairing.kept_object, len(self.detections.tracks))

    @cached_property
    def ownership(self) -> dict[int, list[OwnershipSpan]]:
        """Per track id, the runs of frames in which each hand holds it (kept round 1)."""
        return ownership(self.detections, self.pairing.kept_object)

    def frames(self) -> list[dict[str, Any]]:
        det, p = self.detections, self.pairing
        out = []
        listed = det.listed_frames if det.listed_frames is not None else np.arange(det.num_frames)
        for f in listed.tolist():
            ho = [{"hand": det.hands[h].token, "object": det.tracks[o],
                   "kept": bool(p.kept_object[f, h] == o)}
                  for h, o in enumerate(p.raw_object[f].tolist()) if o != NONE]
            to = [{"hand": det.hands[h].token, "tool": det.tracks[p.kept_object[f, h]],
                   "object": det.tracks[o], "kept": bool(p.kept_target[f, h] == o)}
                  for h, o in enumerate(p.raw_target[f].tolist()) if o != NONE]
            out.append({"index": f, "hand_object": ho, "tool_object": to})
        return out

    def sentence_dicts(self) -> list[dict[str, Any]]:
        out = []
        for s in self.sentences:
            d: dict[str, Any] = {
                "kind": s.kind.value, "tokens": list(s.tokens), "start": s.start, "end": s.end,
                "hands": [h.token for h in s.hands], "tool": s.tool, "object": s.target,
                "beliefs": {str(t): _top(self.detections.labels, b) for t, b in s.beliefs.items()},
                "action_probs": ({} if s.action_probs is None else
                                 {a: round(float(p), 6) for a, p in zip(self.actions.actions, s.action_probs)}),
            }
            if s.grasps:
                d["grasps"] = {h: {g: round(float(p), 6) for g, p in zip(GRASP_TYPES, v)}
                               for h, v in s.grasps.items()}
            if s.parse is not None:
                d.update(grammar=s.parse.grammar, parse_tokens=list(s.parse_tokens),
                         tree=s.parse.bracketed, log_prob=s.parse.log_prob,
                         commands=list(s.parse.commands))
            else:
                d.update(tree=None, log_prob=None, commands=[], parse_error=s.parse_error)
            out.append(d)
        return out

    def to_dict(self) -> dict[str, Any]:
        det = self.detections
        return {
            "format": FORMAT, "version": VERSION,
            "clip": {"name": det.clip.name, "num_frames": det.num_frames, "source": det.source},
            "params": self.params.to_dict(),
            "labels": list(det.labels),
            "frames": self.frames(),
            "ownership": {str(t): [{"start": s.start, "end": s.end, "hand": s.hand} for s in spans]
                          for t, spans in self.ownership.items()},
            "beliefs": {str(det.tracks[t]): _top(det.labels, self.pairing.belief[t])
                        for t in range(len(det.tracks)) if self.pairing.paired_track[t]},
            "sentences": self.sentence_dicts(),
        }

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    def save_json(self, path: str | Path) -> None:
        write_text_atomic(Path(path), self.to_json(indent=1))


def _top(labels, belief, n: int = 5) -> dict[str, float]:
    order = np.argsort(-belief, kind="stable")[:n]
    return {labels[i]: round(float(belief[i]), 6) for i in order if belief[i] > 0}


def holders(kept_object: np.ndarray, num_tracks: int) -> np.ndarray:
    """Who holds what: ``[frame, track]`` bitmask of the hand slots holding
    each track in the kept round-1 pairs (bit h: hand slot h)."""
    F, H = kept_object.shape
    bits = 1 << np.arange(H, dtype=np.int64)
    return np.einsum("fht,h->ft", kept_object[:, :, None] == np.arange(num_tracks), bits)


def ownership(det: Detections, kept_object: np.ndarray) -> dict[int, list[OwnershipSpan]]:
    """Per track id, the runs of frames in which each hand holds it."""
    codes = holders(kept_object, len(det.tracks))
    spans: dict[int, list[OwnershipSpan]] = {}
    for t, track in enumerate(det.tracks):
        for h, hand in enumerate(det.hands):
            spans_h = [OwnershipSpan(s, e, hand.token) for s, e in runs.spans((codes[:, t] >> h) & 1)]
            if spans_h:
                spans.setdefault(track, []).extend(spans_h)
    return {t: sorted(v, key=lambda x: (x.start, x.hand)) for t, v in sorted(spans.items())}
