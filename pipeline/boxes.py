"""Axis-aligned boxes ``[x1, y1, x2, y2]``: centres, sizes, areas, distances.

Each array function broadcasts over any leading axes (frames, hands,
objects); its ``*_at`` twin does the same arithmetic on one box with plain
floats, for the literal per-frame loops (``reference.py``, the cues'
``measure_at``). The twins use the same operations in the same order, so the
fast path and the reference agree bit for bit.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

Box = Sequence[float]


def centres(boxes: np.ndarray) -> np.ndarray:
    """``[..., 2]`` box centres."""
    return (boxes[..., :2] + boxes[..., 2:]) / 2


def centre_at(box: Box) -> tuple[float, float]:
    return (box[0] + box[2]) / 2, (box[1] + box[3]) / 2


def half_sizes(boxes: np.ndarray) -> np.ndarray:
    """``[..., 2]`` half width and half height (what a centre-based drawing wants)."""
    return (boxes[..., 2:] - boxes[..., :2]) / 2


def areas(boxes: np.ndarray) -> np.ndarray:
    return (boxes[..., 2] - boxes[..., 0]) * (boxes[..., 3] - boxes[..., 1])


def area_at(box: Box) -> float:
    return (box[2] - box[0]) * (box[3] - box[1])


def sizes(boxes: np.ndarray) -> np.ndarray:
    """Side of the square of the box's area: a scale for motions."""
    return np.sqrt(areas(boxes))


def size_at(box: Box) -> float:
    return float(np.sqrt(area_at(box)))


def diagonals(boxes: np.ndarray) -> np.ndarray:
    """Length of each box's diagonal."""
    return np.hypot(boxes[..., 2] - boxes[..., 0], boxes[..., 3] - boxes[..., 1])


def _norm(dx, dy):
    # sqrt of squares rather than hypot: bit-identical to the reference loops
    return np.sqrt(dx * dx + dy * dy)


def centre_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ca, cb = centres(a), centres(b)
    return _norm(ca[..., 0] - cb[..., 0], ca[..., 1] - cb[..., 1])


def centre_distance_at(x: Box, y: Box) -> float:
    dx = (x[0] + x[2]) / 2 - (y[0] + y[2]) / 2
    dy = (x[1] + x[3]) / 2 - (y[1] + y[3]) / 2
    return math.sqrt(dx * dx + dy * dy)


def gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest distance between two boxes; 0 when they overlap.

    A hand holding an object overlaps it, so a gap of 0 is the common case;
    ``geometry.nearest`` breaks such ties by centre distance.
    """
    dx = np.maximum(0.0, np.maximum(a[..., 0], b[..., 0]) - np.minimum(a[..., 2], b[..., 2]))
    dy = np.maximum(0.0, np.maximum(a[..., 1], b[..., 1]) - np.minimum(a[..., 3], b[..., 3]))
    return _norm(dx, dy)


def gap_at(x: Box, y: Box) -> float:
    dx = max(0.0, max(x[0], y[0]) - min(x[2], y[2]))
    dy = max(0.0, max(x[1], y[1]) - min(x[3], y[3]))
    return math.sqrt(dx * dx + dy * dy)


def overlap_fraction(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The fraction of box ``a``'s area that ``b`` covers (0 for an empty ``a``)."""
    ix = np.maximum(0.0, np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]))
    iy = np.maximum(0.0, np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]))
    area = areas(a)
    return np.where(area > 0, ix * iy / np.where(area > 0, area, 1.0), 0.0)


def overlap_fraction_at(x: Box, y: Box) -> float:
    ix = max(0.0, min(x[2], y[2]) - max(x[0], y[0]))
    iy = max(0.0, min(x[3], y[3]) - max(x[1], y[1]))
    area = area_at(x)
    return ix * iy / area if area > 0 else 0.0


#: the box distance measures ``Params.distance`` names
MEASURES = ("gap", "centre")


def box_distance(a: np.ndarray, b: np.ndarray, measure: str) -> np.ndarray:
    if measure == "gap":
        return gaps(a, b)
    if measure == "centre":
        return centre_distance(a, b)
    raise ValueError(f"unknown distance measure {measure!r}")


def box_distance_at(x: Box, y: Box, measure: str) -> float:
    """``box_distance`` of one pair of boxes, as plain arithmetic."""
    if measure == "gap":
        return gap_at(x, y)
    if measure == "centre":
        return centre_distance_at(x, y)
    raise ValueError(f"unknown distance measure {measure!r}")
