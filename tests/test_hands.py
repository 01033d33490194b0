"""The hand detector (MediaPipe palm + landmarks), whose hand, the format's keypoints and owner rule.

The real-model tests run MediaPipe's models from ../shared on real photos
(skipped when it is absent). The sample clips are rendered cartoons (a hand is
a lettered circle), which no hand model takes for a hand, so the close-up is a
crop of a real photo (COCO 294 cut to the man's hands and forearms: no head,
no torso).
"""

import dataclasses
import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from conftest import ROOT, shared
from pipeline.detections import DetectionsError, parse_detections
from pipeline.perception.landmarks import crop_matrix, landmark_rect
from pipeline.perception.owners import Wrist, group_by_track, wrist_owners
from pipeline.perception.palms import ANCHORS, Palms, RotatedRect, palm_rect, upright_angle, weighted_nms

COCO_294 = ("images", "COCO_val2014_000000000294.jpg")
#: where the man's hands are in COCO 294 (looked up in the photo): the raised one holding a
#: pan's handle, and the lower one held out palm up (a wedding ring: his left)
RAISED_HAND, LOWER_HAND = (292, 176), (362, 328)
TOLERANCE = 25  # px, on a 640 × 427 photo


# --- palms: anchors, decoding, NMS, the crop -------------------------------------------

def test_anchors_are_mediapipes_layout():
    assert ANCHORS.shape == (2016, 2)
    # stride 8: 24 × 24 cells, 2 anchors each, row by row; then stride 16: 12 × 12 cells, 6 each
    assert np.allclose(ANCHORS[0], ANCHORS[1]) and np.allclose(ANCHORS[0], [0.5 / 24, 0.5 / 24])
    assert np.allclose(ANCHORS[2], [1.5 / 24, 0.5 / 24]) and np.allclose(ANCHORS[48], [0.5 / 24, 1.5 / 24])
    assert np.allclose(ANCHORS[1152:1158], [0.5 / 12, 0.5 / 12]) and np.allclose(ANCHORS[1158], [1.5 / 12, 0.5 / 12])
    assert np.allclose(ANCHORS[-1], [11.5 / 12, 11.5 / 12])


def test_weighted_nms_averages_a_cluster_by_score_and_keeps_apart_palms():
    boxes = np.array([[0.0, 0, 10, 10], [1, 0, 11, 10], [50, 50, 60, 60]])
    keypoints = np.zeros((3, 7, 2))
    keypoints[:, 0] = [[0, 0], [4, 4], [55, 55]]
    out = weighted_nms(Palms(boxes, keypoints, np.array([0.9, 0.3, 0.6])))
    assert np.allclose(out.scores, [0.9, 0.6])  # the best's score, best first
    assert np.allclose(out.boxes[0], [0.25, 0, 10.25, 10])  # (0.9 * 0 + 0.3 * 1) / 1.2
    assert np.allclose(out.keypoints[0, 0], [1, 1]) and np.allclose(out.boxes[1], boxes[2])


def test_crop_turns_the_hand_upright():
    up, right = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    assert upright_angle(up, np.array([0.0, -10.0])) == pytest.approx(0.0)          # fingers up: no turn
    assert upright_angle(right, np.array([10.0, 0.0])) == pytest.approx(math.pi / 2)  # fingers right
    # the crop's top-centre is where the fingers point; its centre is the rect's centre
    rect = RotatedRect(100.0, 50.0, 40.0, math.pi / 2)
    m = crop_matrix(rect, 224)
    apply = lambda u, v: m[:, :2] @ [u, v] + m[:, 2]  # noqa: E731
    assert np.allclose(apply(112, 112), [100, 50]) and np.allclose(apply(112, 0), [120, 50])
    # a palm pointing right is shifted towards its fingers and grown 2.6x
    keypoints = np.zeros((7, 2))
    keypoints[0], keypoints[2] = [0, 5], [10, 5]
    crop = palm_rect(np.array([0.0, 0, 10, 10]), keypoints)
    assert crop.cx == pytest.approx(10.0) and crop.cy == pytest.approx(5.0) and crop.side == pytest.approx(26.0)


