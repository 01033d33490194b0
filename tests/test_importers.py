"""`collabviz import openpose|epic-hoa`: the registry, real-layout fixtures, the round trip, bad input.

The fixtures are written here by hand from the formats' public documentation
(OpenPose doc/02_output.md; the COCO results format; MOT Challenge's text
layout; epic-kitchens-100-hand-object-bboxes' types.proto), never by
collabviz's own writer.
"""

import itertools
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pipeline
from pipeline import ActionModel, Params
from pipeline.types import CONTACT_STATES
from collabviz.importers.roundtrip import to_openpose_and_coco

from conftest import ROOT

SAMPLES = sorted(p for p in (ROOT / "sample_clips").iterdir() if (p / "detections.json").is_file())
FIXTURES = Path(__file__).parent / "fixtures" / "import"


def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "collabviz", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd)


def one_line(r, *needles):
    lines = r.stderr.splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# ---- a v1 clip re-expressed as OpenPose keypoints + COCO results (no track ids) ----

def sentences(det) -> list[tuple]:
    result = pipeline.run(det, Params(), ActionModel.default())
    return [(s.kind.value, tuple(s.tokens), s.start, s.end) for s in result.sentences]


def renumbered(sents: list[tuple], order: dict[int, int]) -> list[tuple]:
    swap = lambda t: re.sub(r"_P(\d+)", lambda m: f"_P{order[int(m[1])]}", t)  # noqa: E731
    return sorted((k, tuple(swap(t) for t in tokens), s, e) for k, tokens, s, e in sents)


def same_up_to_persons(a: list[tuple], b: list[tuple], persons: int) -> bool:
    ids = list(range(1, persons + 1))
    return any(renumbered(a, dict(zip(ids, perm))) == sorted(b) for perm in itertools.permutations(ids))


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda p: p.name[:1])
def test_a_sample_clip_as_openpose_and_coco_gives_its_sentences(tmp_path, sample):
    doc = json.loads((sample / "detections.json").read_text())
    keypoints, results, dataset = to_openpose_and_coco(doc, tmp_path / "in", seed=len(sample.name))
    out = tmp_path / "clip"
    r = cli("import", "openpose", keypoints, "--objects", results, "--categories", dataset,
            "--class-map", "as-is", "--fps", doc["clip"]["fps"], "--out", out)
    assert r.returncode == 0, r.stderr
    imported = pipeline.load_detections(out / "detections.json")
    original = pipeline.load_detections(sample / "detections.json")
    assert imported.num_frames == original.num_frames and imported.labels == original.labels
    assert (imported.clip.width, imported.clip.height) == (original.clip.width, original.clip.height)
    expected = sentences(original)
    assert expected, "a sample clip with no sentence proves nothing"
    assert same_up_to_persons(sentences(imported), expected, len(original.persons)), \
        (sentences(imported), expected)


# ---- real-layout fixtures, typed from the formats' documentation ----

#: one OpenPose 1.7 --write_json frame (doc/02_output.md): BODY_25 (25 × x, y, c), both hands
#: (21 × x, y, c; the left hand's fingertips partly unseen: 0, 0, 0), no face, no 3-D
BODY_25_FRAME = """{"version":1.3,"people":[{"person_id":[-1],
"pose_keypoints_2d":[640.2,180.4,0.91,641.0,262.7,0.88,577.3,265.1,0.83,548.9,360.2,0.79,602.5,431.8,0.74,
705.6,260.3,0.85,737.0,352.9,0.81,690.4,428.6,0.77,636.7,470.2,0.66,596.1,469.8,0.62,0,0,0,0,0,0,677.9,
470.5,0.63,0,0,0,0,0,0,621.8,165.2,0.89,659.3,164.7,0.90,600.4,176.1,0.71,681.2,174.9,0.73,0,0,0,0,0,0,0,0,0,
0,0,0,0,0,0,0,0,0],
"face_keypoints_2d":[],
"hand_left_keypoints_2d":[688.1,430.2,0.61,674.5,440.3,0.55,668.2,452.9,0.58,664.0,463.1,0.52,660.9,471.8,
0.47,683.4,458.7,0.66,681.0,474.2,0.63,679.6,484.9,0.57,678.8,493.0,0.49,692.2,461.3,0.68,691.5,477.8,0.64,
690.9,489.6,0.59,0,0,0,700.6,460.4,0.62,701.9,475.1,0.58,0,0,0,0,0,0,708.3,456.2,0.55,710.7,467.4,0.51,0,0,0,
0,0,0],
"hand_right_keypoints_2d":[601.7,433.9,0.72,614.8,443.0,0.69,622.3,455.6,0.71,627.5,466.2,0.66,631.4,475.3,
0.60,608.9,462.8,0.75,610.4,478.9,0.73,611.2,490.1,0.68,611.8,498.5,0.61,600.7,465.0,0.77,600.2,481.7,0.74,
599.8,493.4,0.70,599.5,501.9,0.63,592.6,463.4,0.71,591.3,478.6,0.69,590.7,489.2,0.64,590.3,497.0,0.58,585.1,
459.8,0.66,582.8,470.9,0.62,581.6,479.0,0.57,580.9,485.6,0.52],
"pose_keypoints_3d":[],"face_keypoints_3d":[],"hand_left_keypoints_3d":[],"hand_right_keypoints_3d":[]}]}
"""

