"""The decisions the papers leave open (docs/pipeline.md), each on a scene where
only that rule gives the expected answer: break the rule and its test fails."""

import math

import numpy as np
import pytest

from conftest import TINY_TABLE, onehot
from pipeline import ACTIONS, ActionModel, Params, SentenceKind, run
from pipeline.grammars import REGISTRY
from pipeline.synthetic import ClipBuilder

LABELS = ["knife", "spoon", "pot", "meat", "plate", "bowl", "oil", "food", "cabbage"]
ALL = range(60)
P = Params(k1=5, k2=5, q1=10, q2=10)
FLAT = [1.0 / len(ACTIONS)] * len(ACTIONS)


def model(*pairs):
    """An action table of exactly these (first, second, probs) pairs."""
    return ActionModel.from_dict({**TINY_TABLE, "pairs": [
        {"first": a, "second": b, "probs": p, "count": 5} for a, b, p in pairs]})


def touching_pair(first: str, second: str, first_side: str = "right"):
    """One person's two hands on two objects that touch each other (round 2
    sees each acting on the other), ``first`` in the ``first_side`` hand."""
    other = "left" if first_side == "right" else "right"
    b = ClipBuilder(LABELS, 60)
    b.hand(0, first_side, ALL, [400, 100, 440, 140]).object(3, ALL, [405, 105, 425, 175], first)
    b.hand(0, other, ALL, [420, 170, 460, 210]).object(4, ALL, [400, 176, 460, 215], second)
    return b.build()


def only_sentence(det, actions, params=P):
    (s,) = run(det, params, actions).sentences
    return s


def test_both_directions_are_seen_in_the_touching_scene():
    """The scenes below reach the tool rules only because round 2 saw both directions."""
    (it,) = run(touching_pair("knife", "meat"), P, model()).interactions
    assert it.kind is SentenceKind.TWO_HANDS and it.a_on_b > 0 and it.b_on_a > 0


def test_tool_is_the_more_tool_like_label_even_against_eq1_and_handedness():
    """The knife is the tool: eq. (1) is surer of meat-on-knife, and the knife is
    in the left hand, so only the label rule (TOOL_STRENGTH) picks it."""
    actions = model(("knife", "meat", FLAT), ("meat", "knife", onehot("Cut")))
    s = only_sentence(touching_pair("knife", "meat", first_side="left"), actions)
    assert (s.tool_label, s.target_label, s.actor.side.value) == ("knife", "meat", "left")


def test_equal_labels_leave_the_tool_to_eq1_confidence():
    """Meat and cabbage are equally (not) tool-like; eq. (1) is sure only of
    cabbage acting on meat, and the cabbage is in the left hand."""
    actions = model(("cabbage", "meat", onehot("Cut")), ("meat", "cabbage", FLAT))
    s = only_sentence(touching_pair("cabbage", "meat", first_side="left"), actions)
    assert (s.tool_label, s.target_label, s.action) == ("cabbage", "meat", "Cut")


@pytest.mark.parametrize("cabbage_side", ["left", "right"])
def test_with_nothing_else_to_go_by_the_right_hand_is_the_user(cabbage_side):
    actions = model(("cabbage", "meat", FLAT), ("meat", "cabbage", FLAT))
    s = only_sentence(touching_pair("cabbage", "meat", first_side=cabbage_side), actions)
    assert s.actor.side.value == "right"
    assert s.tool_label == ("cabbage" if cabbage_side == "right" else "meat")


def test_the_tool_does_not_depend_on_list_order():
    """The same touching knife and meat, with the knife first in every list (its hand
    is slot 0, the left; its track slot 0) and then last in every list (the right
    hand, the higher track): the knife is the tool both times."""
    def scene(knife_first):
        b = ClipBuilder(LABELS, 60)
        knife_side, meat_side = ("left", "right") if knife_first else ("right", "left")
        knife_track, meat_track = (3, 4) if knife_first else (4, 3)
        b.hand(0, knife_side, ALL, [400, 100, 440, 140]).object(knife_track, ALL, [405, 105, 425, 175], "knife")
        b.hand(0, meat_side, ALL, [420, 170, 460, 210]).object(meat_track, ALL, [400, 176, 460, 215], "meat")
        return b.build()
    actions = model(("knife", "meat", onehot("Cut")))
    for knife_first, knife_slot in ((True, 0), (False, 1)):
        det = scene(knife_first)
        result = run(det, P, actions)
        (it,) = result.interactions
        assert it.a_on_b > 0 and it.b_on_a > 0          # both directions seen: only the rules decide
        knife = det.tracks.index(4 if not knife_first else 3)
        assert knife == knife_slot and it.objects.index(knife) == knife_slot and \
            det.hands[it.hands[knife_slot]].side.value == ("left" if knife_first else "right")
    assert [only_sentence(scene(k), actions).tokens for k in (True, False)] == \
        [("LH_P1", "knife", "Cut", "RH_P1", "meat"), ("RH_P1", "knife", "Cut", "LH_P1", "meat")]


def test_action_ties_go_to_the_earlier_action_of_the_papers_order():
    tie = [0.5 if a in ("Mix", "Stir") else 0.0 for a in ACTIONS]  # Stir comes before Mix
    b = ClipBuilder(LABELS, 60)
    b.hand(0, "right", ALL, [100, 100, 140, 140]).object(1, ALL, [110, 110, 130, 170], "spoon")
    b.object(2, ALL, [80, 165, 200, 260], "pot")
    assert only_sentence(b.build(), model(("spoon", "pot", tie))).action == "Stir"


