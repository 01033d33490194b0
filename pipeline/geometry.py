"""The nearest candidate along an axis; box distances themselves are ``pipeline.boxes``."""

from __future__ import annotations

import numpy as np

from .boxes import box_distance, centre_distance, gaps as gap_distance  # noqa: F401 (the older names)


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
