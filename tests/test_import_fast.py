"""The import fast paths give what the careful, value-by-value paths give.

``collabviz import openpose`` reads keypoint folders and COCO results in bulk
(Arrow's JSON reader and numpy), tracks the easy frames of a clip without the
solver, and rounds in numpy; each has a careful path it must agree with, which
is also what names a problem. These tests hold each pair together on inputs
with the awkward cases (duplicates, ties, unmapped classes, gaps, births,
jumps, values on a rounding half).
"""

import json
import os
import random

import numpy as np
import pytest

from collabviz.importers import objects, openpose
from collabviz.importers.base import rounded
from collabviz.importers.roundtrip import to_openpose_and_coco
from collabviz.importers.tracks import NearestTracker, track

from conftest import ROOT
from test_importers import BODY_25_FRAME, COCO_18_FRAME


def test_rounded_is_pythons_round():
    rng = np.random.default_rng(0)
    for digits in (3, 4, 6):
        halves = (rng.integers(0, 2_000_000, 20_000) + 0.5) / 10 ** digits   # a hair above or below a half
        values = np.concatenate([rng.uniform(-2000, 2000, 50_000), rng.random(50_000), halves, -halves,
                                 [0.0625, 2.675, 1.0005, -0.0, 0.5, 2.5, 1e300, -1e-300]])
        mine = rounded(values, digits)
        python = np.array([round(float(v), digits) for v in values])
        assert np.array_equal(mine, python) and np.array_equal(np.signbit(mine), np.signbit(python)), digits


def _sequential(boxes, starts):
    tracker = NearestTracker()
    return np.concatenate([tracker.update(boxes[a:b]) for a, b in zip(starts[:-1], starts[1:])] or [[]])


@pytest.mark.parametrize("seed, dropout", [(3, 0.1), (4, 0.02), (5, 0.3), (6, 0.6)])
def test_the_whole_clip_tracker_gives_the_frame_by_frame_ids(seed, dropout):
    rng = np.random.default_rng(seed)
    F, K = 600, 6
    centre = rng.uniform(50, 1000, (K, 2)) + np.cumsum(rng.normal(0, 3, (F, K, 2)), axis=0)
    centre[300:, 0] += 400                                      # a jump: new tracks
    size = rng.uniform(20, 80, (K, 2))
    seen = rng.random((F, K)) > dropout                         # dropouts: windows of frames with boxes missed
    seen[100:130, 2] = False                                    # a gap longer than the tracker's age
    seen[200:, 5] &= False
    seen[400:410, 1] = seen[400:410, 3] = True
    centre[400:410, 1] = centre[400:410, 3]                     # two boxes in one place: a tie for the solver
    rows, starts = [], [0]
    for f in range(F):
        order = rng.permutation(K)                              # boxes come in any order
        rows += [np.r_[centre[f, k] - size[k] / 2, centre[f, k] + size[k] / 2] for k in order if seen[f, k]]
        starts.append(len(rows))
    boxes, starts = np.array(rows), np.array(starts)
    expected = _sequential(boxes.copy(), starts)
    given = boxes.copy()
    assert np.array_equal(track(boxes, starts), expected)
    assert np.array_equal(boxes, given)                        # the caller's boxes untouched


def test_an_exact_tie_is_broken_as_the_frame_by_frame_tracker_breaks_it():
    """M's centre is exactly between P's and Q's: the solver breaks the tie by the tracker's
    row order, so the whole-clip tracker must keep the rows where ``update`` keeps them
    (it once rewrote them in the frame's box order: M took the other track)."""
    P, Q, M = [0, 0, 10, 10], [20, 0, 30, 10], [10, 0, 20, 10]
    boxes, starts = np.array([P, Q, Q, P, M], dtype=float), np.array([0, 2, 4, 5])
    assert track(boxes, starts).tolist() == _sequential(boxes, starts).tolist() == [0, 1, 1, 0, 0]


