"""What a cue is: a named measurement between anchors and objects, and a rule on it.

A *cue* is one piece of evidence that a hand touches an object (round 1 of
Alg. 1) or that a held tool acts on another object (round 2). It has

* ``measure``: the value at many (frame, anchor, object) cells at once,
  vectorised (``Cells``; NaN: no evidence);
* ``measure_at``: the same value for one frame, anchor and object, written as
  a literal loop over frames (``pipeline/reference.py`` runs it; the property
  test checks both agree);
* ``admits``: which values allow the link — elementwise on floats or arrays,
  so the fast path and the reference share only this one-line rule;
* ``params``: its knobs, declared beside it and collected into
  ``pipeline.Params`` (flags, TOML keys and panel controls follow).

A link is possible only where every active cue admits it; among the possible
objects the nearest (by the configured box distance) is chosen.
Anchors are the hands in round 1 and the object tracks (the held tools) in
round 2, so windowed cues follow one physical box over time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..boxes import Box

#: one track over time for the literal loops: a box per frame, None where absent
Track = Sequence["Box | None"]


class HandTrack(list):
    """A hand's track for the literal loops (round 1's anchor): its box per
    frame, None where absent, and ``contact``: the contact state its detector
    reported per frame (an index into ``types.CONTACT_STATES``, None where none)."""

    def __init__(self, boxes: Sequence["Box | None"], contact: Sequence[int | None]):
        super().__init__(boxes)
        self.contact = list(contact)


@dataclass(frozen=True)
class Knob:
    """A parameter of a cue; becomes a ``pipeline.Params`` field."""

    type: type
    default: Any
    help: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    step: float | None = None
    choices: tuple[str, ...] | None = None
    #: ``pairing`` for a knob only the cue's ``admits``/``active`` read (its values do not
    #: change with it: memos of measured values ignore it); ``measure`` when ``measure`` reads it
    first_read_by: str = "measure"


@dataclass(frozen=True, eq=False)
class Pairs:
    """Anchors ``[frame, anchor, 4]`` and objects ``[frame, object, 4]`` over time;
    ``anchor_contact`` ``[frame, anchor]``: the contact state a detector gave each
    anchor (round 1's hands: ``Detections.hand_contact``), None when it gave none."""

    anchor: np.ndarray
    anchor_ok: np.ndarray
    other: np.ndarray
    other_ok: np.ndarray
    diagonal: float
    fps: float
    anchor_contact: np.ndarray | None = None
    _padded: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def num_frames(self) -> int:
        return self.anchor.shape[0]

    def padded(self, pad: int) -> tuple[np.ndarray, np.ndarray]:
        """Anchor and object boxes as ``[(frame + pad) * slot, 4]`` rows, NaN where
        absent, with ``pad`` NaN frames before and after: a window's frames are
        then plain offsets into one array (computed once per pad; the two newest
        pads are kept: a memo re-uses one ``Pairs`` across every window tried)."""
        if pad in self._padded:
            self._padded[pad] = self._padded.pop(pad)  # newest last
        else:
            def flat(boxes, ok):
                F, S = ok.shape
                out = np.full((F + 2 * pad, S, 4), np.nan)
                out[pad:pad + F] = np.where(ok[:, :, None], boxes, np.nan)
                return out.reshape(-1, 4)
            self._padded[pad] = (flat(self.anchor, self.anchor_ok), flat(self.other, self.other_ok))
            while len(self._padded) > 2:
                self._padded.pop(next(iter(self._padded)))
        return self._padded[pad]


@dataclass(frozen=True, eq=False)
class Cells:
    """The (frame, anchor, object) cells a cue is measured at, as index arrays.

    Cues are measured only where they can matter (candidates the earlier
    cues still admit, and the links reported), not on the whole
    ``[frame, anchor, object]`` tensor: windowed cues stay cheap on long clips.
    """

    pairs: Pairs
    f: np.ndarray
    a: np.ndarray
    t: np.ndarray

    def __len__(self) -> int:
        return len(self.f)

    def subset(self, keep: np.ndarray) -> "Cells":
        return Cells(self.pairs, self.f[keep], self.a[keep], self.t[keep])

    def at(self, k: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Anchor boxes, object boxes ``[N, 4]`` at frame f + k, and whether both are there."""
        p = self.pairs
        F, A, T = p.num_frames, p.anchor.shape[1], p.other.shape[1]
        g = self.f + k
        inside = (g >= 0) & (g < F)
        g = np.minimum(np.maximum(g, 0), max(F - 1, 0))
        ia, it = g * A + self.a, g * T + self.t  # flat indices: one gather per array
        ok = inside & p.anchor_ok.reshape(-1).take(ia) & p.other_ok.reshape(-1).take(it)
        return p.anchor.reshape(-1, 4).take(ia, axis=0), p.other.reshape(-1, 4).take(it, axis=0), ok


@dataclass(frozen=True)
class Cue:
    name: str
    round: int
    summary: str
    measure: Callable[[Cells, Any], np.ndarray]
    measure_at: Callable[[Track, Track, int, Any, float, float], float]
    admits: Callable[[Any, Any], Any]
    active: Callable[[Any], bool] = lambda params: True
    params: dict[str, Knob] = field(default_factory=dict)
    #: measured over a window of frames: worth remembering per cell across runs
    #: (``pipeline.memo``); a per-frame cue is quicker measured than looked up
    windowed: bool = False
    #: a categorical cue: its values are indices into these names (shown by name, not as numbers)
    states: tuple[str, ...] | None = None
    #: the round's distance threshold: the pairing knows its verdict from the candidates'
    #: distances alone (a cell beyond its reach is refused by it without measuring)
    gate: bool = False
    #: ``along(cells, params, name, values)``: ``measure`` at each of ``values`` of knob
    #: ``name`` in one pass (a list of arrays, as ``measure`` gives), or None when the cue
    #: has no such pass for that knob (a sweep then measures value by value)
    along: Callable[[Cells, Any, str, Sequence], list | None] | None = None


# ---- admission rules: a knob's value as the bound (floats or arrays alike) ----

def at_most(knob: str):
    """Admit values up to ``params.<knob>``."""
    def admits(value, params):
        return value <= getattr(params, knob)
    return admits


def at_least(knob: str, unknown_admits: bool = False):
    """Admit values of at least ``params.<knob>``; with ``unknown_admits``, NaN
    (the cue has no evidence either way) admits too."""
    def admits(value, params):
        ok = value >= getattr(params, knob)
        return (np.isnan(value) | ok) if unknown_admits else ok
    return admits


# ---- helpers shared by cues (vectorised and literal versions side by side) ----

def window_frames(seconds: float, fps: float) -> int:
    """A time window in frames (at least 1 unless ``seconds`` is 0)."""
    return 0 if seconds <= 0 else max(1, int(round(seconds * fps)))


def window_extents(cells: "Cells", windows, coords) -> dict[int, np.ndarray]:
    """How far ``coords(anchor_boxes, object_boxes)`` ``[N, D]`` ranges over
    frames f - w .. f + w where both boxes are present, for each window w of
    ``windows``: the length of the vector of per-coordinate ranges (max - min).
    0 with one frame; NaN where the cell's own frame lacks a box.

    One pass for all the windows: the frames at distance
    k are folded into the running ranges once, and each window's extent is read off
    when k reaches it (a sweep of a window knob costs one widest window, not the sum
    of all; min and max do not depend on the order frames are folded in)."""
    p = cells.pairs
    A, T = p.anchor.shape[1], p.other.shape[1]
    widest = max(windows)
    anchors, others = p.padded(widest)
    ia, it = (cells.f + widest) * A + cells.a, (cells.f + widest) * T + cells.t

    def values(k):
        a, b = anchors.take(ia + k * A, axis=0), others.take(it + k * T, axis=0)
        v = coords(a, b)
        return np.where((np.isnan(a[:, :1]) | np.isnan(b[:, :1])), np.nan, v)  # both must be there
    here = values(0)
    low, high = here.copy(), here.copy()
    wanted, out = set(windows), {}
    for k in range(widest + 1):
        for offset in ((-k, k) if k else ()):
            v = values(offset)
            np.fmin(low, v, out=low)   # fmin/fmax skip NaN: absent frames do not count
            np.fmax(high, v, out=high)
        if k in wanted:
            r = high - low
            total = r[:, 0] * r[:, 0]
            for d in range(1, r.shape[1]):
                total = total + r[:, d] * r[:, d]
            out[k] = np.where(np.isnan(here[:, 0]), np.nan, np.sqrt(total))
    return out


def window_extent_at(a: Track, b: Track, f: int, window: int, coords) -> float:
    """``window_extents`` at one window for one cell, as a literal loop."""
    if a[f] is None or b[f] is None:
        return float("nan")
    here = coords(a[f], b[f])
    low, high = list(here), list(here)
    for g in range(f - window, f + window + 1):
        if 0 <= g < len(a) and a[g] is not None and b[g] is not None:
            for d, v in enumerate(coords(a[g], b[g])):
                low[d] = min(low[d], v)
                high[d] = max(high[d], v)
    r = [h - lo for h, lo in zip(high, low)]
    total = r[0] * r[0]
    for d in range(1, len(r)):
        total = total + r[d] * r[d]
    return float(np.sqrt(total))
