"""A tiny scene model: people behind a table, hands and objects on keyframed paths.

A scene is *what really happens* — where every hand and object is, frame by
frame, and which sentences a person watching would write down. Rendering
(``render.py``) and the detector-noise model (``noise.py``) both read it; the
pipeline only ever sees the noisy detections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

Point = tuple[float, float]
PathFn = Callable[[int], Point]

WIDTH, HEIGHT, FPS, FRAMES = 640, 360, 30.0, 100
TABLE_TOP = 228


def path(*keys: tuple[int, float, float]) -> PathFn:
    """Piecewise-linear through (frame, x, y) keys, held constant past the ends."""
    keys = sorted(keys)

    def at(f: int) -> Point:
        if f <= keys[0][0]:
            return keys[0][1], keys[0][2]
        for (f0, x0, y0), (f1, x1, y1) in zip(keys, keys[1:]):
            if f <= f1:
                t = (f - f0) / (f1 - f0) if f1 > f0 else 1.0
                return x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        return keys[-1][1], keys[-1][2]
    return at


def still(x: float, y: float) -> PathFn:
    return lambda f: (x, y)


def wobble(base: PathFn, ax: float, ay: float, period: float, phase: float = 0.0) -> PathFn:
    """A small periodic motion on top of a path (stirring, sawing, spreading)."""
    def at(f: int) -> Point:
        x, y = base(f)
        w = 2 * math.pi * (f / period + phase)
        return x + ax * math.sin(w), y + ay * math.sin(2 * w)
    return at


def follow(target: PathFn, dx: float, dy: float) -> PathFn:
    return lambda f: (target(f)[0] + dx, target(f)[1] + dy)


def switch(*segments: tuple[int, PathFn]) -> PathFn:
    """Use each path from its start frame on: ``switch((0, a), (40, b))``.

    A path given as ``None`` stays where the previous one left off (an object
    put down)."""
    segs = sorted(segments, key=lambda s: s[0])

    def at(f: int) -> Point:
        current = segs[0][1]
        for start, fn in segs:
            if f >= start:
                current = fn if fn is not None else _frozen(current, start - 1)
        return current(f)
    return at


def _frozen(fn: PathFn, frame: int) -> PathFn:
    p = fn(frame)
    return lambda f: p


@dataclass(frozen=True)
class Person:
    index: int
    name: str
    x: float              # body centre on the image
    scale: float = 1.0    # the girl and the boy are smaller
    colour: tuple[int, int, int] = (70, 110, 190)

    @property
    def head(self) -> Point:
        return self.x, TABLE_TOP - 150 * self.scale

    def shoulder(self, side: str) -> Point:
        # the person faces the camera: their right hand is on the image's left
        dx = -30 * self.scale if side == "right" else 30 * self.scale
        return self.x + dx, TABLE_TOP - 95 * self.scale


@dataclass(frozen=True)
class HandTrack:
    person: int
    side: str
    at: PathFn
    behind: bool = False  # drawn behind the objects (clip (l): near the bowl, not on it)


@dataclass(frozen=True)
class Thing:
    track: int
    label: str
    size: tuple[float, float]
    at: PathFn            # centre
    colour: tuple[int, int, int]
    shape: str = "rect"   # rect | ellipse | pot | utensil | bottle
    tilt: Callable[[int], float] = lambda f: 0.0  # degrees, for pouring

    def box(self, f: int) -> tuple[float, float, float, float]:
        (cx, cy), (w, h) = self.at(f), self.size
        a = math.radians(self.tilt(f))
        bw = abs(w * math.cos(a)) + abs(h * math.sin(a))
        bh = abs(w * math.sin(a)) + abs(h * math.cos(a))
        return cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2


@dataclass(frozen=True)
class Expected:
    """One sentence a careful human would write for the clip."""

    tokens: tuple[str, ...]
    actions: tuple[str, ...] = ()  # allowed actions for the action slot ("" tokens: none)


@dataclass(frozen=True)
class Scene:
    key: str                       # "a" .. "l"
    slug: str
    caption: str
    category: str                  # Zhang et al. Table 1 row (or the failure)
    people: Sequence[Person]
    hands: Sequence[HandTrack]
    things: Sequence[Thing]
    expected: Sequence[Expected]
    failure: str | None = None     # why the paper's system fails on it
    frames: int = FRAMES
    notes: Sequence[str] = field(default_factory=tuple)

    @property
    def name(self) -> str:
        return f"{self.key}-{self.slug}"
