"""`collabviz import something-else`: real annotations → clip folders, edge cases, bad input."""

import json
import subprocess
import sys

import pipeline
from collabviz.contact_eval import load_contact

from conftest import ROOT, shared


def cli(*args):
    return subprocess.run([sys.executable, "-m", "collabviz", *args], capture_output=True, text=True,
                          cwd=ROOT)


def label(category, annotation, x1, y1, x2, y2):
    return {"box2d": {"x1": x1, "y1": y1, "x2": x2, "y2": y2}, "category": category,
            "gt_annotation": annotation}


def write_inputs(tmp_path, frames, phases="v,1,1-2,3-4,5-6"):
    annots, csv = tmp_path / "annots.json", tmp_path / "phases.csv"
    annots.write_text(json.dumps({"v": frames}))
    csv.write_text("video_id,action_id,approach,action,leave\n" + phases + "\n")
    return annots, csv


def test_the_real_annotations_import_to_loadable_clips(tmp_path):
    data = shared("data", "something-else")
    r = cli("import", "something-else", str(data / "annots_dev.json"), str(data / "phases_dev.csv"),
            "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    folders = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    assert len(folders) == 32
    annotated = 0
    for d in folders:
        det = pipeline.load_detections(d / "detections.json")
        truth = load_contact(d / "contact.json")
        assert [h.token for h in det.hands] == ["RH_P1"] and det.clip.fps == 12.0
        annotated += sum(e - s + 1 for s, e in truth["RH_P1"].annotated)
    assert annotated == 825  # the hand frames inside the phases, as ../shared/README.md counts them
    det = pipeline.load_detections(tmp_path / "10116" / "detections.json")
    assert det.labels == ("red marker",) and det.num_frames == 20
    doc = json.loads((tmp_path / "1040" / "contact.json").read_text())
    assert doc["hands"]["RH_P1"]["contact"] == [{"start": 8, "end": 19}]   # action 9-20, 1-based
    assert doc["phases"] == {"approach": [0, 7], "action": [8, 19], "leave": [20, 35]}


def test_a_reused_object_id_keeps_both_boxes_as_distinct_tracks(tmp_path):
    frame = lambda n, extra: {"name": f"v/{n:04d}.jpg", "labels": [  # noqa: E731
        label("hand", "object hand", 10, 10, 50, 50), label("cup", "object 0", 100, 10, 140, 50), *extra]}
    frames = [frame(1, []), frame(2, [label("cup", "object 0", 20, 60, 60, 90)]),
              frame(3, [label("cup", "object 0", 22, 60, 62, 90)]), frame(5, [])]
    annots, csv = write_inputs(tmp_path, frames)
    r = cli("import", "something-else", str(annots), str(csv), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    det = pipeline.load_detections(tmp_path / "out" / "v" / "detections.json")
    assert len(det.tracks) == 2 and det.object_present[1:3].all() and det.object_present[0].tolist() == [True, False]
    # the cup seen alone in frame 1 keeps its track when a second "object 0" appears beside it
    assert det.tracks == (0, 100)
    assert det.object_box[1, 0].tolist() == [100, 10, 140, 50] and det.object_box[1, 1].tolist() == [20, 60, 60, 90]
    assert det.object_box[2, 1].tolist() == [22, 60, 62, 90]
    assert det.num_frames == 5 and not det.hand_present[3]            # frame 4 missing: a gap; no frames past the last annotated
    truth = load_contact(tmp_path / "out" / "v" / "contact.json")["RH_P1"]
    assert truth.annotated == ((0, 2), (4, 4)) and [(s.start, s.end) for s in truth.contact] == [(2, 3)]


def test_bad_input_is_one_line_and_writes_nothing(tmp_path):
    good = [{"name": "v/0001.jpg", "labels": [label("hand", "object hand", 1, 1, 5, 5)]}]
    annots, csv = write_inputs(tmp_path, good, phases="v,1,1-2,4-3,-")
    out = tmp_path / "out"
    r = cli("import", "something-else", str(annots), str(csv), "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"collabviz: {csv}: line 2: action: expected 'first-last' (1-based) or '-', got '4-3'"
    assert not out.exists()
    bad = [*good, {"name": "v/0002.jpg", "labels": [label("cup", "object 0", 1, 1, "x", 5)]}]
    annots, csv = write_inputs(tmp_path, bad)
    r = cli("import", "something-else", str(annots), str(csv), "--out", str(out))
    assert r.returncode == 2 and "video v: frame 2: labels[0]: box2d" in r.stderr and not out.exists()
