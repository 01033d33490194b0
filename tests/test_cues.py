"""Contact cues: registry → Params, presets, each cue's physics on hand-made scenes,
the contact preset on the sample clips and on the real Something-Else annotations."""

import argparse
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from pipeline import Params, ParamsError, cues, run
from pipeline import params as pm
from pipeline.pairing import pair
from pipeline.synthetic import ClipBuilder

from conftest import ROOT, shared

CONTACT = Params.preset("contact")


# --- registry and presets ---------------------------------------------------

def test_every_cue_knob_is_a_params_field_with_a_flag():
    names = {f.name for f in dataclasses.fields(Params)}
    assert set(cues.knobs()) <= names
    parser = argparse.ArgumentParser()
    pm.add_arguments(parser)
    flags = {a.option_strings[0] for a in parser._actions if a.option_strings}
    assert {pm.flag(f) for f in dataclasses.fields(Params)} | {"--preset"} <= flags
    assert len({c.name for c in cues.CUES}) == len(cues.CUES)
    assert {c.name for c in cues.CUES} >= {"distance", "tool_distance", "overlap", "comotion",
                                           "tool_motion"}


def test_paper_is_the_default_and_turns_every_extra_cue_off():
    paper = Params.preset("paper")
    assert paper == Params()
    active = {c.name for c in cues.CUES if c.active(paper)}
    assert active == {"distance", "tool_distance"}
    assert {c.name for c in cues.CUES if c.active(CONTACT)} > active
    with pytest.raises(ParamsError, match="unknown preset 'nope'"):
        Params.preset("nope")


def test_precedence_preset_then_file_then_flags(tmp_path):
    parser = argparse.ArgumentParser()
    parser.add_argument("--params")
    pm.add_arguments(parser)
    path = tmp_path / "p.toml"
    path.write_text("[params]\ncomotion_min_follow = 0.7\nk1 = 4\n")  # a file setting only some keys
    got = pm.from_arguments(parser.parse_args(["--preset", "contact", "--params", str(path), "--k1", "6"]))
    assert got.comotion_window == CONTACT.comotion_window      # from the preset
    assert got.comotion_min_follow == 0.7                      # the file beats the preset
    assert got.k1 == 6                                         # flags beat the file
    assert pm.from_arguments(parser.parse_args([])) == Params()
    assert CONTACT.to_toml() != Params().to_toml()
    CONTACT.save_toml(path)
    assert Params.load_toml(path) == CONTACT


def test_every_command_taking_parameters_has_preset():
    for command in ("run", "eval", "params"):
        r = subprocess.run([sys.executable, "-m", "collabviz", command, "--help"],
                           capture_output=True, text=True, cwd=ROOT)
        assert "--preset {paper,contact}" in r.stdout, command
    r = subprocess.run([sys.executable, "-m", "collabviz", "params", "--preset", "contact"],
                       capture_output=True, text=True, cwd=ROOT, check=True)
    assert f"comotion_window = {CONTACT.comotion_window}" in r.stdout


# --- each cue on a scene made by hand -----------------------------------------

def box(cx, cy, w=40, h=40):
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def scene(hand_at, object_at, frames=60, other=None):
    b = ClipBuilder(["cup", "pot"], frames, 640, 360, fps=30.0)
    b.hand(0, "right", range(frames), lambda f: box(*hand_at(f)))
    b.object(1, range(frames), lambda f: box(*object_at(f), 60, 40), "cup")
    if other is not None:
        b.object(2, range(frames), lambda f: box(*other(f), 90, 60), "pot")
    return b.build()


def test_comotion_refuses_a_hand_sweeping_over_a_still_object():
    det = scene(lambda f: (100 + 8 * f, 200), lambda f: (300, 200))   # passes over the cup
    paper, contact = pair(det, Params()), pair(det, CONTACT)
    assert (paper.kept_object[:, 0] == 0).sum() >= 5
    assert (contact.raw_object[:, 0] == 0).sum() < (paper.raw_object[:, 0] == 0).sum()
    assert (contact.kept_object[:, 0] == -1).all()
    assert np.nanmax(contact.cues["comotion"][:, 0]) < CONTACT.comotion_min_follow


def test_comotion_keeps_a_carried_object_and_one_held_still():
    carried = scene(lambda f: (100 + 5 * f, 200), lambda f: (110 + 5 * f, 205))
    assert (pair(carried, CONTACT).kept_object[:, 0] == 0).all()
    assert np.nanmin(pair(carried, CONTACT).cues["comotion"][:, 0]) > 0.5
    held_still = scene(lambda f: (300, 200), lambda f: (310, 205))    # the trap: holding still is real
    p = pair(held_still, CONTACT)
    assert (p.kept_object[:, 0] == 0).all() and np.isnan(p.cues["comotion"][:, 0]).all()