#: COCO (COCO-18 layout: 0 Nose, 1 Neck, 2 RShoulder, 3 RElbow, 4 RWrist, 5 LShoulder, 6 LElbow, 7 LWrist,
#: 8 RHip, ...), hands not run: OpenPose writes empty hand lists
COCO_18_FRAME = """{"version":1.3,"people":[{"person_id":[-1],
"pose_keypoints_2d":[320.5,90.2,0.9,321.0,131.4,0.87,289.2,132.6,0.8,274.4,180.1,0.78,301.3,215.9,0.7,352.8,
130.1,0.82,368.5,176.4,0.8,345.2,214.3,0.75,300.1,235.0,0.6,0,0,0,0,0,0,338.9,235.2,0.61,0,0,0,0,0,0,310.9,
82.6,0.88,329.6,82.3,0.9,300.2,88.0,0.7,340.6,87.4,0.71],
"face_keypoints_2d":[],"hand_left_keypoints_2d":[],"hand_right_keypoints_2d":[],
"pose_keypoints_3d":[],"face_keypoints_3d":[],"hand_left_keypoints_3d":[],"hand_right_keypoints_3d":[]}]}
"""

#: COCO results (cocodataset.org/#format-results) and the dataset's images and categories
COCO_RESULTS = """[
{"image_id": 42, "category_id": 44, "bbox": [655.0, 440.0, 120.5, 48.25], "score": 0.83},
{"image_id": 42, "category_id": 51, "bbox": [300.0, 500.0, 210.0, 90.0], "score": 0.91},
{"image_id": 42, "category_id": 1, "bbox": [540.0, 150.0, 220.0, 330.0], "score": 0.99},
{"image_id": 43, "category_id": 44, "bbox": [657.0, 441.0, 120.0, 48.0], "score": 0.80}
]"""
COCO_DATASET = """{"info": {"description": "kitchen frames"}, "licenses": [],
"images": [{"id": 42, "file_name": "P01_000000000000.jpg", "width": 1280, "height": 720},
           {"id": 43, "file_name": "P01_000000000001.jpg", "width": 1280, "height": 720}],
"categories": [{"supercategory": "person", "id": 1, "name": "person"},
               {"supercategory": "kitchen", "id": 44, "name": "spoon"},
               {"supercategory": "kitchen", "id": 51, "name": "bowl"}],
"annotations": []}"""

#: MOT Challenge (motchallenge.net, MOT16 det.txt): frame, id (-1: untracked), x, y, w, h, conf, x, y, z
MOT_DETECTIONS = """1,-1,655.0,440.0,120.5,48.25,0.83,-1,-1,-1
1,-1,300,500,210,90,0.91,-1,-1,-1
2,-1,657.0,441.0,120.0,48.0,0.8,-1,-1,-1
"""


def openpose_folder(tmp_path, frames: dict[str, str]) -> Path:
    folder = tmp_path / "keypoints"
    folder.mkdir(exist_ok=True)
    for name, text in frames.items():
        (folder / name).write_text(text)
    return folder


def write(tmp_path, name, text) -> Path:
    (tmp_path / name).write_text(text)
    return tmp_path / name


