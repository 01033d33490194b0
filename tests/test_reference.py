"""The vectorised stages agree exactly with the literal per-frame loops, every cue included."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from pipeline import Params, cues, reference, run
from pipeline.synthetic import random_clip

FIELDS = ("raw_object", "kept_object", "raw_target", "kept_target")


def assert_same(det, params, model):
    fast = run(det, params, model)
    ref = run(det, params, model, pairer=reference.pair, find=reference.find_interactions)
    for name in FIELDS:
        assert np.array_equal(getattr(fast.pairing, name), getattr(ref.pairing, name)), name
    assert np.allclose(fast.pairing.hand_distance, ref.pairing.hand_distance, equal_nan=True)
    assert np.allclose(fast.pairing.belief, ref.pairing.belief)
    assert set(fast.pairing.cues) == set(ref.pairing.cues) == {c.name for c in cues.CUES}
    for name, values in fast.pairing.cues.items():
        assert np.array_equal(values, ref.pairing.cues[name], equal_nan=True), name
    assert fast.interactions == ref.interactions
    assert fast.to_dict()["sentences"] == ref.to_dict()["sentences"]
    return fast


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), frames=st.integers(1, 160), persons=st.integers(1, 3),
       objects=st.integers(0, 6), k1=st.integers(1, 8), k2=st.integers(1, 8),
       q1=st.integers(1, 12), q2=st.integers(1, 12), distance=st.sampled_from(["gap", "centre"]),
       threshold=st.sampled_from([0.0, 0.01, 0.03, 0.08]), dropout=st.sampled_from([0.0, 0.1, 0.4]),
       preset=st.sampled_from(["paper", "contact"]),
       overlap=st.sampled_from([0.0, 0.0, 0.1, 0.3]),
       co_window=st.sampled_from([0.0, 0.1, 0.25, 0.5]), co_motion=st.sampled_from([0.0, 0.05, 0.2]),
       co_follow=st.sampled_from([0.2, 0.4, 1.0]),
       tool_window=st.sampled_from([0.05, 0.5, 1.0]), tool_motion=st.sampled_from([0.0, 0.1, 0.5]),
       contact=st.booleans(), detector_contact=st.sampled_from(["off", "object", "portable"]))
def test_fast_equals_reference_on_random_clips(seed, frames, persons, objects, k1, k2, q1, q2,
                                               distance, threshold, dropout, preset, overlap,
                                               co_window, co_motion, co_follow, tool_window,
                                               tool_motion, contact, detector_contact):
    det = random_clip(frames, persons=persons, objects=objects, seed=seed, width=640, height=360,
                      dropout=dropout, hand_pixels=40, dwell=(5, 40), contact=contact)
    params = Params.preset(preset).replace(
        k1=k1, k2=k2, q1=q1, q2=q2, distance=distance,
        hand_object_threshold=threshold, tool_object_threshold=threshold, detector_contact=detector_contact)
    if preset == "paper":  # the cues' own knobs at random (paper: all off but those drawn)
        params = params.replace(min_hand_overlap=overlap, comotion_window=co_window,
                                comotion_min_motion=co_motion, comotion_min_follow=co_follow,
                                tool_motion_window=tool_window, tool_min_motion=tool_motion)
    from pipeline import ActionModel
    assert_same(det, params, ActionModel.default())


def test_a_long_clip_has_sentences_of_every_pairing_round(tiny_model):
    det = random_clip(3000, seed=3)
    for params in (Params(), Params.preset("contact")):
        result = assert_same(det, params, tiny_model)
        assert (result.pairing.kept_target >= 0).any() and result.sentences


def test_every_cue_changes_some_pairing_of_a_long_clip(tiny_model):
    """Each cue, switched on alone, refuses links the distance alone makes — so
    the equivalence above exercises its admission rule, not just its value."""
    det = random_clip(1500, seed=5, contact=True)
    base = run(det, Params(), tiny_model).pairing
    contact = Params.preset("contact")
    alone = {"detector_contact": Params(detector_contact="object"),
             "overlap": Params(min_hand_overlap=0.3),
             "comotion": Params(comotion_window=contact.comotion_window,
                                comotion_min_motion=contact.comotion_min_motion,
                                comotion_min_follow=contact.comotion_min_follow),
             "tool_motion": Params(tool_motion_window=contact.tool_motion_window,
                                   tool_min_motion=contact.tool_min_motion)}
    assert set(alone) == {c.name for c in cues.CUES} - {"distance", "tool_distance"}
    for name, params in alone.items():
        got = run(det, params, tiny_model).pairing
        field = "raw_target" if cues.BY_NAME[name].round == 2 else "raw_object"
        assert not np.array_equal(getattr(got, field), getattr(base, field)), name
        assert_same(det, params, tiny_model)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_pairs_of_hands_decided_in_chunks_equal_all_at_once(seed, monkeypatch):
    """Alg. 2 decides as many pairs of hands at once as its cell budget allows (a crowded
    hour would need gigabytes at once): one pair a chunk, or three, gives the same
    interactions and the same per-pair records as every pair at once."""
    from pipeline import interactions
    from pipeline.pairing import pair
    det = random_clip(400, persons=4, objects=6, seed=seed, dwell=(8, 80))
    params = Params(q1=3, q2=3)
    pairing = pair(det, params)
    whole = interactions.detect(det, pairing, params)
    assert whole.interactions and len(whole.together) == 6 * 4 + 4
    for pairs_at_once in (1, 3):
        monkeypatch.setattr(interactions, "PAIR_CELLS", det.num_frames * pairs_at_once)
        chunked = interactions.detect(det, pairing, params)
        assert chunked.interactions == whole.interactions
        assert chunked.together.keys() == whole.together.keys()
        for k, t in whole.together.items():
            assert (chunked.together[k].key == t.key).all() and (chunked.together[k].run == t.run).all()
