"""Where the kept links change: the frames a timeline marks, and what changed there."""

from __future__ import annotations

import numpy as np

from ..pairing import NONE
from ..result import Result
from .context import Names


def link_change_frames(result: Result) -> np.ndarray:
    """Frames at which any kept link (round 1 or round 2) was made or dropped."""
    p = result.pairing
    if not p.kept_object.size:
        return np.zeros(0, dtype=int)
    links = np.concatenate([p.kept_object, p.kept_target], axis=1)
    changed = np.any(links[1:] != links[:-1], axis=1)
    first = np.any(links[:1] != NONE, axis=1)
    return np.flatnonzero(np.concatenate([first, changed]))


def link_changes(result: Result, frame: int) -> list[str]:
    """What changed at ``frame`` (one of ``link_change_frames``): each kept link made or
    dropped there, as ``"LH_P1 took bowl_6"`` / ``"spoon_2 let go of pot_1"``."""
    p, names = result.pairing, Names(result)
    out = []
    for kept, verb_on, verb_off, first in ((p.kept_object, "took", "let go of", None),
                                           (p.kept_target, "reached", "left", p.kept_object)):
        for h, token in enumerate(names.hand_tokens):
            now = int(kept[frame, h])
            before = int(kept[frame - 1, h]) if frame > 0 else NONE
            if now == before:
                continue

            def who(f: int) -> str:   # round 2's subject is the tool the hand held at that frame
                return token if first is None else names.obj(int(first[f, h]))
            if before != NONE:
                out.append(f"{who(frame - 1)} {verb_off} {names.obj(before)}")
            if now != NONE:
                out.append(f"{who(frame)} {verb_on} {names.obj(now)}")
    return out
