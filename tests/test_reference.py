"""The vectorised stages agree exactly with the literal per-frame loops."""

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from pipeline import Params, reference, run
from pipeline.synthetic import random_clip

FIELDS = ("raw_object", "kept_object", "raw_target", "kept_target")


def assert_same(det, params, model):
    fast = run(det, params, model)
    ref = run(det, params, model, pairer=reference.pair, find=reference.find_interactions)
    for name in FIELDS:
        assert np.array_equal(getattr(fast.pairing, name), getattr(ref.pairing, name)), name
    assert np.allclose(fast.pairing.hand_distance, ref.pairing.hand_distance, equal_nan=True)
    assert np.allclose(fast.pairing.belief, ref.pairing.belief)
    assert fast.interactions == ref.interactions
    assert fast.to_dict()["sentences"] == ref.to_dict()["sentences"]
    return fast


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), frames=st.integers(1, 160), persons=st.integers(1, 3),
       objects=st.integers(0, 6), k1=st.integers(1, 8), k2=st.integers(1, 8),
       q1=st.integers(1, 12), q2=st.integers(1, 12), distance=st.sampled_from(["gap", "centre"]),
       threshold=st.sampled_from([0.0, 0.01, 0.03, 0.08]), dropout=st.sampled_from([0.0, 0.1, 0.4]))
def test_fast_equals_reference_on_random_clips(seed, frames, persons, objects, k1, k2, q1, q2,
                                               distance, threshold, dropout):
    det = random_clip(frames, persons=persons, objects=objects, seed=seed, width=640, height=360,
                      dropout=dropout, hand_pixels=40, dwell=(5, 40))
    params = Params(k1=k1, k2=k2, q1=q1, q2=q2, distance=distance,
                    hand_object_threshold=threshold, tool_object_threshold=threshold)
    from pipeline import ActionModel
    assert_same(det, params, ActionModel.default())


def test_a_long_clip_has_sentences_of_every_pairing_round(tiny_model):
    det = random_clip(3000, seed=3)
    result = assert_same(det, Params(), tiny_model)
    assert (result.pairing.kept_target >= 0).any() and result.sentences
