"""Box distances, broadcast over any leading axes (frames, hands, objects)."""

from __future__ import annotations

import numpy as np


def centre_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ca = (a[..., :2] + a[..., 2:]) / 2
    cb = (b[..., :2] + b[..., 2:]) / 2
    return _norm(ca[..., 0] - cb[..., 0], ca[..., 1] - cb[..., 1])


def _norm(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    # sqrt of squares rather than hypot: bit-identical to the reference loops
    return np.sqrt(dx * dx + dy * dy)


def gap_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest distance between two axis-aligned boxes; 0 when they overlap.

    A hand holding an object overlaps it, so a gap of 0 is the common case;
    ``nearest`` breaks such ties by centre distance.
    """
    dx = np.maximum(0.0, np.maximum(a[..., 0], b[..., 0]) - np.minimum(a[..., 2], b[..., 2]))
    dy = np.maximum(0.0, np.maximum(a[..., 1], b[..., 1]) - np.minimum(a[..., 3], b[..., 3]))
    return _norm(dx, dy)


def box_distance(a: np.ndarray, b: np.ndarray, measure: str) -> np.ndarray:
    if measure == "gap":
        return gap_distance(a, b)
    if measure == "centre":
        return centre_distance(a, b)
    raise ValueError(f"unknown distance measure {measure!r}")


def nearest(primary: np.ndarray, tiebreak: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest candidate along the last axis, -1 if none within threshold.

    Candidates are compared by ``primary``; equal primaries (overlapping boxes
    under the gap measure) by ``tiebreak``, then by lowest index. NaN means
    "not a candidate". Also returns the nearest primary distance (NaN if none).
    """
    p = np.where(np.isnan(primary), np.inf, primary)
    best = p.min(axis=-1, keepdims=True) if p.shape[-1] else np.full(p.shape[:-1] + (1,), np.inf)
    tied = np.where(p == best, np.where(np.isnan(tiebreak), np.inf, tiebreak), np.inf)
    index = tied.argmin(axis=-1) if p.shape[-1] else np.zeros(p.shape[:-1], dtype=int)
    best = best[..., 0]
    index = np.where(np.isfinite(best) & (best <= threshold), index, -1)
    return index, np.where(np.isfinite(best), best, np.nan)