def test_next_crop_from_landmarks_follows_the_hand():
    rng = np.random.default_rng(0)
    points = rng.uniform([200, 100], [260, 190], (21, 2))
    points[0] = [230, 190]  # wrist below, fingers up
    points[[5, 9, 13]] = [[215, 140], [230, 135], [245, 140]]
    rect = landmark_rect(points)
    assert abs(rect.angle) < 0.2 and 200 < rect.cx < 260 and 100 < rect.cy < 190
    assert rect.side > 90  # 2× the landmarks' extent: room to move before the next frame


# --- whose hand --------------------------------------------------------------------------

def test_wrist_owners_inside_then_nearest_one_to_one_and_within_reach():
    boxes = np.array([[0.0, 0, 20, 20], [100, 100, 120, 120], [400, 400, 410, 410]])
    wrists = [Wrist(0, "left", 10, 10), Wrist(0, "right", 125, 110), Wrist(1, "left", 12, 12)]
    owners = wrist_owners(boxes, wrists, reach=1.0)
    assert owners[0] == (0, "wrist-inside") or owners[0] == (2, "wrist-inside")
    assert owners[1] == (1, "wrist-nearest")
    assert owners[2] is None  # the nearest wrist is far beyond one hand size
    # two hands on one wrist: only one takes it
    both = wrist_owners(np.array([[0.0, 0, 20, 20], [2, 2, 22, 22]]), [Wrist(0, "left", 10, 10)], 1.0)
    assert sorted(o is None for o in both) == [False, True]


def loose(track, right, x, score=0.9):
    return {"track": track, "right": right, "box": [x, 100, x + 40, 140], "score": score}


def test_two_left_hands_seen_together_make_two_persons():
    frames = [[loose(0, 0.1, 100), loose(1, 0.1, 500), loose(2, 0.9, 160)] for _ in range(3)]
    group_by_track(frames, first_id=0, width=640)
    people = {(h["person"], h["side"]) for h in frames[0]}
    assert people == {(0, "left"), (1, "left"), (0, "right")}  # the right hand joins the nearer left
    assert all(h["assigned"] == "tracks" for f in frames for h in f)


def test_persons_fixes_the_count_and_drops_the_weaker_clash():
    frames = [[loose(0, 0.1, 100), loose(1, 0.1, 500, score=0.5), loose(2, 0.9, 160)] for _ in range(2)]
    group_by_track(frames, first_id=3, width=640, persons=1)
    kept = [(h["person"], h["side"]) for h in frames[0] if not h.get("drop")]
    assert sorted(kept) == [(3, "left"), (3, "right")]
    assert [h.get("drop", False) for h in frames[0]] == [False, True, False]
    assert all(h["assigned"] == "persons" for h in frames[0] if not h.get("drop"))


def test_hands_apart_in_time_are_one_person():
    frames = [[loose(0, 0.9, 100)], [], [loose(1, 0.9, 300)]]
    group_by_track(frames, first_id=0, width=640)
    assert frames[0][0]["person"] == frames[2][0]["person"] == 0


# --- the v1 format -------------------------------------------------------------------------

def hand_doc(**hand_fields):
    hand = {"person": 0, "side": "right", "box": [10, 10, 50, 50], "score": 0.9, **hand_fields}
    return {"format": "collabviz.detections", "version": 1,
            "clip": {"name": "c", "fps": 30, "width": 100, "height": 100, "num_frames": 2},
            "labels": ["pot"], "frames": [{"index": 1, "hands": [hand], "objects": []}]}


def test_keypoints_and_owner_rule_are_read_and_written_back():
    kp = [float(v) for v in range(42)]
    det = parse_detections(hand_doc(keypoints=kp, assigned="wrist-nearest"))
    assert det.hand_keypoints.shape == (2, 1, 21, 2) and np.isnan(det.hand_keypoints[0]).all()
    assert np.allclose(det.hand_keypoints[1, 0].reshape(-1), kp) and det.hand_assigned[1, 0] == 1
    again = det.to_dict()["frames"][0]["hands"][0]
    assert again["keypoints"] == kp and again["assigned"] == "wrist-nearest"
    plain = parse_detections(hand_doc())
    assert plain.hand_keypoints is None and plain.hand_assigned is None