@pytest.mark.parametrize("seed", range(6))
def test_whole_number_boxes_with_ties_and_twins_give_the_frame_by_frame_ids(seed):
    """Boxes on a 10 px grid (exact ties between neighbours) and identical twins."""
    rng = np.random.default_rng(seed)
    F, K = 300, 8
    centre = np.round((rng.uniform(0, 200, (K, 2)) + np.cumsum(rng.normal(0, 3, (F, K, 2)), axis=0)) / 10) * 10
    centre[:, 1] = centre[:, 0]                                  # a twin of track 0
    size = np.round(rng.uniform(10, 60, (K, 2)) / 10) * 10
    seen = rng.random((F, K)) > rng.choice([0.05, 0.3])
    rows, starts = [], [0]
    for f in range(F):
        rows += [np.r_[centre[f, k] - size[k] / 2, centre[f, k] + size[k] / 2]
                 for k in rng.permutation(K) if seen[f, k]]
        starts.append(len(rows))
    boxes, starts = np.array(rows), np.array(starts)
    assert np.array_equal(track(boxes, starts), _sequential(boxes, starts))


SAMPLE = ROOT / "sample_clips" / "a-stir-and-cut"


def _careful_people(paths, datas, threshold):
    return openpose.People.of([(f, person) for f, (path, data) in enumerate(zip(paths, datas))
                               for person in openpose.read_keypoints(path, threshold, data)])


@pytest.mark.parametrize("threshold", [0.0, 0.2, 0.7])
def test_keypoint_files_in_bulk_give_what_the_careful_path_gives(tmp_path, threshold):
    doc = json.loads((SAMPLE / "detections.json").read_text())
    keypoints, _, _ = to_openpose_and_coco(doc, tmp_path / "in")
    paths = sorted(keypoints.iterdir())[:40]
    datas = [p.read_bytes() for p in paths] + [BODY_25_FRAME.encode(), COCO_18_FRAME.encode(),
                                               b'{"version":1.3,"people":[]}']
    paths += [tmp_path / "body25_keypoints.json", tmp_path / "coco_keypoints.json", tmp_path / "none_keypoints.json"]
    bulk = openpose._bulk_people(datas, threshold)
    careful = _careful_people(paths, datas, threshold)
    assert bulk is not None and len(bulk.file) > 40
    np.testing.assert_array_equal(bulk.file, careful.file)
    np.testing.assert_array_equal(bulk.body, careful.body)
    np.testing.assert_array_equal(bulk.hand_box, careful.hand_box)
    np.testing.assert_allclose(bulk.score, careful.score, rtol=1e-12)          # a mean: summed in another order
    np.testing.assert_allclose(bulk.hand_score, careful.hand_score, rtol=1e-12)


@pytest.mark.parametrize("data", [b"", b"null", b'{"people": null}', b'{"people": [{"pose_keypoints_2d": [1, 2]}]}',
                                  b'{"people": [{"pose_keypoints_2d": "x"}]}', b'{"people": [3]}', b"{} {}",
                                  b'{"people": [{"pose_keypoints_2d": [], "hand_left_keypoints_2d": null}]}',
                                  '{"people": [], "n": "\u00e9"}'.encode("latin-1")])
def test_unusual_keypoint_files_go_the_careful_way(data):
    good = BODY_25_FRAME.encode()
    assert openpose._bulk_people([good, good], 0.2) is not None
    assert openpose._bulk_people([good, data, good], 0.2) is None


def _coco_case(tmp_path):
    """Results with a box listed once per class, a class listed twice for one box, tied
    scores, an unmapped most likely class, -0.0 beside 0.0, and boxes in any order."""
    rng = random.Random(4)
    categories = [{"id": 10 * (k + 1), "name": n} for k, n in enumerate(["cup", "spoon", "dog", "pot", "cup"])]
    images = [{"id": 100 + i, "file_name": f"f/{i:05d}.jpg", "width": 640, "height": 360} for i in range(30)]
    results = []
    for im in images:
        for k in range(4):
            box = [round(rng.uniform(0, 500), 2), round(rng.uniform(0, 300), 2), 30.5 + k, 20.25]
            for c in rng.sample(categories, rng.randint(1, 4)):
                results.append({"image_id": im["id"], "category_id": c["id"], "bbox": box,
                                "score": rng.choice([0.5, 0.25, rng.random()])})
        results.append({"image_id": im["id"], "category_id": 20, "bbox": [0.0, 0.0, 5, 5], "score": 0.3})
        results.append({"image_id": im["id"], "category_id": 40, "bbox": [-0.0, 0.0, 5, 5], "score": 0.3})
    rng.shuffle(results)
    dataset = tmp_path / "dataset.json"
    dataset.write_text(json.dumps({"images": images, "categories": categories}))
    return json.dumps(results).encode(), dataset


