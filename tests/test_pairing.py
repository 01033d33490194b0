import numpy as np

from pipeline import Params
from pipeline.pairing import NONE, keep_runs, pair
from pipeline.synthetic import ClipBuilder

LABELS = ["knife", "spoon", "pot", "meat", "plate", "bowl", "oil", "food", "cabbage"]


def test_keep_runs_keeps_whole_runs_of_at_least_k():
    v = np.array([[1, 1, 1, 2, 2, NONE, 1, 1, 1, 1]]).T
    assert keep_runs(v, 3)[:, 0].tolist() == [1, 1, 1, NONE, NONE, NONE, 1, 1, 1, 1]
    assert keep_runs(v, 1)[:, 0].tolist() == v[:, 0].tolist()


def test_round1_nearest_within_threshold_and_tie_broken_by_centre():
    b = ClipBuilder(LABELS, 20, width=1000, height=1000)
    b.hand(0, "right", range(20), [100, 100, 150, 150])
    b.object(1, range(20), [140, 140, 400, 400], "pot")       # overlaps, centre far
    b.object(2, range(20), [120, 120, 160, 160], "spoon")     # overlaps, centre near
    b.object(3, range(20), [600, 600, 700, 700], "bowl")      # far away
    p = pair(b.build(), Params(k1=1))
    assert (p.raw_object[:, 0] == 1).all()  # slot 1 = track 2 (spoon): tie on gap 0, nearer centre


def test_threshold_is_a_fraction_of_the_diagonal():
    b = ClipBuilder(LABELS, 10, width=300, height=400)  # diagonal 500
    b.hand(0, "left", range(10), [0, 0, 10, 10]).object(0, range(10), [30, 10, 40, 20], "pot")
    assert (pair(b.build(), Params(hand_object_threshold=0.041, k1=1)).raw_object[:, 0] == 0).all()
    assert (pair(b.build(), Params(hand_object_threshold=0.039, k1=1)).raw_object[:, 0] == NONE).all()


def test_k1_drops_short_pairs_and_gaps_break_runs():
    b = ClipBuilder(LABELS, 30)
    b.object(0, range(30), [100, 100, 150, 150], "pot")
    b.hand(0, "right", list(range(0, 4)) + list(range(10, 30)), [110, 110, 140, 140])  # 4 frames, gap, 20
    p = pair(b.build(), Params(k1=5))
    assert (p.raw_object[0:4, 0] == 0).all()
    assert (p.kept_object[0:4, 0] == NONE).all() and (p.kept_object[10:30, 0] == 0).all()


def test_round2_pairs_held_tool_with_nearest_other_object_and_k2_filters():
    b = ClipBuilder(LABELS, 40)
    b.hand(0, "right", range(40), [100, 100, 130, 130])
    b.object(1, range(40), [110, 110, 125, 200], "knife")
    b.object(2, range(12, 40), [120, 190, 200, 240], "meat")  # touches the knife from frame 12
    b.object(3, range(0, 40), [400, 100, 450, 150], "pot")
    p = pair(b.build(), Params(k1=5, k2=5))
    assert (p.kept_object[:, 0] == 0).all()
    assert (p.raw_target[12:, 0] == 1).all() and (p.raw_target[:12, 0] == NONE).all()
    assert (p.kept_target[12:, 0] == 1).all()
    p = pair(b.build(), Params(k1=5, k2=29))
    assert (p.kept_target[:, 0] == NONE).all()


def test_beliefs_are_normalised_over_the_paired_frames():
    b = ClipBuilder(LABELS, 20)
    b.hand(0, "right", range(10), [100, 100, 130, 130])
    b.object(0, range(10), [110, 110, 140, 140], {"pot": 0.6, "bowl": 0.4})
    b.object(0, range(10, 20), [110, 110, 140, 140], {"bowl": 1.0})  # not held then
    p = pair(b.build(), Params(k1=3))
    assert np.allclose(p.belief[0][[LABELS.index("pot"), LABELS.index("bowl")]], [0.6, 0.4])
    assert np.isclose(p.belief.sum(), 1.0)
