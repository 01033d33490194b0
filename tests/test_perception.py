"""Real detectors on real images and video from ../shared (skipped when it is absent)."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from pipeline import load_detections, run
from pipeline.perception.detect import DetectSettings, cached_detections, detect, open_source
from pipeline.perception.hands import LEFT_WRIST, RIGHT_WRIST, hand_boxes
from pipeline.perception.models import ModelError, OnnxPoseModel, decode_boxes, load_object_detector
from pipeline.perception.tracking import IoUTracker, id_switches

from conftest import ROOT, shared


def labels_found(model_path, image):
    import cv2
    detector = load_object_detector(model_path)
    found = detector(cv2.imread(str(image)), 0.25)
    return {detector.classes[int(p.argmax())] for p in found.probs}, found


@pytest.mark.parametrize("model", ["yolox_nano.onnx", "yolo-fastest-1.1.cfg"])
def test_object_detectors_find_cup_and_knife(model):
    names, found = labels_found(shared("models", model), shared("images", "COCO_val2017_000000002431.jpg"))
    assert {"cup", "knife"} <= names
    assert np.allclose(found.probs.sum(axis=1), 1) and (found.scores >= 0.25).all()


def test_movenet_finds_the_man_and_hands_near_his_wrists():
    import cv2
    model = OnnxPoseModel(shared("models", "movenet-multipose.onnx"))
    image = cv2.imread(str(shared("images", "COCO_val2014_000000000294.jpg")))
    poses = model(image, 0.25)
    assert len(poses.scores) >= 1
    man = int(np.argmax(poses.scores))
    x1, y1, x2, y2 = poses.boxes[man]
    assert x1 < 150 and x2 > 300 and y2 - y1 > 250            # the man fills the left of the frame
    hands = [h for h in hand_boxes(poses) if h.person == man]
    assert {h.side for h in hands} == {"left", "right"}
    for h in hands:
        wrist = poses.keypoints[man, LEFT_WRIST if h.side == "left" else RIGHT_WRIST, :2]
        bx1, by1, bx2, by2 = h.box
        size = bx2 - bx1
        assert 15 < size < 150
        assert bx1 - size / 2 <= wrist[0] <= bx2 + size / 2 and by1 - size / 2 <= wrist[1] <= by2 + size / 2


@pytest.mark.slow
def test_street_video_tracks_people_with_stable_ids(tmp_path):
    video = tmp_path / "street.mp4"
    video.symlink_to(shared("videos", "street-people.mp4"))     # the cache goes beside the link, not into ../shared
    settings = DetectSettings(objects=str(shared("models", "yolox_nano.onnx")),
                              poses=str(shared("models", "movenet-multipose.onnx")))
    path, cached = cached_detections(video, settings)
    assert not cached and path.parent == tmp_path / ".collabviz-cache"
    doc = json.loads(path.read_text())
    assert doc["clip"]["num_frames"] == 205 and doc["clip"]["video"] == "../street.mp4"
    lifetimes = {}
    for fr in doc["frames"]:
        for p in fr["persons"]:
            lifetimes[p["id"]] = lifetimes.get(p["id"], 0) + 1
    assert sum(n >= 50 for n in lifetimes.values()) >= 2
    assert id_switches(doc["frames"]) <= 3
    det = load_detections(path)                                   # valid v1, runs through the pipeline
    assert det.num_frames == 205 and len(det.persons) >= 2
    run(det)
    again, cached = cached_detections(video, settings)
    assert cached and again == path
    _, cached = cached_detections(video, settings.replace(object_score=0.5))
    assert not cached                                             # other settings, other cache entry


def test_run_and_rrd_on_a_video_use_the_cache(tmp_path):
    video = tmp_path / "street.mp4"
    shutil.copy(shared("videos", "street-people.mp4"), video)  # --rrd writes the web copy beside it
    flags = ["--objects", str(shared("models", "yolox_nano.onnx")), "--max-frames", "30"]
    cli = [sys.executable, "-m", "collabviz", "run", str(video), "--quiet", "--rrd", str(tmp_path / "s.rrd")]
    first = subprocess.run(cli + flags, capture_output=True, text=True, cwd=ROOT)
    assert first.returncode == 0, first.stderr
    from rerun.chunk import RrdReader
    assert "/scene/video" in RrdReader(str(tmp_path / "s.rrd")).store().summary()
    second = subprocess.run(cli, capture_output=True, text=True, cwd=ROOT)  # no flags: the entry of these bytes
    assert second.returncode == 0 and "detect" not in second.stderr


def test_tracker_keeps_ids_through_motion_and_a_short_occlusion():
    tracker = IoUTracker(max_age=5)
    ids = []
    for f in range(30):
        a = [10 + 3 * f, 10, 60 + 3 * f, 80]
        b = [300 - 3 * f, 20, 350 - 3 * f, 90]
        boxes = [a] if 10 <= f < 13 else [a, b]                   # b hidden for 3 frames
        ids.append(tracker.update(np.array(boxes)))
    assert all(i[0] == ids[0][0] for i in ids)
    assert {i[1] for i in ids if len(i) == 2} == {ids[0][1]}


def test_ultralytics_layout_decodes_to_frame_pixels():
    # a 640x640 letterbox of a 1280x720 frame: scale 0.5, padded 140 px top and bottom
    xy, wh = np.array([[320.0, 320.0]]), np.array([[100.0, 50.0]])
    cls = np.array([[0.1, 0.8]])
    found = decode_boxes(xy, wh, np.ones(1), cls, 0.5, (0, 140), 0.3, (720, 1280, 3))
    assert np.allclose(found.boxes, [[540, 310, 740, 410]]) and np.allclose(found.probs, [[1 / 9, 8 / 9]])


def cli_error(*args):
    r = subprocess.run([sys.executable, "-m", "collabviz", *args], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_corrupt_video_is_one_clear_error(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 40)
    line = cli_error("detect", str(bad), "--objects", str(shared("models", "yolox_nano.onnx")))
    assert str(bad) in line and "cannot decode" in line


def test_a_file_that_is_not_a_model_is_one_clear_error(tmp_path):
    fake = tmp_path / "model.onnx"
    fake.write_text("not a model")
    line = cli_error("detect", str(shared("images", "COCO_val2017_000000002431.jpg")), "--objects", str(fake))
    assert str(fake) in line and "not a usable ONNX model" in line


def test_a_model_with_an_unknown_layout_is_one_clear_error():
    image = str(shared("images", "COCO_val2017_000000002431.jpg"))
    line = cli_error("detect", image, "--objects", str(shared("models", "movenet-multipose.onnx")))
    assert "matches no known object layout" in line
    with pytest.raises(ModelError, match="matches no known pose layout"):
        OnnxPoseModel(shared("models", "yolox_nano.onnx"))


def test_image_folder_source(tmp_path):
    import shutil
    for name in ("COCO_val2017_000000002431.jpg", "COCO_val2017_000000009590.jpg"):
        shutil.copy(shared("images", name), tmp_path / name)
    doc = detect(open_source(tmp_path), DetectSettings(objects=str(shared("models", "yolox_nano.onnx"))))
    assert doc["clip"]["num_frames"] == 2 and "video" not in doc["clip"]
    assert {doc["labels"][int(np.argmax(o["probs"]))] for fr in doc["frames"] for o in fr["objects"]} >= {"cup", "bowl"}


def constant_model(path, output, input_shape=(1, 3, 640, 640), metadata=None, input_type="FLOAT"):
    """An ONNX model that outputs ``output`` whatever the image: the exact layout
    an ultralytics export has, run through onnxruntime like a user's file.
    ``input_type``: the ``TensorProto`` name of its input's element type."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper
    cast = [] if input_type == "FLOAT" else [helper.make_node("Cast", ["images"], ["f"], to=TensorProto.FLOAT)]
    graph = helper.make_graph(
        cast + [helper.make_node("ReduceMean", ["f" if cast else "images"], ["m"], keepdims=0),
         helper.make_node("Mul", ["m", "zero"], ["z"]),
         helper.make_node("Add", ["const", "z"], ["output0"])],
        "ultralytics_layout",
        [helper.make_tensor_value_info("images", getattr(TensorProto, input_type), list(input_shape))],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))],
        [numpy_helper.from_array(output.astype(np.float32), "const"),
         numpy_helper.from_array(np.zeros((), np.float32), "zero")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(path))
    return path