@pytest.mark.parametrize("field,value,message", [
    ("keypoints", list(range(40)), "frame 1: hands[0].keypoints: expected 42 numbers (21 landmarks as x, y pixels), got 40 values"),
    ("keypoints", [0] * 41 + [float("nan")], "frame 1: hands[0].keypoints: coordinates must be finite numbers"),
    ("keypoints", "x", "frame 1: hands[0].keypoints: expected 42 numbers"),
    ("assigned", "guess", "frame 1: hands[0].assigned: expected one of wrist-inside, wrist-nearest, wrist-box, "
                          "tracks, persons"),
])
def test_bad_keypoints_or_rule_is_one_line_naming_frame_and_field(field, value, message):
    with pytest.raises(DetectionsError) as err:
        parse_detections(hand_doc(**{field: value}), source="d.json")
    assert len(err.value.problems) == 1 and err.value.problems[0].startswith("d.json: " + message)


def test_schema_describes_keypoints_and_owner_rule():
    from pipeline.schema import detections_schema
    hand = detections_schema()["properties"]["frames"]["items"]["properties"]["hands"]["items"]["properties"]
    assert hand["keypoints"]["minItems"] == hand["keypoints"]["maxItems"] == 42
    assert set(hand["assigned"]["enum"]) == {"wrist-inside", "wrist-nearest", "wrist-box", "tracks", "persons", None}


def test_explain_quotes_the_stored_owner_rule():
    from pipeline import run
    from pipeline.explain import explain
    from pipeline.synthetic import random_clip
    det = random_clip(300, persons=1, objects=6, seed=3)
    codes = np.where(det.hand_present, 3.0, np.nan)  # "tracks" everywhere ...
    codes[:, 0] = np.where(det.hand_present[:, 0], 0.0, np.nan)  # ... but hand 0 by its wrist
    result = run(dataclasses.replace(det, hand_assigned=codes))
    lines = [e.detail for s in explain(result).sentences for e in s.evidence if e.stage == "detections"]
    assert lines, "no sentence of the clip names an owner rule"
    token0 = det.hands[0].token
    assert any(line.startswith(f"{token0}: person and side by wrist-inside") for line in lines)
    assert all("tracks (grouped by track" in line for line in lines if not line.startswith(token0))
    assert not any(e.stage == "detections" for s in explain(run(det)).sentences for e in s.evidence)


# --- the recording ---------------------------------------------------------------------------

def test_recording_draws_landmarks_as_a_skeleton():
    import pipeline
    from collabviz.recording import clip_chunks
    from collabviz.views.base import Content
    from pipeline.perception.landmarks import HAND_SKELETON
    det = parse_detections(hand_doc(keypoints=[float(v) for v in range(42)]))
    chunks = clip_chunks(Content(pipeline.run(det)))
    points = [c.to_record_batch() for c in chunks if str(c.entity_path) == "/scene/hands/RH_P1/keypoints"]
    shown = [rb for rb in points if "Points2D:positions" in rb.schema.names]
    assert shown and [len(p) for p in shown[0].column("Points2D:positions").to_pylist()] == [0, 21]  # frame 0 clears
    assert shown[0].column("Points2D:keypoint_ids").to_pylist()[1] == list(range(21))
    contexts = [c.to_record_batch().column("AnnotationContext:context").to_pylist()[0] for c in chunks
                if str(c.entity_path) == "/scene/hands"
                and "AnnotationContext:context" in c.to_record_batch().schema.names]
    bones = contexts[0][0][0]["class_description"]["keypoint_connections"]
    assert len(bones) == len(HAND_SKELETON) == 21
    assert {tuple(b.values()) for b in bones} == set(HAND_SKELETON)
    assert "/scene/hands/RH_P1/keypoints" not in {str(c.entity_path) for c in clip_chunks(Content(pipeline.run(parse_detections(hand_doc()))))}


# --- real models on real photos ------------------------------------------------------------------

def models():
    return (str(shared("models", "palm_detection_full.onnx")), str(shared("models", "hand_landmark_full.onnx")),
            str(shared("models", "movenet-multipose.onnx")))


def cli(*args):
    return subprocess.run([sys.executable, "-m", "collabviz", *args], capture_output=True, text=True, cwd=ROOT)


