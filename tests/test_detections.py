import json
import subprocess
import sys

import numpy as np
import pytest

from pipeline import DetectionsError, load_detections, parse_detections
from pipeline.synthetic import ClipBuilder


def doc():
    b = ClipBuilder(["pot", "spoon"], 10, name="d")
    b.hand(0, "right", range(3), [10, 10, 20, 20]).object(4, range(3), [15, 15, 40, 40], "pot")
    return b.document()


def problems(mutate) -> list[str]:
    d = doc()
    mutate(d)
    with pytest.raises(DetectionsError) as e:
        parse_detections(d, source="clip.json")
    return e.value.problems


def test_valid_document_becomes_dense_arrays():
    det = parse_detections(doc())
    assert det.hand_box.shape == (10, 1, 4) and det.object_probs.shape == (10, 1, 2)
    assert det.tracks == (4,) and det.hands[0].token == "RH_P1"
    assert det.hand_present[:3].all() and not det.hand_present[3:].any()  # missing frames = gaps
    assert np.array_equal(det.listed_frames, [0, 1, 2])


def test_round_trip_through_to_dict():
    det = parse_detections(doc())
    again = parse_detections(json.loads(json.dumps(det.to_dict())))
    assert np.allclose(again.object_box, det.object_box, equal_nan=True)


@pytest.mark.parametrize("mutate, expected", [
    (lambda d: d["frames"][1]["hands"][0].__setitem__("box", [10, 10, float("nan"), 20]),
     "frame 1: hands[0].box: coordinates must be finite"),
    (lambda d: d["frames"][0]["hands"][0].__setitem__("box", [30, 10, 20, 20]), "frame 0: hands[0].box: inverted box"),
    (lambda d: d["frames"][2]["objects"][0].__setitem__("probs", [1.0]), "frame 2: objects[0].probs: expected 2 probabilities"),
    (lambda d: d["frames"][2]["objects"][0].__setitem__("probs", [0.5, 0.2]), "frame 2: objects[0].probs: probabilities sum to 0.7000"),
    (lambda d: d["frames"][0]["objects"][0].__setitem__("score", -0.1), "frame 0: objects[0].score: expected a non-negative"),
    (lambda d: d["frames"][1]["hands"][0].__setitem__("side", "middle"), "frame 1: hands[0].side: unknown side 'middle'"),
    (lambda d: d["frames"][1]["hands"].append(dict(d["frames"][1]["hands"][0])), "frame 1: hands[1]: duplicate hand person=0 side='right'"),
    (lambda d: d["frames"][0].__setitem__("index", 10), "frame 10: index: out of range 0..9"),
    (lambda d: d["frames"][1].__setitem__("index", 0), "frame 0: index: frame listed twice"),
    (lambda d: d.__setitem__("format", "other"), "format: expected 'collabviz.detections'"),
])
def test_each_problem_names_file_frame_and_field(mutate, expected):
    found = problems(mutate)
    assert any(p.startswith("clip.json: ") and expected in p for p in found), found


def test_all_problems_are_reported_together():
    def two(d):
        d["frames"][0]["hands"][0]["side"] = "up"
        d["frames"][2]["objects"][0]["score"] = -1
    assert len(problems(two)) == 2


def test_cli_prints_one_line_per_problem_and_exits_nonzero(tmp_path):
    d = doc()
    d["frames"][0]["hands"][0]["side"] = "up"
    d["frames"][1]["objects"][0]["probs"] = [0.1]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    out = subprocess.run([sys.executable, "-m", "collabviz", "run", str(path)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in out.stderr
    assert "frame 0: hands[0].side" in lines[0] and "frame 1: objects[0].probs" in lines[1]


def test_unreadable_and_non_json_files(tmp_path):
    with pytest.raises(DetectionsError, match="cannot read"):
        load_detections(tmp_path / "missing.json")
    bad = tmp_path / "x.json"
    bad.write_text("{nope")
    with pytest.raises(DetectionsError, match="not JSON: .* line 1"):
        load_detections(bad)


def test_optional_person_boxes_are_validated_and_kept():
    d = doc()
    d["frames"][0]["persons"] = [{"id": 0, "box": [0, 0, 50, 90], "score": 0.8}]
    det = parse_detections(d)
    assert det.person_ids == (0,) and det.person_box.shape == (10, 1, 4)
    assert parse_detections(json.loads(json.dumps(det.to_dict()))).person_ids == (0,)
    d["frames"][1]["persons"] = [{"id": -1, "box": [0, 0, 50, 90], "score": 0.8}]
    with pytest.raises(DetectionsError, match="frame 1: persons\\[0\\].id"):
        parse_detections(d)
