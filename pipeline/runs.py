"""Runs of consecutive frames: the K and q filters of Alg. 1 and 2 count them.

``run_lengths`` labels every cell of a ``[frame, column]`` table with the
length of its run of equal values (what the stages filter on);
``spans``/``lengths`` list the runs of True in one boolean vector (what the
evidence, the ownership spans and the contact evaluation report).
"""

from __future__ import annotations

import numpy as np


def run_lengths(values: np.ndarray) -> np.ndarray:
    """For each cell of ``[frame, column]``, the length of its run of equal values."""
    F, N = values.shape
    if F == 0 or N == 0:
        return np.zeros_like(values)
    flat = values.T.reshape(-1)
    starts = np.ones(flat.shape, dtype=bool)
    starts[1:] = flat[1:] != flat[:-1]
    starts[::F] = True
    run_id = np.cumsum(starts) - 1
    return np.bincount(run_id)[run_id].reshape(N, F).T


def spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) frame of each run of True in a boolean vector."""
    edges = np.flatnonzero(np.diff(np.concatenate([[False], np.asarray(mask, dtype=bool), [False]]).astype(np.int8)))
    return list(zip(edges[::2].tolist(), (edges[1::2] - 1).tolist()))


def lengths(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a boolean vector."""
    return [last - first + 1 for first, last in spans(mask)]