def test_tool_motion_needs_a_tool_beside_its_target_to_move():
    pot = lambda f: (380, 205)  # noqa: E731  the cup sits just beside the pot (gap 5 px)
    still = scene(lambda f: (300, 200), lambda f: (300, 205), other=pot)
    assert (pair(still, Params()).kept_target[:, 0] == 1).all()
    p = pair(still, CONTACT)
    assert (p.kept_object[:, 0] == 0).all() and (p.raw_target[:, 0] == -1).all()
    assert np.nanmax(p.cues["tool_motion"][:, 0]) < CONTACT.tool_min_motion
    tipping = scene(lambda f: (300, 200 + 12 * np.sin(f / 3)), lambda f: (300, 205 + 12 * np.sin(f / 3)),
                    other=pot)
    assert (pair(tipping, CONTACT).kept_target[:, 0] == 1).mean() > 0.8
    # a tool held in or over its target (boxes overlapping) needs no motion: clip (g)'s bowl
    over = scene(lambda f: (330, 200), lambda f: (335, 205), other=pot)
    p = pair(over, CONTACT)
    assert (p.kept_target[:, 0] == 1).all() and np.isnan(p.cues["tool_motion"][:, 0]).all()


def test_overlap_cue_measures_the_covered_fraction_of_the_hand():
    det = scene(lambda f: (300, 200), lambda f: (335, 200))  # hand x 280-320, cup x 305-365: 15/40
    p = pair(det, Params(min_hand_overlap=0.5))
    assert np.allclose(p.cues["overlap"][:, 0], 15 / 40)
    assert (p.raw_object[:, 0] == -1).all()
    assert (pair(det, Params(min_hand_overlap=0.3)).raw_object[:, 0] == 0).all()


def hoa_scene(left_state, right_state="P", frames=30):
    """As ``collabviz import epic-hoa`` writes one: a right hand on a cup the detector
    sees it hold (P), the cup just beside a pot (it pours into it), and a left hand
    whose box overlaps the pot as it passes in front, with what the detector says
    about the left hand (N: no contact)."""
    b = ClipBuilder(["cup", "pot"], frames, 640, 360, fps=30.0)
    b.hand(0, "right", range(frames), box(400, 200), contact=right_state)
    b.hand(0, "left", range(frames), box(480, 200), contact=left_state)
    b.object(1, range(frames), box(410, 205, 60, 40), "cup")
    b.object(2, range(frames), box(480, 210, 60, 60), "pot")
    return b.build()


def test_detector_contact_refuses_a_phantom_pair_the_boxes_make():
    det = hoa_scene("N")
    left, right = 0, 1
    paper = pair(det, Params())
    assert (paper.kept_object[:, left] == 1).all() and (paper.kept_object[:, right] == 0).all()
    assert (pair(det, CONTACT).kept_object[:, left] == 1).all()        # off in the contact preset too
    for setting in ("object", "portable"):
        p = pair(det, Params(detector_contact=setting))
        assert (p.raw_object[:, left] == -1).all(), setting               # the phantom pair goes
        assert (p.kept_object[:, right] == 0).all(), setting              # the held cup stays
    assert (paper.cues["detector_contact"][:, left] == cues.BY_NAME["detector_contact"].states.index("N")).all()
    # the sentence: two hands (the left "holding" the pot) without the cue, the cup on a free pot with it
    assert [s.hands for s in run(det, Params()).sentences] == [tuple(det.hands[::-1])]
    assert [s.hands for s in run(det, Params(detector_contact="object")).sentences] == [(det.hands[right],)]
    # which states admit: object (O, P, F), portable (P only); a hand with no state admits
    for state, by_object, by_portable in (("S", False, False), ("O", True, False), ("F", True, False),
                                          ("P", True, True), (None, True, True)):
        det = hoa_scene(state)
        for setting, admitted in (("object", by_object), ("portable", by_portable)):
            linked = (pair(det, Params(detector_contact=setting)).kept_object[:, left] == 1).all()
            assert linked == admitted, (state, setting)
    assert hoa_scene(None, None).hand_contact is None                     # no state anywhere: none kept


