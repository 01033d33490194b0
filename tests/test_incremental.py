"""Incremental runs equal fresh ``pipeline.run`` results, whatever the sequence of changes."""

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import pipeline
from pipeline import Params
from pipeline import params as params_mod
from pipeline.incremental import Incremental
from pipeline.synthetic import random_clip
from pipeline.types import GRASP_TYPES

MODEL = pipeline.ActionModel.default()


def with_grasps(det, seed):
    """The clip with a grasp distribution on every present hand (Yang et al.'s grammar path)."""
    rng = np.random.default_rng(seed)
    grasp = rng.dirichlet(np.ones(len(GRASP_TYPES)), size=det.hand_box.shape[:2])
    grasp[np.isnan(det.hand_score)] = np.nan
    return dataclasses.replace(det, hand_grasp=grasp)


def knob_values(name):
    f = {f.name: f for f in params_mod.fields()}[name]
    meta = f.metadata
    if meta["choices"]:
        return st.sampled_from(meta["choices"])
    if isinstance(f.default, int):
        return st.integers(meta["min"], min(meta["max"], 40))
    return st.sampled_from([0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.1]) if "threshold" in name \
        else st.sampled_from([0.0, 0.3, 0.6, 0.8])


changes = st.lists(st.sampled_from([f.name for f in params_mod.fields()]).flatmap(
    lambda name: st.tuples(st.just(name), knob_values(name))), min_size=1, max_size=12)


def assert_same_record(a, b, where: str) -> None:
    """Two stage records (dataclasses of arrays, dicts and numbers, nested) hold equal values."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same_record(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same_record(a[k], b[k], f"{where}[{k}]")
    elif isinstance(a, (list, tuple)) and a and dataclasses.is_dataclass(a[0]):
        assert a == b, where
    else:
        np.testing.assert_array_equal(a, b, err_msg=where)


def assert_same(a: pipeline.Result, b: pipeline.Result) -> None:
    assert a.to_dict() == b.to_dict()
    for f in dataclasses.fields(a.pairing):
        if f.name != "cues":  # the rounds' decisions too: the memo's candidates and verdicts equal fresh ones
            assert_same_record(getattr(a.pairing, f.name), getattr(b.pairing, f.name), f.name)
    assert_same_record(a.found, b.found, "found")
    assert list(a.pairing.cues) == list(b.pairing.cues)
    for name in a.pairing.cues:  # measured through the memo's remembered cells vs afresh
        np.testing.assert_array_equal(a.pairing.cues[name], b.pairing.cues[name], err_msg=name)
    assert a.interactions == b.interactions
    for s, t in zip(a.sentences, b.sentences):
        assert (s.parse_tokens, s.parse_error, s.grasps.keys()) == (t.parse_tokens, t.parse_error, t.grasps.keys())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), frames=st.integers(30, 400), persons=st.integers(1, 3),
       grasps=st.booleans(), contact=st.sampled_from([True, True, False]), steps=changes)
def test_every_change_equals_a_fresh_run(seed, frames, persons, grasps, contact, steps):
    """``contact``: hands carry a detector's contact states, so that ``detector_contact``
    changes pairings (with no states it changes nothing and a memo could ignore it)."""
    det = random_clip(frames, persons=persons, objects=6, seed=seed, dwell=(10, 60), contact=contact)
    if grasps:
        det = with_grasps(det, seed)
    inc = Incremental(det, MODEL, pairings=2, interactions=2)
    params = Params()
    for name, value in [(None, None), *steps]:
        if name is not None:
            params = params.replace(**{name: value})
        assert_same(inc.run(params), pipeline.run(det, params, MODEL))


def test_only_the_affected_stages_rerun():
    det = random_clip(600, seed=3)
    inc = Incremental(det, MODEL)
    first = inc.run(Params())
    assert first.sentences, "the clip must yield sentences for this test to mean anything"
    q = inc.run(Params(q1=12))            # a q change keeps the pairing ...
    assert q.pairing is first.pairing and inc.pairings.misses == 1
    inc.run(Params(q1=12, grammar="collab"))  # ... a grammar change keeps the interactions
    assert inc.interactions.misses == 2
    parses = inc.parses.misses
    inc.run(Params())                     # back to the start: every parse is looked up
    assert inc.parses.misses == parses and inc.pairings.misses == 1
    inc.run(Params(k1=7))
    assert inc.pairings.misses == 2


def test_caches_stay_bounded():
    det = random_clip(200, seed=5)
    inc = Incremental(det, MODEL, pairings=3, interactions=3, parses=10)
    for k1 in range(1, 30):
        inc.run(Params(k1=k1))
    assert len(inc.pairings) == 3 and len(inc.interactions) == 3 and len(inc.parses) <= 10


def test_the_memo_answers_threads_reading_cue_values_while_a_run_pairs():
    """Cue values are measured when first read, maybe in another thread (the
    window's explanation, an export) while the next run pairs through the same
    memo: each answer must still be the cue's own measurement."""
    import sys
    import threading
    from types import SimpleNamespace

    from pipeline.cues import Cells, Pairs
    from pipeline.memo import PairingMemo
    F, A, T = 5000, 4, 20
    det = random_clip(20, seed=1)
    memo = PairingMemo(det)
    pairs = Pairs(np.zeros((F, A, 4)), np.ones((F, A), bool), np.zeros((F, T, 4)), np.ones((F, T), bool), 100.0, 30.0)

    def measure(cells, params):  # a value that names its cell
        return (cells.f * 1000 + cells.a * 100 + cells.t).astype(float)
    cue = SimpleNamespace(name="probe", windowed=True, measure=measure)
    wrong = []

    def reader(seed):
        rng = np.random.default_rng(seed)
        for _ in range(150):
            cells = Cells(pairs, rng.integers(0, F, 2000), rng.integers(0, A, 2000), rng.integers(0, T, 2000))
            try:
                if not np.array_equal(memo.measure(cue, cells, Params()), measure(cells, None)):
                    wrong.append("a wrong value")
            except IndexError as exc:
                wrong.append(repr(exc))
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads often: a race shows at once
    try:
        threads = [threading.Thread(target=reader, args=(i,)) for i in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not wrong, wrong[:3]
