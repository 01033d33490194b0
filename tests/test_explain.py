"""pipeline.explain: the chain of evidence of each sentence, the nearest miss of each missing one."""

import io
import json
from contextlib import redirect_stdout

import numpy as np

import pipeline
from pipeline import Params
from pipeline.explain import explain, markdown, text
from pipeline.synthetic import ClipBuilder

from collabviz.cli import main
from collabviz.clip import open_clip, verdict

from conftest import ROOT

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"
LABELS = ["knife", "spoon", "pot", "meat", "plate", "bowl", "oil", "food", "cabbage"]
EVIDENCE_KEYS = {"stage", "hand", "object", "frames", "distance_max", "threshold", "passed", "detail"}


def explain_clip(path, params=None):
    clip = open_clip(path)
    result = pipeline.run(clip.detections, params or Params())
    truth = verdict(clip, result)
    return result, explain(result, truth.missing, truth.extra)


def test_clip_l_phantom_bowl_sentence_is_explained_by_an_overlap_that_never_moves():
    _, expl = explain_clip(CLIP_L)
    bowl = next(s for s in expl.sentences if s.tokens == ("LH_P1", "bowl", "Pour", "pot"))
    assert bowl.wrong and not next(s for s in expl.sentences if s.tokens[0] == "RH_P1").wrong
    by_stage = {}
    for e in bowl.evidence:
        by_stage.setdefault(e.stage, []).append(e)
    hold, = by_stage["hand_object"]
    assert hold.passed and hold.hand == "LH_P1" and hold.object == "bowl_6"
    assert hold.frames == (bowl.start, bowl.end) and 0 <= hold.distance_max <= hold.threshold == 0.02
    motion, = by_stage["motion"]
    assert not motion.passed and "never moved" in motion.detail             # the bowl never moves
    link, = by_stage["tool_object"]
    assert link.passed and link.object == "bowl_6–pot_1" and link.distance_max <= 0.02
    assert "never moved" in bowl.cause and "bowl_6–pot_1" in bowl.cause      # the cause, in words
    assert by_stage["K1"][0].passed and by_stage["eq1"][0].detail.startswith("P(action | bowl, pot): Pour")
    assert by_stage["tree"][0].passed and "(HP" in by_stage["tree"][0].detail
    spoon = next(s for s in expl.sentences if s.tokens[0] == "RH_P1")
    assert next(e for e in spoon.evidence if e.stage == "motion").passed   # the spoon is really moved
    assert "bowl_6 never moved" in markdown(bowl) and "NOT IN THE TRUTH" in text(expl)


def k1_clip(hold_frames):
    """RH_P1 holds a spoon (resting in a pot) only during ``hold_frames``."""
    b = ClipBuilder(LABELS, 30)
    b.object(1, range(30), [120, 120, 200, 200], "spoon")
    b.object(2, range(30), [180, 180, 300, 300], "pot")
    b.hand(0, "right", hold_frames, [100, 100, 140, 140])
    b.hand(0, "left", range(30), [500, 20, 540, 60])
    return b.build()


def test_a_k1_near_miss_names_the_link_its_length_and_k1():
    det = k1_clip(range(10, 14))                                            # 4 frames
    result = pipeline.run(det, Params(k1=5))
    assert not result.sentences
    miss, = explain(result, missing=[("RH_P1", "spoon", "Stir", "pot")]).missing
    assert miss.stage == "K1"
    assert miss.detail.startswith("RH_P1–spoon_1 lasted 4 frames < K1 = 5") and miss.frames == (10, 13)
    assert miss.to_dict() == {"tokens": ["RH_P1", "spoon", "Stir", "pot"], "stage": "K1", "detail": miss.detail}
    # with K1 = 4 the link is kept: the miss moves on to the next stage that rejects it, or none
    after = explain(pipeline.run(det, Params(k1=4, k2=4)), missing=[("RH_P1", "spoon", "Stir", "pot")])
    assert after.missing[0].stage != "K1"


def test_a_distance_near_miss_says_how_far():
    b = ClipBuilder(LABELS, 30)
    b.object(1, range(30), [160, 100, 200, 140], "spoon")                  # 20 px right of the hand
    b.hand(0, "right", range(30), [100, 100, 140, 140])
    result = pipeline.run(b.build(), Params(hand_object_threshold=0.02))   # 0.02 × 734 px ≈ 14.7 px
    miss, = explain(result, missing=[("RH_P1", "spoon", "Stir", "pot")]).missing
    assert miss.stage == "hand_object" and "never within the threshold: closest 0.027 > 0.02" in miss.detail


def test_contact_cues_of_a_pairing_are_summarised_over_the_links_frames():
    det = k1_clip(range(30))
    result = pipeline.run(det, Params())
    object.__setattr__(result.pairing, "cues", {})                          # no cues: nothing said
    hold = next(e for e in explain(result).sentences[0].evidence if e.stage == "hand_object")
    assert "cues" not in hold.detail
    overlap = np.linspace(0.0, 1.0, 30)[:, None].repeat(len(det.hands), axis=1)
    object.__setattr__(result.pairing, "cues", {"overlap": overlap})         # as the contact-cue helper adds
    hold = next(e for e in explain(result).sentences[0].evidence if e.stage == "hand_object")
    assert "cues: overlap 0–1" in hold.detail


def test_explain_command_prints_the_issues_json_shape():
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["explain", str(CLIP_L), "--json"]) == 0
    doc = json.loads(out.getvalue())
    assert set(doc) == {"sentences", "missing"}
    for s in doc["sentences"]:
        assert set(s) == {"index", "tokens", "start", "end", "evidence"}
        assert all(set(e) == EVIDENCE_KEYS for e in s["evidence"])
    assert [s["tokens"] for s in doc["sentences"]][1] == ["LH_P1", "bowl", "Pour", "pot"]
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["explain", str(CLIP_L), "--sentence", "2", "--tool-object-threshold", "0.0"]) == 2
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["explain", str(CLIP_L), "--sentence", "2"]) == 0
    assert out.getvalue().startswith("[2] LH_P1 bowl Pour pot") and "never moved" in out.getvalue()


def test_the_recording_holds_one_explanation_per_sentence(tmp_path):
    from rerun.chunk import RrdReader
    from collabviz.recording import write_rrd
    clip = open_clip(CLIP_L)
    result = pipeline.run(clip.detections)
    path = write_rrd(result, tmp_path / "l.rrd", None, verdict(clip, result))
    summary = RrdReader(str(path)).store().summary()
    assert "/sentences/1/explain" in summary and "/sentences/2/explain" in summary
    assert "/sentences/3/explain" not in summary