def test_ultralytics_detect_export_through_onnxruntime(tmp_path):
    names = {i: f"class{i}" for i in range(3)}
    names[1] = "cup"
    out = np.zeros((1, 4 + 3, 8400))
    out[0, :4, 7] = [320, 320, 100, 50]       # one anchor: a 100x50 box in the letterboxed input
    out[0, 4 + 1, 7] = 0.9                    # ... of class 1, "cup"
    out[0, 4 + 0, 7] = 0.1
    model = constant_model(tmp_path / "yolo11n.onnx", out, metadata={"names": repr(names)})
    detector = load_object_detector(model)
    assert detector.layout == "ultralytics" and detector.classes == ("class0", "cup", "class2")
    found = detector(np.zeros((720, 1280, 3), np.uint8), 0.3)   # scale 0.5, 140 px pad top and bottom
    assert np.allclose(found.boxes, [[540, 310, 740, 410]]) and np.allclose(found.scores, [0.9])
    assert detector.classes[int(found.probs[0].argmax())] == "cup"


def test_ultralytics_pose_export_through_onnxruntime(tmp_path):
    out = np.zeros((1, 56, 8400))
    out[0, :5, 3] = [320, 320, 200, 400, 0.8]  # one person, centred
    kp = np.zeros((17, 3))
    kp[:, 2] = 0.9
    kp[7], kp[9] = [280, 300, 0.9], [280, 340, 0.9]    # left elbow above left wrist
    kp[8], kp[10] = [360, 300, 0.9], [360, 340, 0.9]
    out[0, 5:, 3] = kp.reshape(-1)
    model = OnnxPoseModel(constant_model(tmp_path / "yolo11n-pose.onnx", out))
    assert model.layout == "ultralytics"
    poses = model(np.zeros((640, 640, 3), np.uint8), 0.5)
    assert len(poses.scores) == 1 and np.allclose(poses.keypoints[0, 9, :2], [280, 340])
    hands = {h.side: h for h in hand_boxes(poses)}
    cx = (hands["left"].box[0] + hands["left"].box[2]) / 2
    cy = (hands["left"].box[1] + hands["left"].box[3]) / 2
    assert np.allclose([cx, cy], [280, 340 + 0.35 * 40])        # beyond the wrist, along the forearm