@pytest.mark.parametrize("class_map", ["as-is", None])
def test_coco_results_in_bulk_give_the_objects_of_the_careful_path(tmp_path, class_map):
    data, dataset = _coco_case(tmp_path)
    frame_of_image, names, _ = objects.read_categories(dataset, "number")
    labels = objects.LabelMap(class_map, list(names.values()))
    bulk = objects._bulk_results(data, frame_of_image, names)
    careful = objects._careful_results(tmp_path / "r.json", data, frame_of_image, names, dataset)
    assert bulk is not None
    for a, b in zip(bulk, careful):
        np.testing.assert_array_equal(a, b)
    frame, box, score, probs = objects._per_box(*bulk, labels)
    # the reference: every box's per-class scores summed in list order, through LabelMap.probs
    per_box: dict = {}
    for r in json.loads(data):
        x, y, w, h = r["bbox"]
        key = (frame_of_image[r["image_id"]], (x, y, x + w, y + h))
        classes = per_box.setdefault(key, {})
        classes[names[r["category_id"]]] = classes.get(names[r["category_id"]], 0.0) + r["score"]
    expected = [(f, b, *labels.probs(s)) for (f, b), s in per_box.items() if labels.probs(s) is not None]
    expected.sort(key=lambda e: e[0])                           # frames in order, boxes as first listed
    got = sorted(zip(frame.tolist(), map(tuple, box.tolist()), score.tolist(), probs.tolist()),
                 key=lambda e: e[0])
    assert [(f, b) for f, b, _, _ in got] == [(f, b) for f, b, _, _ in expected]
    assert [s for _, _, s, _ in got] == [s for _, _, s, _ in expected]
    assert [p for _, _, _, p in got] == [p for _, _, _, p in expected]


@pytest.mark.parametrize("data", [b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, 3]}]',
                                  b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, 3, 4], "score": null}]',
                                  b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, 3, 4]}]',   # no score
                                  b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, 3, 4], "score": 1.01}]',
                                  b'[{"image_id": 999, "category_id": 10, "bbox": [1, 2, 3, 4], "score": 1}]',
                                  b'[{"image_id": 100, "category_id": 11, "bbox": [1, 2, 3, 4], "score": 1}]',
                                  b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, -3, 4], "score": 1}]',
                                  b'[{"image_id": true, "category_id": 10, "bbox": [1, 2, 3, 4], "score": 1}]',
                                  b'[null]', b"[1]", b"[] []"])
def test_unusual_coco_results_go_the_careful_way(tmp_path, data):
    _, dataset = _coco_case(tmp_path)
    frame_of_image, names, _ = objects.read_categories(dataset, "number")
    good = b'[{"image_id": 100, "category_id": 10, "bbox": [1, 2, 3, 4], "score": 0.5, "area": 12}]'
    assert objects._bulk_results(good, frame_of_image, names) is not None
    assert objects._bulk_results(data, frame_of_image, names) is None


# ---- progress: on stderr, a line every tenth when it is not a terminal, none with --quiet ----

def test_progress_off_a_terminal_is_a_line_every_tenth():
    import io
    from collabviz.detect_cli import Progress
    stream = io.StringIO()
    bar = Progress(None, stream, what="import openpose", unit="files", every=None)
    bar.total = 18_000
    for done in range(512, 18_000, 512):
        bar(done, done / 6000)
    bar(18_000, 3.0)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert 9 <= len(lines) <= 11 and "\r" not in stream.getvalue()
    assert lines[-1].startswith("import openpose [") and "18000/18000" in lines[-1] and "6000.0 files/s" in lines[-1]


def test_import_reports_progress_on_stderr_only_and_quiet_silences_it(tmp_path, monkeypatch, capsys):
    import argparse
    from collabviz import importers
    from test_importers import COCO_DATASET, COCO_RESULTS, cli
    kp = tmp_path / "kp"
    kp.mkdir()
    for i in range(3):
        (kp / f"P01_{i:012d}_keypoints.json").write_text(BODY_25_FRAME)
    (tmp_path / "r.json").write_text(COCO_RESULTS)
    (tmp_path / "d.json").write_text(COCO_DATASET)
    argv = ["import", "openpose", str(kp), "--objects", str(tmp_path / "r.json"), "--categories",
            str(tmp_path / "d.json"), "--fps", "25", "--out", str(tmp_path / "clip")]
    r = cli(*argv)   # quick: no bar, only what was written
    assert r.returncode == 0 and r.stderr == "" and r.stdout == f"wrote {tmp_path / 'clip' / 'detections.json'}\n"
    parser = argparse.ArgumentParser()
    importers.add_commands(parser.add_subparsers(dest="command"))
    monkeypatch.setattr(importers, "QUIET_START_S", 0.0)   # as if reading took long
    for quiet in (False, True):
        args = parser.parse_args(argv + ["--force"] + ["--quiet"] * quiet)
        assert args.handler(args) == 0
        out, err = capsys.readouterr()
        assert out.startswith("wrote ") and "import openpose" not in out
        assert (err == "") if quiet else (err.splitlines()[-1].startswith("import openpose [") and "3/3" in err)


