"""Every sentence form of Alg. 2 on hand-made scenes."""


from pipeline import Params, SentenceKind, run
from pipeline.synthetic import ClipBuilder

LABELS = ["knife", "spoon", "pot", "meat", "plate", "bowl", "oil", "food", "cabbage"]
ALL = range(60)
P = Params(k1=5, k2=5, q1=10, q2=10)


def tokens(result):
    return sorted(tuple(s.tokens) for s in result.sentences)


def stir(b, person=0, side="right", frames=ALL, x=100):
    b.hand(person, side, frames, [x, 100, x + 40, 140])
    b.object(10 * person + 1, frames, [x + 10, 110, x + 30, 170], "spoon")
    return b


def test_one_hand_tool_on_an_unheld_object(tiny_model):
    b = stir(ClipBuilder(LABELS, 60))
    b.object(2, ALL, [80, 165, 200, 260], "pot")
    r = run(b.build(), P, tiny_model)
    assert tokens(r) == [("RH_P1", "spoon", "Stir", "pot")]
    s = r.sentences[0]
    assert s.kind is SentenceKind.ONE_HAND and (s.start, s.end) == (0, 59)
    assert s.parse.commands == ("Grasp(RH_P1, spoon)", "Action Stir(spoon, pot)")


def test_two_hands_of_one_person(tiny_model):
    b = ClipBuilder(LABELS, 60)
    b.hand(1, "right", ALL, [400, 100, 440, 140]).object(3, ALL, [405, 105, 425, 175], "knife")
    b.hand(1, "left", ALL, [380, 170, 420, 210]).object(4, ALL, [400, 176, 460, 215], "meat")
    r = run(b.build(), P, tiny_model)
    assert tokens(r) == [("RH_P2", "knife", "Cut", "LH_P2", "meat")]
    assert r.sentences[0].parse.commands[-1] == "Action Cut(knife, meat)"


def test_two_hands_needs_q2_frames(tiny_model):
    b = ClipBuilder(LABELS, 60)
    b.hand(0, "right", ALL, [400, 100, 440, 140]).object(3, ALL, [405, 105, 425, 175], "knife")
    b.hand(0, "left", range(8), [380, 170, 420, 210]).object(4, ALL, [400, 176, 460, 215], "meat")
    r = run(b.build(), P.replace(q2=10, k1=5), tiny_model)
    # the meat is held only 8 frames (< q2): once it is let go, the knife on it is a one-hand action
    assert tokens(r) == [("RH_P1", "knife", "Cut", "meat")]
    assert (r.sentences[0].start, r.sentences[0].end) == (8, 59)


def test_holding_between_two_persons(tiny_model):
    b = stir(ClipBuilder(LABELS, 60), person=1, x=300)
    b.hand(0, "left", ALL, [250, 200, 290, 240]).object(2, ALL, [280, 165, 400, 260], "pot")
    r = run(b.build(), P, tiny_model)
    assert tokens(r) == [("LH_P1", "pot", "Holding", "RH_P2", "spoon", "Stir", "pot")]
    assert r.sentences[0].parse.commands == (
        "Grasp(LH_P1, pot)", "Grasp(RH_P2, spoon)", "HoldFor(LH_P1, pot, RH_P2)",
        "Action Stir(spoon, pot)")


def test_holding_with_both_hands_is_one_sentence(tiny_model):
    b = stir(ClipBuilder(LABELS, 60), person=1, x=300)
    b.object(2, ALL, [280, 165, 400, 260], "pot")
    b.hand(0, "left", ALL, [250, 200, 290, 240]).hand(0, "right", ALL, [390, 230, 430, 270])
    r = run(b.build(), P, tiny_model)
    assert [s.kind for s in r.sentences] == [SentenceKind.HOLDING]