def test_class_count_mismatch_is_refused(tmp_path):
    model = constant_model(tmp_path / "m.onnx", np.zeros((1, 4 + 5, 8400)))
    with pytest.raises(ModelError, match="has 5 classes but 80 class names"):
        load_object_detector(model)


def test_max_frames_counts_exactly_and_caches_never_cross_inputs(tmp_path):
    """``street.mp4`` beside ``street-people.mp4``: each finds only its own cache entry."""
    from pipeline.perception.detect import cached_entry
    for name in ("street-people.mp4", "street.mp4"):
        (tmp_path / name).symlink_to(shared("videos", "street-people.mp4"))
    settings = DetectSettings(objects=str(shared("models", "yolox_nano.onnx")), max_frames=12)
    path, _ = cached_detections(tmp_path / "street-people.mp4", settings)
    doc = json.loads(path.read_text())
    assert doc["clip"]["num_frames"] == 12 and max(fr["index"] for fr in doc["frames"]) <= 11
    assert cached_entry(tmp_path / "street.mp4") is None
    assert cached_entry(tmp_path / "street-people.mp4") == path


def test_detector_settings_errors_name_settings_and_the_cli_words_them_as_flags(tmp_path):
    """The pipeline does not know the command line: its error names the settings
    (``DetectSettings.hands``); ``collabviz`` says them as its flags."""
    from collabviz.errors import classify
    from pipeline.perception.detect import Detector, SettingsError
    with pytest.raises(SettingsError) as none:
        Detector(DetectSettings())
    with pytest.raises(SettingsError) as alone:
        Detector(DetectSettings(hand_landmarks="hand_landmark_full.onnx"))
    for exc in (none.value, alone.value):
        assert "--" not in str(exc) and "DetectSettings.hands" in str(exc)
    assert alone.value.settings == ("hand_landmarks", "hands")
    assert classify(alone.value) == (["--hand-landmarks needs the palm detector too (--hands)"], 2)
    assert classify(none.value) == (["give an object model (--objects), a pose model (--poses), a palm "
                                     "detector (--hands), or several"], 2)
    braces = SettingsError("{{odd}} name: {hands}")  # literal braces stay text, not settings
    assert braces.settings == ("hands",) and classify(braces)[0] == ["{odd} name: --hands"]
    image = tmp_path / "photo.jpg"
    shutil.copy(shared("images", "COCO_val2014_000000000294.jpg"), image)
    r = subprocess.run([sys.executable, "-m", "collabviz", "detect", str(image), "--cache", "off", "--quiet"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and r.stderr.strip() == ("collabviz: give an object model (--objects), a pose model "
                                                      "(--poses), a palm detector (--hands), or several")


def test_a_model_alone_on_its_share_gets_the_threads_it_has_beside_another():
    """The end to end bench compares like with like: each model alone on the intra-op
    threads it has when the models of a frame run concurrently (``share_threads``)."""
    import os
    from pipeline.perception.detect import Detector
    from pipeline.perception.models import share_threads
    objects, poses = str(shared("models", "yolox_nano.onnx")), str(shared("models", "movenet-multipose.onnx"))
    both = Detector(DetectSettings(objects=objects, poses=poses))
    with share_threads(2):
        alone = Detector(DetectSettings(poses=poses))
    every_core = Detector(DetectSettings(poses=poses))
    share = max(1, (os.cpu_count() or 1) // 2)
    threads = lambda model: model.session.get_session_options().intra_op_num_threads  # noqa: E731
    assert both.intra_op_threads == alone.intra_op_threads == share
    assert threads(both.objects) == threads(both.poses) == threads(alone.poses) == share
    assert every_core.intra_op_threads == threads(every_core.poses) == 0  # onnxruntime's default: one per core


def test_a_one_thread_budget_runs_the_models_one_after_the_other(monkeypatch):
    """A batch worker given one thread (``set_threads(1)``) must not run its two models
    on two threads: two such workers would put four busy threads on two cores. Given
    two threads, the models of a frame run at once, one thread each."""
    import threading
    from pipeline.perception import models
    from pipeline.perception.detect import Detector
    from pipeline.perception.tracking import IoUTracker
    objects, poses = str(shared("models", "yolox_nano.onnx")), str(shared("models", "movenet-multipose.onnx"))
    image = np.zeros((240, 320, 3), np.uint8)
    seen = {}
    for budget in (1, 2):
        monkeypatch.setitem(models.THREADS, "intra_op", budget)
        detector = Detector(DetectSettings(objects=objects, poses=poses))
        ran_on = set()
        real_objects, real_poses = detector.objects, detector.poses

        def on_thread(model):
            return lambda *a: (ran_on.add(threading.current_thread().name), model(*a))[1]
        detector.objects, detector.poses = on_thread(real_objects), on_thread(real_poses)
        detector.frame(image, IoUTracker(), IoUTracker())
        seen[budget] = (detector.model_lanes, {name.startswith("detect") for name in ran_on})
        detector.close()
    assert seen[1] == (1, {False})      # both on the caller's thread
    assert seen[2] == (2, {True})       # both on the pool's