# ---- a folder of 100,000 files: an import, or one line soon; memory a chunk's worth ----

def _files(folder, names, data=b""):
    folder.mkdir()
    for name in names:
        fd = os.open(folder / name, os.O_CREAT | os.O_WRONLY, 0o644)
        os.write(fd, data)
        os.close(fd)
    return folder


@pytest.mark.slow   # 200,000 files made: seconds on a loaded machine
def test_a_folder_of_100000_files_is_one_line_and_writes_nothing(tmp_path):
    from test_importers import COCO_DATASET, COCO_RESULTS, cli, one_line
    (tmp_path / "r.json").write_text(COCO_RESULTS)
    (tmp_path / "d.json").write_text(COCO_DATASET)
    common = ["--objects", tmp_path / "r.json", "--categories", tmp_path / "d.json", "--fps", 25]
    others = _files(tmp_path / "others", (f"frame_{i:06d}.jpg" for i in range(100_000)))
    r = cli("import", "openpose", others, *common, "--out", tmp_path / "a")
    one_line(r, str(others), "no *_keypoints.json files", "100,000 files and folders have other names")
    empty = _files(tmp_path / "empty", (f"P01_{i:012d}_keypoints.json" for i in range(100_000)))
    r = cli("import", "openpose", empty, *common, "--out", tmp_path / "b")
    one_line(r, "P01_000000000000_keypoints.json", "not JSON")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_reading_a_chunk_at_a_time_gives_the_same_clip(tmp_path, monkeypatch):
    """A folder is read ``CHUNK`` files at a time (memory stays a chunk's worth): a chunk's
    people must keep their files' frames, and a chunk the bulk path refuses (here one file
    without hand lists, which the careful path reads) is read the careful way, alone."""
    import argparse
    from collabviz import importers
    doc = json.loads((SAMPLE / "detections.json").read_text())
    keypoints, results, dataset = to_openpose_and_coco(doc, tmp_path / "in")
    no_hands = COCO_18_FRAME.replace('"hand_left_keypoints_2d":[],"hand_right_keypoints_2d":[],', "")
    assert no_hands != COCO_18_FRAME and openpose._bulk_people([no_hands.encode()], 0.2) is None   # missing: null to Arrow
    (keypoints / "clip_000000000005_keypoints.json").write_text(no_hands)
    parser = argparse.ArgumentParser()
    importers.add_commands(parser.add_subparsers(dest="command"))

    def imported(out, chunk):
        monkeypatch.setattr(openpose, "CHUNK", chunk)
        args = parser.parse_args(["import", "openpose", str(keypoints), "--objects", str(results), "--categories",
                                  str(dataset), "--class-map", "as-is", "--fps", "30", "--out", str(out), "--quiet"])
        assert args.handler(args) == 0
        return json.loads((out / "detections.json").read_text())["frames"]

    whole = imported(tmp_path / "whole", 10_000)
    assert imported(tmp_path / "chunks", 7) == whole
    assert [p["box"][0] for f in whole if f["index"] == 5 for p in f["persons"]] == [274.4]   # that file's person


# ---- the written clip is checked on the importer's columns: they must be the file ----

def _read_as_openpose(sample, tmp_path, out):
    """``openpose.read`` of ``sample`` re-expressed as OpenPose keypoints and COCO results."""
    import argparse
    from collabviz import importers
    doc = json.loads((sample / "detections.json").read_text())
    keypoints, results, dataset = to_openpose_and_coco(doc, tmp_path / "in")
    parser = argparse.ArgumentParser()
    importers.add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["import", "openpose", str(keypoints), "--objects", str(results), "--categories",
                              str(dataset), "--class-map", "as-is", "--fps", "30", "--out", str(out)])
    (clip,) = openpose.read(args, lambda done, total: None, out)
    return clip