def test_handover_from_first_owner_to_last(tiny_model):
    b = ClipBuilder(LABELS, 60)
    plate = lambda f: [200 + 3 * f, 200, 260 + 3 * f, 230]  # noqa: E731 - moves right
    b.object(5, ALL, plate, "plate")
    b.hand(1, "right", range(0, 40), lambda f: [205 + 3 * f, 195, 225 + 3 * f, 215])
    b.hand(0, "left", range(20, 60), lambda f: [235 + 3 * f, 195, 255 + 3 * f, 215])
    r = run(b.build(), P, tiny_model)
    assert tokens(r) == [("RH_P2", "plate", "Handover", "LH_P1", "plate")]
    s = r.sentences[0]
    assert (s.start, s.end) == (20, 39)
    assert s.parse.commands[-1] == "HandOver(RH_P2, plate, LH_P1)"


def test_joint_hold_without_ownership_change_is_no_sentence(tiny_model):
    b = ClipBuilder(LABELS, 60).object(2, ALL, [200, 200, 400, 300], "pot")
    b.hand(0, "right", ALL, [190, 220, 210, 240]).hand(1, "left", ALL, [390, 220, 410, 240])
    assert run(b.build(), P, tiny_model).sentences == []


def test_three_persons_each_pair_considered(tiny_model):
    b = ClipBuilder(LABELS, 60, width=1280, height=720)
    b = stir(b, person=2, x=700)                                           # P3 stirs ...
    b.hand(1, "left", ALL, [650, 200, 690, 240]).object(2, ALL, [680, 165, 800, 260], "pot")  # ... P2's pot
    b.hand(0, "right", ALL, [100, 400, 140, 440]).object(3, ALL, [105, 405, 125, 475], "knife")
    b.object(8, ALL, [90, 470, 200, 520], "cabbage")                      # P1 cuts cabbage alone
    r = run(b.build(), P, tiny_model)
    assert tokens(r) == [("LH_P2", "pot", "Holding", "RH_P3", "spoon", "Stir", "pot"),
                         ("RH_P1", "knife", "Cut", "cabbage")]


def test_result_json_has_the_documented_shape(tiny_model):
    b = stir(ClipBuilder(LABELS, 60)).object(2, ALL, [80, 165, 200, 260], "pot")
    d = run(b.build(), P, tiny_model).to_dict()
    assert d["format"] == "collabviz.result" and d["version"] == 1 and d["params"]["k1"] == 5
    assert d["frames"][0]["hand_object"] == [{"hand": "RH_P1", "object": 1, "kept": True}]
    assert d["frames"][0]["tool_object"] == [{"hand": "RH_P1", "tool": 1, "object": 2, "kept": True}]
    assert d["ownership"] == {"1": [{"start": 0, "end": 59, "hand": "RH_P1"}]}
    s = d["sentences"][0]
    assert s["tokens"] == ["RH_P1", "spoon", "Stir", "pot"] and s["action_probs"]["Stir"] == 1.0
    assert s["tree"].startswith("(HP ") and s["log_prob"] < 0 and s["commands"]


def test_grasp_types_switch_single_person_sentences_to_yang(tiny_model):
    b = ClipBuilder(LABELS, 60)
    b.hand(0, "right", ALL, [400, 100, 440, 140], grasp={"PoS": 0.9, "PrS": 0.1})
    b.object(3, ALL, [405, 105, 425, 175], "knife")
    b.hand(0, "left", ALL, [380, 170, 420, 210], grasp={"PrS": 0.8, "PoS": 0.2})
    b.object(4, ALL, [400, 176, 460, 215], "meat")
    s = run(b.build(), P, tiny_model).sentences[0]
    assert s.parse.grammar == "yang"
    assert s.parse.commands == ("Grasp PoS(RH_P1, knife)", "Grasp PrS(LH_P1, meat)",
                                "Action Cut(knife, meat)")
    assert run(b.build(), P.replace(grammar="collab"), tiny_model).sentences[0].parse.grammar == "collab"