def test_explain_names_the_detector_contact_cue_where_it_refuses_a_link():
    from pipeline.explain import explain
    result = run(hoa_scene("N"), Params(detector_contact="object"))
    two_hands = tuple(s.tokens for s in run(hoa_scene("N"), Params()).sentences)[0]
    miss, = explain(result, missing=[two_hands]).missing
    assert miss.stage == "hand_object", miss
    assert "LH_P1–pot_2 within the threshold in 30 frames (first 0) but the detector_contact cue refused it " \
           "in 30 of them (first 0, state N)" in miss.detail, miss.detail
    hold = next(e for s in explain(result).sentences for e in s.evidence
                if e.stage == "hand_object" and e.hand == "RH_P1")
    assert "detector_contact P" in hold.detail, hold.detail     # a kept link: the states it saw, by name


def test_cue_values_are_reported_per_frame_and_hand():
    b = ClipBuilder(["cup"], 20, fps=30.0)
    b.hand(0, "right", range(10), box(100, 100)).hand(0, "left", range(20), box(400, 100))
    b.object(1, range(20), box(110, 100, 60, 40), "cup")
    p = pair(b.build(), CONTACT)
    assert set(p.cues) == {c.name for c in cues.CUES}
    left, right = 0, 1  # hands are ordered left before right
    for name, values in p.cues.items():
        assert values.shape == (20, 2), name
    assert np.isnan(p.cues["distance"][10:, right]).all()        # the right hand is gone
    assert (p.cues["distance"][:10, right] == 0).all()             # overlapping: gap 0
    assert (p.cues["distance"][:, left] > 0.3).all()               # far: its nearest, unpaired
    assert np.isnan(p.cues["tool_motion"][:, left]).all()          # holds no tool


# --- the contact preset on the sample clips and on real annotations ----------

def test_contact_preset_on_the_sample_clips(tmp_path):
    subprocess.run([sys.executable, "-m", "collabviz", "eval", "sample_clips", "--preset", "contact",
                    "--out", str(tmp_path)], check=True, capture_output=True, cwd=ROOT)
    report = json.loads((tmp_path / "eval.json").read_text())
    ok = {c["name"][0] for c in report["clips"] if c["correct"]}
    assert report["correct"] >= 11 and "l" in ok, ok
    holding = {c["name"][0]: [g for g in c["generated"] if "Holding" in g] for c in report["clips"]}
    assert all(holding[k] for k in "cef"), holding
    assert report["params"]["comotion_window"] == CONTACT.comotion_window


def test_contact_preset_on_real_something_else_annotations(tmp_path):
    from collabviz.importers.something_else import import_something_else
    from collabviz.evaluate import evaluate
    data = shared("data", "something-else")
    import_something_else(data / "annots_dev.json", data / "phases_dev.csv", tmp_path)
    paper = evaluate(tmp_path, Params())["contact"]
    # the measured baseline of ../shared/README.md, reproduced
    assert (paper["recall"], paper["specificity"], paper["balanced_accuracy"]) == (0.9939, 0.2428, 0.6183)
    assert paper["frames"] == 825 and len(paper["clips"]) == 32
    contact = evaluate(tmp_path, CONTACT)["contact"]
    assert contact["balanced_accuracy"] >= 0.80 and contact["recall"] >= 0.85, contact


def test_cue_series_are_in_the_recording(tmp_path):
    from rerun.chunk import RrdReader
    from collabviz.recording import write_rrd
    import pipeline
    det = pipeline.load_detections(ROOT / "sample_clips" / "l-not-touching-the-bowl" / "detections.json")
    out = write_rrd(run(det, CONTACT), tmp_path / "l.rrd")
    summary = RrdReader(str(out)).store().summary()
    for name in ("comotion", "tool_motion", "distance"):
        assert f"/cues/{name}/LH_P1 " in summary, name


def test_padded_boxes_are_kept_for_the_two_newest_windows_only():
    """A memo re-uses one Pairs across every window a user tries: its padded
    copies must not pile up (each is the clip's boxes again)."""
    import numpy as np

    from pipeline.cues import Pairs
    boxes, ok = np.arange(40.0).reshape(5, 2, 4), np.ones((5, 2), bool)
    pairs = Pairs(boxes, ok, boxes, ok, 100.0, 30.0)
    for pad in (1, 2, 3, 4, 2):
        anchor, _ = pairs.padded(pad)
        assert np.isnan(anchor[: 2 * pad]).all() and (anchor[2 * pad: 2 * pad + 10] == boxes.reshape(-1, 4)).all()
    assert list(pairs._padded) == [4, 2]