@pytest.mark.parametrize("sample", sorted(p for p in (ROOT / "sample_clips").iterdir()
                                          if (p / "detections.json").is_file())[:4], ids=lambda p: p.name[:1])
def test_the_columns_checked_in_memory_are_the_written_file(tmp_path, sample):
    import dataclasses
    import pipeline
    from pipeline.detections import detections_from_columns, document
    from collabviz import importers
    clip = _read_as_openpose(sample, tmp_path, tmp_path / "clip")
    assert clip.columns is not None
    importers.write_imported([clip], tmp_path / "clip", "import openpose", True)
    written = pipeline.load_detections(tmp_path / "clip" / "detections.json")
    header = document(clip.clip, clip.labels, [], source=clip.source)
    in_memory = detections_from_columns(header, clip.columns, str(tmp_path / "clip" / "detections.json"))
    assert in_memory is not None
    for f in dataclasses.fields(written):
        a, b = getattr(written, f.name), getattr(in_memory, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name


# ---- the file is written from the columns: the same bytes as orjson of the frames as dicts ----

def _frames_as_dicts(c) -> list[dict]:
    """The reference: each listed frame's entries as v1 dicts, one Python loop per kind."""
    from pipeline.types import CONTACT_STATES
    frames = {int(i): {"index": int(i), "hands": [], "objects": [], "persons": []} for i in c.listed}
    for f, p, r, box, score, contact in zip(c.hand_frame, c.hand_person, c.hand_right, c.hand_box, c.hand_score,
                                            c.hand_contact):
        hand = {"person": int(p), "side": "right" if r else "left", "box": [float(v) for v in box],
                "score": float(score)}
        if not np.isnan(contact):
            hand["contact"] = CONTACT_STATES[int(contact)]
        frames[int(f)]["hands"].append(hand)
    for f, t, box, score, probs in zip(c.object_frame, c.object_track, c.object_box, c.object_score, c.object_probs):
        frames[int(f)]["objects"].append({"track": int(t), "box": [float(v) for v in box], "score": float(score),
                                          "probs": [float(v) for v in probs]})
    for f, i, box, score in zip(c.person_frame, c.person_id, c.person_box, c.person_score):
        frames[int(f)]["persons"].append({"id": int(i), "box": [float(v) for v in box], "score": float(score)})
    return [frames[int(i)] for i in c.listed]


def _columns_of_doc(doc):
    from pipeline import bulk
    return bulk.gather(doc["frames"], bulk.Limits(doc["clip"]["num_frames"], len(doc["labels"]), 1e9, 0.01))


@pytest.mark.parametrize("case", ["sample import", "contact and persons", "frames out of order", "empty"])
def test_the_file_written_from_columns_is_the_frames_as_dicts(tmp_path, case):
    import dataclasses
    import orjson
    from pipeline.synthetic import random_clip
    from collabviz.importers import v1_text
    if case == "sample import":
        columns = _read_as_openpose(SAMPLE, tmp_path, tmp_path / "c").columns
    else:
        doc = random_clip(150, persons=3, seed=9, contact=True).to_dict()
        for f in doc["frames"]:
            f["persons"] = [{"id": p, "box": [10.5 * p, -0.0, 10 * p + 50, 90.125], "score": 0.5} for p in (0, 2)]
        columns = _columns_of_doc(doc)
        if case == "frames out of order":       # entries not grouped by frame: each frame keeps its own, in order
            order = np.random.default_rng(1).permutation(len(columns.object_frame))
            columns = dataclasses.replace(columns, **{f: getattr(columns, f)[order] for f in (
                "object_frame", "object_track", "object_box", "object_score", "object_probs")})
        if case == "empty":
            columns = _columns_of_doc({**doc, "frames": []})
    assert columns is not None
    expected = orjson.dumps({"format": "x", "frames": _frames_as_dicts(columns), "source": "s"})
    assert v1_text.document_bytes(orjson.dumps({"format": "x", "frames": [], "source": "s"}), columns) == expected
    if case == "contact and persons":
        assert b'"contact":"' in expected and b'"persons":[{' in expected


def test_an_entry_of_a_frame_not_listed_is_refused():
    import dataclasses
    from pipeline.synthetic import random_clip
    from collabviz.importers import v1_text
    columns = _columns_of_doc(random_clip(30, seed=2).to_dict())
    with pytest.raises(ValueError, match="not listed"):
        v1_text.frames_bytes(dataclasses.replace(columns, listed=columns.listed[1:]))