def test_of_several_hand_combinations_the_longest_lasting_is_told():
    """P1 holds the pot with the left hand early and briefly, with the right hand
    later and longer: one Holding sentence, the right hand's (not the earliest,
    not the first hand in order)."""
    b = ClipBuilder(LABELS, 60)
    b.hand(1, "right", ALL, [300, 100, 340, 140]).object(1, ALL, [310, 110, 330, 170], "spoon")
    b.object(2, ALL, [280, 165, 400, 260], "pot")
    b.hand(0, "left", range(0, 20), [250, 200, 290, 240])
    b.hand(0, "right", range(10, 60), [390, 230, 430, 270])
    (s,) = run(b.build(), P, model(("spoon", "pot", onehot("Stir")))).sentences
    assert s.kind is SentenceKind.HOLDING and s.partner.token == "RH_P1" and (s.start, s.end) == (10, 59)


@pytest.mark.parametrize("p1_frames, p2_frames", [
    (range(0, 30), range(0, 60)),    # both take it in frame 0: P1 lets go first, so P1 gave
    (range(0, 60), range(20, 60)),   # both let go in the last frame: P2 came last, so P2 took
])
def test_a_handover_tied_at_one_end_is_decided_by_the_other(p1_frames, p2_frames):
    b = ClipBuilder(LABELS, 60).object(5, ALL, [200, 200, 260, 230], "plate")
    b.hand(0, "left", p1_frames, [205, 195, 225, 215])
    b.hand(1, "right", p2_frames, [235, 195, 255, 215])
    (s,) = run(b.build(), P, model()).sentences
    assert s.tokens == ("LH_P1", "plate", "Handover", "RH_P2", "plate")


def test_grasp_beliefs_count_only_the_frames_in_which_the_hand_holds():
    """The right hand lets go of the knife for 30 frames in the middle of the
    sentence with a confident PrS; counting those frames would flip its grasp."""
    held = {"PoS": 0.6, "PrS": 0.4}
    b = ClipBuilder(LABELS, 70)
    b.object(3, range(70), [405, 105, 425, 175], "knife")
    for frames in (range(0, 20), range(50, 70)):
        b.hand(0, "right", frames, [400, 100, 440, 140], grasp=held)
    b.hand(0, "right", range(20, 50), [40, 20, 80, 60], grasp={"PrS": 1.0})
    b.hand(0, "left", range(70), [420, 170, 460, 210], grasp={"PrL": 1.0})
    b.object(4, range(70), [400, 176, 460, 215], "meat")
    (s,) = run(b.build(), P, model(("knife", "meat", onehot("Cut")))).sentences
    assert (s.start, s.end) == (0, 69) and s.parse.grammar == "yang"
    assert s.parse.commands[0] == "Grasp PoS(RH_P1, knife)"
    assert math.isclose(s.grasps["RH_P1"][0], 0.6)


def spelled_hands(det, actions):
    result = run(det, P, actions)
    (s,) = result.sentences
    spelled = REGISTRY["collab"].sentence_input(s, det, result.pairing, actions.actions)
    return set(spelled.lexicon["H"])


def stir_scene(persons):
    b = ClipBuilder(LABELS, 60)
    b.hand(persons[0], "right", ALL, [100, 100, 140, 140]).object(1, ALL, [110, 110, 130, 170], "spoon")
    b.object(2, ALL, [80, 165, 200, 260], "pot")
    for p in persons[1:]:
        b.hand(p, "left", ALL, [500, 20 * p % 300, 520, 20 * p % 300 + 20])
    return b.build()


def test_the_collab_hand_inventory_is_the_clips_persons_at_least_two():
    actions = model(("spoon", "pot", onehot("Stir")))
    assert spelled_hands(stir_scene([0]), actions) == {"LH_P1", "RH_P1", "LH_P2", "RH_P2"}
    assert spelled_hands(stir_scene([0, 1, 2]), actions) == {f"{s}H_P{p}" for s in "LR" for p in (1, 2, 3)}
    # sized by who is there, not by the largest id: person 10**9 adds two hands
    huge = spelled_hands(stir_scene([0, 10**9]), actions)
    assert huge == {"LH_P1", "RH_P1", f"LH_P{10**9 + 1}", f"RH_P{10**9 + 1}"}


def test_the_hand_inventory_weights_the_tree():
    """H is uniform over the inventory: one more person costs each hand leaf log(4/6)."""
    actions = model(("spoon", "pot", onehot("Stir")))
    two = run(stir_scene([0]), P, actions).sentences[0].parse.log_prob
    three = run(stir_scene([0, 2, 1]), P, actions).sentences[0].parse.log_prob
    assert np.isclose(two - three, math.log(6 / 4))


def test_a_named_grammar_that_cannot_spell_a_sentence_says_so():
    b = ClipBuilder(LABELS, 60)
    b.hand(1, "right", ALL, [300, 100, 340, 140]).object(1, ALL, [310, 110, 330, 170], "spoon")
    b.hand(0, "left", ALL, [250, 200, 290, 240]).object(2, ALL, [280, 165, 400, 260], "pot")
    (s,) = run(b.build(), P.replace(grammar="yang"), model(("spoon", "pot", onehot("Stir")))).sentences
    assert s.parse is None and s.parse_error == "the yang grammar cannot express a holding sentence"
