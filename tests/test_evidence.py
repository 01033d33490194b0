"""The evidence cannot lie: it reads the stages' own decisions and holds them to the run's parameters.

Over generated scenes and parameters: every generated sentence's evidence
passes every stage; every expected sentence the run lacks names a stage whose
own numbers fail. And a stage broken by hand (its rule changed, its record and
parameters left as they were) makes the explanation of some sentence say so,
at that stage.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import pipeline
from pipeline import Params, cues, interactions, pairing, sentences
from pipeline.explain import STAGES, NoDecisions, explain
from pipeline.incremental import Incremental
from pipeline.synthetic import random_clip

MODEL = pipeline.ActionModel.default()

scenes = st.fixed_dictionaries({
    "seed": st.integers(0, 10_000), "frames": st.integers(40, 360), "persons": st.integers(1, 3),
    "objects": st.integers(1, 6), "dropout": st.sampled_from([0.0, 0.05, 0.2]),
    "contact": st.booleans()})
knobs = st.fixed_dictionaries({
    "k1": st.integers(1, 12), "k2": st.integers(1, 12), "q1": st.integers(1, 8), "q2": st.integers(1, 8),
    "hand_object_threshold": st.sampled_from([0.0, 0.01, 0.02, 0.04]),
    "tool_object_threshold": st.sampled_from([0.0, 0.01, 0.02, 0.04]),
    "distance": st.sampled_from(["gap", "centre"]), "preset": st.sampled_from(["paper", "contact"])})


def clip_of(scene):
    return random_clip(scene["frames"], persons=scene["persons"], objects=scene["objects"], seed=scene["seed"],
                       dropout=scene["dropout"], dwell=(8, 60), contact=scene["contact"])


def params_of(k):
    k = dict(k)
    return Params.preset(k.pop("preset")).replace(**k)


def failing(expl):
    """(sentence, stage, detail) of every evidence of a stage of the papers that does not pass."""
    return [(s.text, e.stage, e.detail) for s in expl.sentences for e in s.evidence
            if e.stage in STAGES and not e.passed]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=scenes, ours=knobs, theirs=knobs)
def test_generated_sentences_pass_every_stage_and_misses_name_a_failing_stage(scene, ours, theirs):
    det = clip_of(scene)
    result = pipeline.run(det, params_of(ours), MODEL)
    # what another parameter set finds is a plausible truth: the sentences this run lacks are its misses
    expected = {s.tokens for s in pipeline.run(det, params_of(theirs), MODEL).sentences}
    lacking = sorted(expected - {s.tokens for s in result.sentences})
    expl = explain(result, missing=lacking)
    assert failing(expl) == []
    assert all(s.passed for s in expl.sentences)
    for miss in expl.missing:
        assert miss.stage in STAGES, miss
        assert not miss.passed, miss      # its own numbers fail (a run shorter than K, a distance beyond...)
        if miss.measured is not None and miss.threshold is not None and miss.stage in ("K1", "K2", "q1", "q2"):
            assert miss.measured < miss.threshold, miss


def test_an_incremental_run_explains_the_same():
    det = random_clip(300, persons=2, objects=5, seed=3, dwell=(10, 60))
    inc = Incremental(det, MODEL)
    for params in (Params(), Params(k1=3), Params(q1=2), Params()):
        assert explain(inc.run(params)).to_dict() == explain(pipeline.run(det, params, MODEL)).to_dict()


def test_a_result_without_decisions_is_refused_not_explained_from_guesses():
    from pipeline import reference
    det = random_clip(60, persons=2, objects=3, seed=1)
    with pytest.raises(NoDecisions):
        explain(pipeline.run(det, Params(), MODEL, pairer=reference.pair, find=reference.find_interactions))


# --- a stage broken by hand: the explanation must say so, at that stage -------

def _wrap(module, name, change):
    original = getattr(module, name)

    @functools.wraps(original)
    def broken(*args, **kwargs):
        return change(original, *args, **kwargs)
    return broken


def _looser_reach(round_number):
    """``_choose`` looks for links up to three times the round's threshold."""
    def change(original, c, pairs, shape, params, rnd, threshold, *rest):
        return original(c, pairs, shape, params, rnd, threshold * 3 if rnd == round_number else threshold, *rest)
    return change


def _looser_distance_cue(round_number):
    """The round's distance cue admits up to three times its threshold."""
    def change(original, rnd):
        out = original(rnd)
        if rnd != round_number:
            return out
        return tuple(dataclasses.replace(c, admits=lambda v, p, a=c.admits: a(np.asarray(v) / 3, p)) if c.gate else c
                     for c in out)
    return change


def _k_of_one(original, values, min_length, lengths=None):
    return original(values, 1, lengths)


def _q1_of_one(original, pairing_, examined, q1, q2):
    return original(pairing_, examined, 1, q2)


def _q2_of_one(original, pairing_, examined, q1, q2):
    return original(pairing_, examined, q1, 1)


def _free_run_of_one(original, pairing_, min_frames):
    return original(pairing_, 1)


def _second_best_action(original, probs, actions):
    return actions[int(np.argsort(-probs, kind="stable")[1])] if len(actions) > 1 else original(probs, actions)


def _distance(round_number):
    return [(pairing, "_choose", _looser_reach(round_number)), (cues, "of_round", _looser_distance_cue(round_number))]


MUTATIONS = {   # stage -> ([(module, function, the change)], parameters under which it shows)
    "hand_object": (_distance(1), Params(hand_object_threshold=0.01)),
    "tool_object": (_distance(2), Params(tool_object_threshold=0.01)),
    "K1": ([(pairing, "keep_runs", _k_of_one)], Params(k1=30, k2=1)),
    "K2": ([(pairing, "keep_runs", _k_of_one)], Params(k1=1, k2=30)),
    "q1": ([(interactions, "_between", _q1_of_one)], Params(q1=60)),
    "q2": ([(interactions, "_between", _q2_of_one)], Params(q2=60)),
    "K2 (one hand)": ([(interactions, "_one_hand", _free_run_of_one)], Params(k1=1, k2=5)),
    "eq1": ([(sentences, "action_token", _second_best_action)], Params()),
}


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
def test_breaking_a_stage_by_hand_makes_its_evidence_fail(mutation, monkeypatch):
    patches, params = MUTATIONS[mutation]
    stage = mutation.split()[0]
    dets = [random_clip(600, persons=3, objects=6, seed=seed, dwell=(8, 80)) for seed in (1, 2, 3)]
    for det in dets:   # intact, every sentence passes
        assert failing(explain(pipeline.run(det, params, MODEL))) == []
    for module, name, change in patches:
        monkeypatch.setattr(module, name, _wrap(module, name, change))
    stages = {st for det in dets for _, st, _ in failing(explain(pipeline.run(det, params, MODEL)))}
    assert stage in stages, (stage, stages)