def test_a_real_body_25_frame_with_hands_and_coco_results(tmp_path):
    kp = openpose_folder(tmp_path, {"P01_000000000000_keypoints.json": BODY_25_FRAME,
                                    "P01_000000000001_keypoints.json": '{"version":1.3,"people":[]}'})
    r = cli("import", "openpose", kp, "--objects", write(tmp_path, "r.json", COCO_RESULTS),
            "--categories", write(tmp_path, "d.json", COCO_DATASET), "--fps", 50, "--out", tmp_path / "clip")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "clip" / "detections.json").read_text())
    assert doc["clip"] == {"name": "keypoints", "fps": 50.0, "width": 1280, "height": 720, "num_frames": 2}
    (f0, f1) = doc["frames"]
    hands = {h["side"]: h for h in f0["hands"]}
    # the left hand: 16 keypoints seen, x 660.9-710.7, y 430.2-493.0; widened by 0.1 × 62.8 on each side
    assert hands["left"]["box"] == pytest.approx([660.9 - 6.28, 430.2 - 6.28, 710.7 + 6.28, 493.0 + 6.28])
    assert hands["left"]["person"] == hands["right"]["person"] == 0
    assert hands["right"]["box"][0] < hands["left"]["box"][0]        # the person's own right: image left
    assert f0["persons"][0]["box"] == pytest.approx([548.9, 164.7, 737.0, 470.5])
    # the COCO kitchen map: spoon and bowl are objects, the person box is not
    assert doc["labels"][:3] == ["bottle", "wine glass", "cup"] and len(f0["objects"]) == 2
    spoon = next(o for o in f0["objects"] if o["probs"][doc["labels"].index("spoon")] == 1.0)
    assert spoon["box"] == [655.0, 440.0, 775.5, 488.25] and spoon["score"] == 0.83
    assert [o["track"] for o in f1["objects"]] == [spoon["track"]] and f1["hands"] == []   # tracked over frames


def test_a_coco_18_frame_without_hand_keypoints_takes_hands_from_wrist_and_elbow(tmp_path):
    kp = openpose_folder(tmp_path, {"000007_keypoints.json": COCO_18_FRAME})
    mot = write(tmp_path, "det.txt", MOT_DETECTIONS)
    r = cli("import", "openpose", kp, "--objects", mot, "--label", "bowl", "--class-map", "as-is",
            "--size", "640x360", "--fps", 25, "--out", tmp_path / "clip")
    assert r.returncode == 0, r.stderr
    det = pipeline.load_detections(tmp_path / "clip" / "detections.json")
    assert det.num_frames == 8 and det.labels == ("bowl",)
    assert [h.token for h in det.hands] == ["LH_P1", "RH_P1"]
    # perception/hands.py: centre = wrist + 0.35 (wrist - elbow); right wrist (301.3, 215.9), elbow (274.4, 180.1)
    right = det.hand_box[7, 1]
    assert ((right[0] + right[2]) / 2, (right[1] + right[3]) / 2) == pytest.approx((301.3 + 0.35 * 26.9, 215.9 + 0.35 * 35.8), abs=1e-3)
    assert det.hand_score[7, 1] == pytest.approx(0.7)
    # MOT frames count from 1: frame 1 is index 0; untracked boxes get tracks, the same box keeps its own
    assert det.object_present[0].sum() == 2 and det.object_present[1].sum() == 1
    assert det.object_box[1, det.object_present[1]][0].tolist() == [657.0, 441.0, 777.0, 489.0]
    first = det.object_box[0][det.object_present[0]].tolist()
    assert det.tracks[list(det.object_present[1]).index(True)] == det.tracks[
        [i for i in range(len(det.tracks)) if det.object_present[0, i] and det.object_box[0, i, 0] == 655.0][0]]
    assert [655.0, 440.0, 775.5, 488.25] in first


def import_openpose(tmp_path, frames=None, results=COCO_RESULTS, dataset=COCO_DATASET, *extra, out=None):
    kp = openpose_folder(tmp_path, frames if frames is not None else {"P01_000000000000_keypoints.json": BODY_25_FRAME})
    return cli("import", "openpose", kp, "--objects", write(tmp_path, "r.json", results),
               "--categories", write(tmp_path, "d.json", dataset), "--fps", 50, "--out", out or tmp_path / "clip", *extra)