def detect_hands(tmp_path, image, *flags):
    out = tmp_path / "d.json"
    r = cli("detect", str(image), *flags, "--cache", "off", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    return [h for f in doc["frames"] for h in f["hands"]], doc


def centre(hand):
    x1, y1, x2, y2 = hand["box"]
    return (x1 + x2) / 2, (y1 + y2) / 2


def near(hand, point):
    return math.dist(centre(hand), point) <= TOLERANCE


def test_coco_294_two_hands_without_a_pose_model(tmp_path):
    palm, landmarks, _ = models()
    hands, _ = detect_hands(tmp_path, shared(*COCO_294), "--hands", palm, "--hand-landmarks", landmarks)
    assert len(hands) == 2
    raised = next(h for h in hands if near(h, RAISED_HAND))
    lower = next(h for h in hands if near(h, LOWER_HAND))
    assert raised is not lower
    assert all(len(h["keypoints"]) == 42 and h["assigned"] == "tracks" for h in hands)
    assert raised["person"] == lower["person"]  # one left and one right hand: one person
    assert (lower["side"], raised["side"]) == ("left", "right")  # his ring hand is his left


def test_coco_294_with_poses_both_hands_are_the_mans_and_sides_match_his_wrists(tmp_path):
    palm, landmarks, poses = models()
    hands, doc = detect_hands(tmp_path, shared(*COCO_294), "--hands", palm, "--hand-landmarks", landmarks,
                              "--poses", poses)
    assert len(hands) == 2 and len({h["person"] for h in hands}) == 1
    assert {h["person"] for h in hands} == {p["id"] for p in doc["frames"][0]["persons"]}
    assert all(h["assigned"] in ("wrist-inside", "wrist-nearest") for h in hands)  # no wrist-box left over
    from pipeline.perception.models import OnnxPoseModel
    pose = OnnxPoseModel(shared("models", "movenet-multipose.onnx"))(cv2.imread(str(shared(*COCO_294))), 0.25)
    for hand in hands:  # its side is that of the pose wrist nearest its centre
        wrist = min((9, 10), key=lambda k: math.dist(centre(hand), pose.keypoints[0, k, :2]))
        assert hand["side"] == ("left" if wrist == 9 else "right")


def test_close_up_without_a_body_gives_hands_only_through_the_palm_path(tmp_path):
    palm, landmarks, poses = models()
    image = cv2.imread(str(shared(*COCO_294)))
    close = tmp_path / "counter.png"
    cv2.imwrite(str(close), image[130:380, 235:430])  # hands and forearms; no head, no torso
    body, _ = detect_hands(tmp_path, close, "--poses", poses)
    assert body == []
    for flags in (("--hands", palm), ("--hands", palm, "--hand-landmarks", landmarks)):
        hands, _ = detect_hands(tmp_path, close, *flags)
        assert len(hands) == 2, flags
        assert any(near(h, (RAISED_HAND[0] - 235, RAISED_HAND[1] - 130)) for h in hands)
        assert any(near(h, (LOWER_HAND[0] - 235, LOWER_HAND[1] - 130)) for h in hands)


def test_a_panned_close_up_is_one_person_with_two_steady_hands(tmp_path):
    from pipeline.perception.detect import DetectSettings, detect, open_source
    palm, landmarks, _ = models()
    image = cv2.imread(str(shared(*COCO_294)))
    folder = tmp_path / "pan"
    folder.mkdir()
    for i in range(6):  # the camera pans 4 px a frame over the counter
        cv2.imwrite(str(folder / f"{i:02d}.png"), image[130:380, 235 + 4 * i:430 + 4 * i])
    doc = detect(open_source(folder), DetectSettings(hands=palm, hand_landmarks=landmarks))
    sides = [{h["side"]: h for h in f["hands"]} for f in doc["frames"]]
    assert len(sides) == 6 and all(set(s) == {"left", "right"} for s in sides)
    assert {h["person"] for f in doc["frames"] for h in f["hands"]} == {0}
    for i, s in enumerate(sides):  # the lower hand is his left, wherever the pan put it
        assert near(s["left"], (LOWER_HAND[0] - 235 - 4 * i, LOWER_HAND[1] - 130))


@pytest.mark.parametrize("flag,model", [("--hands", "yolox_nano.onnx"), ("--hand-landmarks", "palm_detection_full.onnx")])
def test_a_wrong_model_as_hand_model_is_one_line_exit_2(flag, model):
    palm = models()[0]
    args = ["detect", str(shared(*COCO_294)), "--cache", "off", "--quiet"]
    args += [flag, str(shared("models", model))] + (["--hands", palm] if flag != "--hands" else [])
    r = cli(*args)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"collabviz: {shared('models', model)}: not a MediaPipe")


