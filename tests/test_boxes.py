"""pipeline.boxes: each array function equals its scalar twin bit for bit; pipeline.runs agrees with itself."""

import numpy as np
from hypothesis import given, settings, strategies as st

from pipeline import boxes, runs

coord = st.floats(-2000, 2000, allow_nan=False, width=64)
box = st.tuples(coord, coord, st.floats(0, 500), st.floats(0, 500)).map(
    lambda b: (b[0], b[1], b[0] + b[2], b[1] + b[3]))


@settings(max_examples=200, deadline=None)
@given(a=box, b=box)
def test_array_functions_equal_their_scalar_twins(a, b):
    A, B = np.array([a]), np.array([b])
    assert tuple(boxes.centres(A)[0]) == boxes.centre_at(a)
    assert boxes.areas(A)[0] == boxes.area_at(a)
    assert boxes.sizes(A)[0] == boxes.size_at(a)
    assert boxes.gaps(A, B)[0] == boxes.gap_at(a, b)
    assert boxes.centre_distance(A, B)[0] == boxes.centre_distance_at(a, b)
    assert boxes.overlap_fraction(A, B)[0] == boxes.overlap_fraction_at(a, b)
    for measure in boxes.MEASURES:
        assert boxes.box_distance(A, B, measure)[0] == boxes.box_distance_at(a, b, measure)
    assert boxes.gap_at(a, b) == 0 or boxes.overlap_fraction_at(a, b) == 0   # a gap and an overlap exclude


def test_box_functions_broadcast_over_leading_axes():
    corner = np.arange(2 * 3 * 2, dtype=float).reshape(2, 3, 2)
    a = np.concatenate([corner, corner + 10], axis=-1)
    assert boxes.centres(a).shape == (2, 3, 2) and boxes.gaps(a[:, :, None], a[:, None]).shape == (2, 3, 3)
    assert (boxes.half_sizes(a) == 5).all() and np.allclose(boxes.diagonals(a), np.hypot(10, 10))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-1, 2), max_size=40))
def test_spans_are_the_runs_run_lengths_counts(values):
    v = np.array(values, dtype=int)
    lengths = runs.run_lengths(v[:, None])[:, 0]
    for target in (-1, 0, 1, 2):
        found = runs.spans(v == target)
        assert sum(e - s + 1 for s, e in found) == int(np.sum(v == target))
        for s, e in found:
            assert (v[s:e + 1] == target).all() and (lengths[s:e + 1] == e - s + 1).all()
            assert (s == 0 or v[s - 1] != target) and (e == len(v) - 1 or v[e + 1] != target)
        assert runs.lengths(v == target) == [e - s + 1 for s, e in found]