def body_25(**changes) -> str:
    doc = json.loads(BODY_25_FRAME)
    doc["people"][0].update(changes)
    return json.dumps(doc)


@pytest.mark.parametrize("frames, results, dataset, needle", [
    ({"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=[1.0] * 74)}, COCO_RESULTS, COCO_DATASET,
     "pose_keypoints_2d: 74 numbers is not a whole number"),
    ({"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=[1.0] * 60)}, COCO_RESULTS, COCO_DATASET,
     "pose_keypoints_2d: 20 keypoints; expected 25 (BODY_25) or 18 (COCO)"),
    ({"P01_000000000000_keypoints.json": body_25(hand_left_keypoints_2d=[1.0] * 60)}, COCO_RESULTS, COCO_DATASET,
     "hand_left_keypoints_2d: expected 63 numbers"),
    ({"P01_000000000000_keypoints.json": body_25(hand_right_keypoints_2d=[float("nan")] * 63)},
     COCO_RESULTS, COCO_DATASET, "hand_right_keypoints_2d: keypoint 0: expected finite numbers"),
    ({"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=["a"] * 75)}, COCO_RESULTS, COCO_DATASET,
     "pose_keypoints_2d: expected numbers"),
    ({"P01_000000000000_keypoints.json": body_25(hand_right_keypoints_2d=[1.0] * 4 + [float("nan")] + [1.0] * 58)},
     COCO_RESULTS, COCO_DATASET, "hand_right_keypoints_2d: keypoint 1: expected finite numbers"),
    ({"P01_000000000000_keypoints.json": body_25(hand_left_keypoints_2d=[1.0] * 62 + [1e999])},
     COCO_RESULTS, COCO_DATASET, "hand_left_keypoints_2d: keypoint 20: expected finite numbers"),
    ({"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=[1.0] * 74 + [True])}, COCO_RESULTS, COCO_DATASET,
     "pose_keypoints_2d: expected numbers, got True"),
    ({"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=[1.0] * 74 + ["1.0"])}, COCO_RESULTS, COCO_DATASET,
     "pose_keypoints_2d: expected numbers, got '1.0'"),
    ({"P01_000000000000_keypoints.json": '{"version": 1.3}'}, COCO_RESULTS, COCO_DATASET, "people"),
    ({"P01_000000000000_keypoints.json": '{"version": 1.3, "people": [{}]}'}, COCO_RESULTS, COCO_DATASET,
     "people[0]: pose_keypoints_2d: missing"),
    ({"P01_frame_keypoints.json": BODY_25_FRAME}, COCO_RESULTS, COCO_DATASET, "file name: expected NAME_<frame number>"),
    ({}, COCO_RESULTS, COCO_DATASET, "no *_keypoints.json files"),
    (None, COCO_RESULTS.replace('"category_id": 51', '"category_id": 52'), COCO_DATASET,
     "[1]: category_id: 52 is not a category of"),
    (None, COCO_RESULTS.replace('"image_id": 43', '"image_id": "43"'), COCO_DATASET, "[3]: image_id: '43' is not an image"),
    (None, COCO_RESULTS.replace('"bbox": [300.0', '"foo": [300.0'), COCO_DATASET, "[1]: bbox: missing"),
    (None, COCO_RESULTS.replace('"score": 0.91', '"score": NaN'), COCO_DATASET, "[1]: score: expected a finite number"),
    (None, COCO_RESULTS.replace(', "score": 0.91', ''), COCO_DATASET,
     "[1]: score: missing (COCO detection results carry each box's score in [0, 1]"),
    (None, COCO_RESULTS.replace('"score": 0.91', '"score": 1.5'), COCO_DATASET,
     "[1]: score: expected a finite number in [0, 1], got 1.5"),
    (None, COCO_RESULTS, COCO_DATASET.replace('"P01_000000000001.jpg"', '"P01_last.jpg"'),
     "images[1]: file_name: 'P01_last.jpg' does not end with a frame number"),
    (None, COCO_RESULTS, COCO_DATASET.replace('"categories"', '"cats"'), "categories: missing"),
], ids=["pose-ragged", "pose-layout", "hand-length", "nan", "not-numbers", "one-nan", "one-inf", "a-bool",
        "a-string", "no-people", "no-pose", "name",
        "empty", "category", "image-id", "bbox", "score-nan", "no-score", "score-above-1", "file-name", "no-categories"])
def test_bad_openpose_or_coco_input_is_one_line_and_writes_nothing(tmp_path, frames, results, dataset, needle):
    r = import_openpose(tmp_path, frames, results, dataset)
    one_line(r, needle)
    assert not (tmp_path / "clip").exists()


def test_with_both_inputs_bad_the_objects_file_is_named_first(tmp_path):
    """The keypoints and the objects are read at once; which problem is told must not
    depend on which thread finishes first: the objects', as when they were read first."""
    r = import_openpose(tmp_path, {"P01_000000000000_keypoints.json": body_25(pose_keypoints_2d=[1.0] * 74)},
                        COCO_RESULTS.replace(', "score": 0.91', ''))
    one_line(r, "r.json: [1]: score: missing")
    assert not (tmp_path / "clip").exists()


def test_no_size_or_rate_is_named_and_a_video_gives_both(tmp_path):
    dataset = json.loads(COCO_DATASET)
    for im in dataset["images"]:
        del im["width"], im["height"]
    kp = openpose_folder(tmp_path, {"P01_000000000000_keypoints.json": BODY_25_FRAME})
    args = ("import", "openpose", kp, "--objects", write(tmp_path, "r.json", COCO_RESULTS),
            "--categories", write(tmp_path, "d.json", json.dumps(dataset)), "--out", tmp_path / "clip")
    one_line(cli(*args), "frame size and frame rate of the clip", "--video V", "--size WxH")
    one_line(cli(*args, "--size", "1280x720"), "frame rate", "--fps F")
    video = ROOT / "sample_clips" / "a-stir-and-cut" / "video.mp4"
    r = cli(*args, "--video", video)
    assert r.returncode == 0, r.stderr
    clip = pipeline.load_detections(tmp_path / "clip" / "detections.json").clip
    assert (clip.width, clip.height, clip.fps) == (640, 360, 30.0)
    assert (tmp_path / "clip" / clip.video).resolve() == video.resolve()     # linked, relative to the clip


def test_an_out_holding_another_clip_is_refused_unless_forced(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "detections.json").write_text("{}")
    (out / "video.mp4").write_bytes(b"a user's video")
    one_line(import_openpose(tmp_path, out=out), "holds another clip", "--force")
    assert (out / "detections.json").read_text() == "{}" and sorted(p.name for p in out.iterdir()) == \
        ["detections.json", "video.mp4"]
    r = import_openpose(tmp_path, None, COCO_RESULTS, COCO_DATASET, "--force", out=out)
    assert r.returncode == 0, r.stderr
    pipeline.load_detections(out / "detections.json")
    assert (out / "video.mp4").read_bytes() == b"a user's video"          # the rest of the folder stays
    r = import_openpose(tmp_path, out=out)                                 # now an import's own: replaced
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == [".collabviz-import", "detections.json", "video.mp4"]


def test_import_help_lists_the_registry():
    from collabviz.importers import IMPORTERS
    r = cli("import", "--help")
    assert r.returncode == 0
    for imp in IMPORTERS:
        assert imp.name in r.stdout
    assert {"something-else", "openpose"} <= {i.name for i in IMPORTERS}


# ---- epic-hoa: protobuf wire bytes written by hand from types.proto, pickled as the library does ----

def varint(n: int) -> bytes:
    out = b""
    while True:
        byte, n = n & 0x7F, n >> 7
        out += bytes([byte | (0x80 if n else 0)])
        if not n:
            return out


def field(number: int, wire: int, payload: bytes) -> bytes:
    return varint(number << 3 | wire) + payload


def f32(number: int, value: float) -> bytes:
    import struct
    return field(number, 5, struct.pack("<f", value))


def sub(number: int, payload: bytes) -> bytes:
    return field(number, 2, varint(len(payload)) + payload)


def bbox(left, top, right, bottom) -> bytes:       # message BBox {float left = 1; top = 2; right = 3; bottom = 4}
    return f32(1, left) + f32(2, top) + f32(3, right) + f32(4, bottom)


def hand(box, score, state, side, offset=(0.05, -0.02)) -> bytes:
    # message HandDetection {BBox bbox = 1; float score = 2; HandState state = 3; FloatVector object_offset = 4;
    #                        HandSide side = 5}   (HandState PORTABLE_OBJECT = 3, NO_CONTACT = 0; LEFT = 0, RIGHT = 1)
    return (sub(1, bbox(*box)) + f32(2, score) + field(3, 0, varint(state))
            + sub(4, f32(1, offset[0]) + f32(2, offset[1])) + field(5, 0, varint(side)))


def detections(video: str, frame: int, hands=(), objects=()) -> bytes:
    # message Detections {string video_id = 1; int32 frame_number = 2; repeated HandDetection hands = 3;
    #                     repeated ObjectDetection objects = 4}   (ObjectDetection {BBox bbox = 1; float score = 2})
    return (sub(1, video.encode()) + field(2, 0, varint(frame)) + b"".join(sub(3, h) for h in hands)
            + b"".join(sub(4, sub(1, bbox(*box)) + f32(2, score)) for box, score in objects))


def epic_pickle(tmp_path, protocol=4) -> Path:
    import pickle
    frames = [detections("P01_101", 1, [hand((0.5, 0.5, 0.6, 0.7), 0.98, 3, 1), hand((0.1, 0.5, 0.2, 0.7), 0.9, 0, 0)],
                         [((0.55, 0.6, 0.75, 0.8), 0.92), ((0.0, 0.0, 0.1, 0.1), 0.005)]),
              detections("P01_101", 2, [hand((0.51, 0.5, 0.61, 0.7), 0.97, 3, 1), hand((0.5, 0.5, 0.6, 0.7), 0.4, 0, 1)],
                         [((0.56, 0.6, 0.76, 0.8), 0.9)]),
              detections("P01_101", 4, [], [])]
    path = tmp_path / "P01_101.pkl"
    path.write_bytes(pickle.dumps(frames, protocol=protocol))   # as epic_kitchens.hoa.io.save_detections
    return path


def test_an_imported_no_contact_state_refuses_the_phantom_pair_with_detector_contact(tmp_path):
    """100DOH says the left hand touches nothing (N) while its box overlaps a pot:
    ``--detector-contact object`` drops that pair, the default keeps it."""
    import pickle
    frames = [detections("P01_102", n, [hand((0.60, 0.5, 0.66, 0.6), 0.95, 3, 1),      # right: on the cup, P
                                        hand((0.75, 0.5, 0.81, 0.6), 0.95, 0, 0)],     # left: over the pot, N
                         [((0.62, 0.52, 0.70, 0.62), 0.9), ((0.74, 0.52, 0.84, 0.66), 0.9)])
              for n in range(1, 31)]
    path = tmp_path / "P01_102.pkl"
    path.write_bytes(pickle.dumps(frames, protocol=4))
    assert cli("import", "epic-hoa", path, "--labels", "cup", "--size", "640x360", "--fps", 30,
               "--out", tmp_path / "clip").returncode == 0
    det = pipeline.load_detections(tmp_path / "clip" / "detections.json")
    left, right = (det.hands.index(h) for h in det.hands)
    assert "".join(CONTACT_STATES[int(c)] for c in det.hand_contact[0]) == "NP"
    on = pipeline.run(det, Params(detector_contact="object")).pairing
    off = pipeline.run(det, Params()).pairing
    assert (off.kept_object[:, left] != -1).all() and (on.raw_object[:, left] == -1).all()
    assert (on.kept_object[:, right] == off.kept_object[:, right]).all() and (on.kept_object[:, right] != -1).all()
    r = cli("run", tmp_path / "clip" / "detections.json", "--detector-contact", "object", "--json", tmp_path / "r.json")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "r.json").read_text())["params"]["detector_contact"] == "object"


@pytest.mark.parametrize("protocol", [2, 4])
def test_epic_hand_object_detections_import(tmp_path, protocol):
    r = cli("import", "epic-hoa", epic_pickle(tmp_path, protocol), "--labels", "cup", "--size", "1920x1080",
            "--fps", 50, "--out", tmp_path / "clip")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "clip" / "detections.json").read_text())
    assert doc["clip"] == {"name": "P01_101", "fps": 50.0, "width": 1920, "height": 1080, "num_frames": 4}
    assert doc["labels"] == ["cup"]
    f0, f1 = doc["frames"]
    assert (f0["index"], f1["index"]) == (0, 1)              # frame_number counts from 1
    right = next(h for h in f0["hands"] if h["side"] == "right")
    assert right["box"] == pytest.approx([960, 540, 1152, 756], abs=0.01) and right["contact"] == "P"
    assert next(h for h in f0["hands"] if h["side"] == "left")["contact"] == "N"
    assert [h["score"] for h in f1["hands"]] == [0.97]        # of two right hands the likelier
    assert len(f0["objects"]) == 1 and f0["objects"][0]["track"] == f1["objects"][0]["track"]   # 0.005: dropped
    det = pipeline.load_detections(tmp_path / "clip" / "detections.json")
    assert [h.token for h in det.hands] == ["LH_P1", "RH_P1"]


class RunsCode:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os
        return os.system, (f"touch {self.marker}",)


def test_a_pickle_that_would_run_code_is_refused_in_one_line(tmp_path):
    import pickle
    marker = tmp_path / "ran"
    for protocol in (0, 2, 4):
        evil = tmp_path / f"evil{protocol}.pkl"
        evil.write_bytes(pickle.dumps([RunsCode(marker)], protocol=protocol))   # dumping runs nothing
        r = cli("import", "epic-hoa", evil, "--labels", "cup", "--size", "640x360", "--fps", 50, "--out", tmp_path / "clip")
        one_line(r, str(evil), "system", "refused, nothing was run")
        assert not marker.exists() and not (tmp_path / "clip").exists()


@pytest.mark.parametrize("data, needle", [
    (b"not a pickle", "not an EPIC-KITCHENS hand-object detections pickle"),
    (__import__("pickle").dumps({"a": 1}), "expected a pickled list of serialised Detections"),
    (__import__("pickle").dumps([]), "the list of frames is empty"),
    (__import__("pickle").dumps([b"\xff\xff\xff"]), "frames[0]: not a serialised Detections message"),
    (__import__("pickle").dumps([detections("v", 0)]), "frame_number: expected 1 to"),
    (__import__("pickle").dumps([detections("v", 1), detections("w", 2)]), "video_id"),
    (__import__("pickle").dumps([detections("v", 1, [hand((0.1, 0.1, 0.2, 0.2), 0.9, 7, 0)])]), "hands[0]: state"),
    (__import__("pickle").dumps([detections("v", 1, [hand((0.1, float("nan"), 0.2, 0.2), 0.9, 3, 0)])]), "bbox"),
], ids=["garbage", "dict", "empty", "protobuf", "frame-0", "two-videos", "state", "nan"])
def test_bad_epic_files_are_one_line(tmp_path, data, needle):
    path = tmp_path / "x.pkl"
    path.write_bytes(data)
    r = cli("import", "epic-hoa", path, "--labels", "cup", "--size", "640x360", "--fps", 50, "--out", tmp_path / "clip")
    one_line(r, needle)
    assert not (tmp_path / "clip").exists()


def test_collabviz_schema_accepts_every_sample_clip_and_an_import_and_refuses_broken_ones(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    r = cli("schema")
    assert r.returncode == 0, r.stderr
    schema = json.loads(r.stdout)
    validator = jsonschema.Draft202012Validator(schema)
    for sample in SAMPLES:
        validator.validate(json.loads((sample / "detections.json").read_text()))
    assert cli("import", "epic-hoa", epic_pickle(tmp_path), "--labels", "cup", "--size", "640x360", "--fps", 50,
               "--out", tmp_path / "clip").returncode == 0
    validator.validate(json.loads((tmp_path / "clip" / "detections.json").read_text()))
    doc = json.loads((SAMPLES[0] / "detections.json").read_text())
    for broken in ({**doc, "version": 2}, {**doc, "clip": {**doc["clip"], "width": 0}},
                   {**doc, "frames": [{"index": 0, "hands": [{"person": 0, "side": "up", "box": [0, 0, 1, 1], "score": 1}]}]},
                   {**doc, "frames": [{"index": 0, "objects": [{"track": 1, "box": [0, 0, 1], "score": 1, "probs": []}]}]}):
        assert not validator.is_valid(broken)