def test_landmarks_without_the_palm_detector_is_one_line_exit_2():
    r = cli("detect", str(shared(*COCO_294)), "--cache", "off", "--quiet", "--hand-landmarks", models()[1])
    assert r.returncode == 2 and r.stderr.strip() == "collabviz: --hand-landmarks needs the palm detector too (--hands)"


@pytest.mark.parametrize("edge", ["top", "right"])
def test_a_palm_cut_by_the_frame_edge_keeps_its_extent_and_its_crop(tmp_path, edge):
    """MediaPipe builds the landmark crop from the palm as the model gives it, not clipped
    to the frame: COCO 294 cut through the raised hand (a copy in tmp) gives a palm box
    running past the edge, and its crop stays where the whole photo's crop of that hand is
    (a clipped box slides the crop into the frame, away from the hand)."""
    from pipeline.perception.palms import PalmDetector
    whole = cv2.imread(str(shared(*COCO_294)))
    cut, (dx, dy) = (whole[182:], (0, 182)) if edge == "top" else (whole[:, :298], (0, 0))
    path = tmp_path / "cut.png"
    cv2.imwrite(str(path), cut)
    frame = cv2.imread(str(path))
    h, w = frame.shape[:2]
    detector = PalmDetector(models()[0])

    def raised(palms):
        i = int(np.argmin([math.dist(((b[0] + b[2]) / 2, (b[1] + b[3]) / 2), (RAISED_HAND[0] - dx, RAISED_HAND[1] - dy))
                           for b in palms.boxes]))
        return palms.boxes[i], palms.keypoints[i]
    reference = palm_rect(*raised(detector(whole)))
    box, keypoints = raised(detector(frame))
    assert (box[1] < -3) if edge == "top" else (box[2] > w + 3), box  # past the edge, as the model gives it
    off = lambda r: math.dist((r.cx, r.cy), (reference.cx - dx, reference.cy - dy))  # noqa: E731
    crop, clipped = palm_rect(box, keypoints), palm_rect(np.clip(box, 0, [w, h, w, h]), keypoints)
    assert off(crop) < 0.15 * reference.side and off(crop) < off(clipped) - 2, (off(crop), off(clipped))


def test_landmarks_are_reused_so_the_palm_detector_runs_only_when_needed():
    from pipeline.perception.hand_tracking import HandFinder
    from pipeline.perception.landmarks import LandmarkModel
    from pipeline.perception.palms import PalmDetector
    palm, landmarks, _ = models()
    image = cv2.imread(str(shared(*COCO_294)))
    palms, marks = PalmDetector(palm), LandmarkModel(landmarks)
    reuse, every = HandFinder(palms, marks, palm_interval=0), HandFinder(palms, marks, palm_interval=1)
    for _ in range(4):
        tracked, fresh = reuse(image), every(image)
        assert len(tracked) == len(fresh) == 2
    assert (reuse.palm_frames, every.palm_frames) == (1, 4)
    assert [h.track for h in tracked] == [h.track for h in fresh] and not any(h.from_palm for h in tracked)
    one_gone = image.copy()
    one_gone[280:380, 300:420] = 0  # the lower hand hidden: lost, so the palm detector looks again at once
    assert len(reuse(one_gone)) == 1 and reuse.palm_frames == 2
    blank = np.zeros_like(image)
    assert reuse(blank) == [] and reuse.palm_frames == 3  # both hands lost: it looks again


@pytest.mark.parametrize("flags, named", [(["--persons", "1"], "--persons"),
                                          (["--hand-landmarks", "x.onnx"], "--hand-landmarks")])
def test_detector_flags_without_a_model_are_named_not_ignored(tmp_path, flags, named):
    """``run photo.jpg --persons 1`` with no model would take whatever detections are
    cached and drop the flag without a word: it is one line naming the flag, exit 2."""
    photo = tmp_path / "photo.jpg"
    cv2.imwrite(str(photo), np.zeros((32, 32, 3), np.uint8))
    r = cli("run", photo, *flags, "--json", tmp_path / "out.json")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "no model is named" in lines[0], lines
    assert not (tmp_path / "out.json").exists()
