"""The loader's bulk paths (decoded objects, and Arrow's reading of the file)
accept only what the careful path accepts, and build the same arrays: on valid
clips (where they must actually be taken) and on every kind of broken document
the fuzz test makes."""

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from pipeline import DetectionsError, bulk, load_detections, parse_detections
from pipeline import detections as detections_mod
from pipeline.synthetic import random_clip

from conftest import ROOT
from test_fuzz import VALID, mutated_detections

SAMPLES = sorted((ROOT / "sample_clips").glob("*/detections.json"))


def careful(doc, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(detections_mod.bulk, "gather", lambda *a, **k: None)
        return parse_detections(doc, source="f.json")


def from_file(data: bytes, tmp_path, monkeypatch):
    """``load_detections`` of ``data``, and whether Arrow's path gave the answer."""
    path = tmp_path / "f.json"
    path.write_bytes(data)
    answers = []
    real = bulk.gather_arrow
    with monkeypatch.context() as m:
        m.setattr(detections_mod.bulk, "gather", lambda *a, **k: None)  # the decoded path stays careful
        m.setattr(detections_mod.bulk, "gather_arrow", lambda *a, **k: answers.append(real(*a, **k)) or answers[-1])
        det = load_detections(path)
    return dataclasses.replace(det, source="f.json"), bool(answers) and answers[-1] is not None


def limits(doc):
    return bulk.Limits(doc["clip"]["num_frames"], len(doc["labels"]), 1e9, 0.01)


def assert_same(a, b) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name
        else:
            assert x == y, f.name


def with_persons(doc):
    for frame in doc["frames"]:
        frame["persons"] = [{"id": p, "box": [10 * p, 0, 10 * p + 50, 90], "score": 0.5} for p in (0, 2)]
    return doc


def with_contact(doc, states=("N", "S", "O", "P", "F", None)):
    """Hands carrying a detector's contact state, as ``collabviz import epic-hoa``
    writes them (a few left without one, one with an explicit null)."""
    doc = json.loads(json.dumps(doc))
    hands = [h for f in doc["frames"] for h in f["hands"]]
    for i, hand in enumerate(hands):
        if states[i % len(states)] is not None:
            hand["contact"] = states[i % len(states)]
    if len(hands) > 1:
        hands[1]["contact"] = None
    return doc


@pytest.mark.parametrize("doc", [json.loads(p.read_text()) for p in SAMPLES]
                         + [random_clip(300, persons=3, seed=4).to_dict(),
                            with_persons(random_clip(120, seed=5).to_dict()),
                            random_clip(200, seed=6, contact=True).to_dict(),
                            with_contact(VALID), with_contact(VALID, ("P",)),
                            with_contact(VALID, (None,))],
                         ids=[p.parent.name for p in SAMPLES] + ["random", "persons", "contact", "contact mixed",
                                                                  "contact one state", "contact null"])
def test_valid_documents_take_the_bulk_paths_and_equal_the_careful_one(doc, tmp_path, monkeypatch):
    assert bulk.gather(doc["frames"], limits(doc)) is not None, "a valid document must not need the careful path"
    expected = careful(doc, monkeypatch)
    assert_same(parse_detections(doc, source="f.json"), expected)
    read, by_arrow = from_file(json.dumps(doc).encode(), tmp_path, monkeypatch)
    assert by_arrow, "a valid file must be read by Arrow's path"
    assert_same(read, expected)
    stated = [h.get("contact") for f in doc["frames"] for h in f["hands"] if h.get("contact") is not None]
    assert (expected.hand_contact is not None) == bool(stated)
    written = [h["contact"] for f in expected.to_dict()["frames"] for h in f["hands"] if "contact" in h]
    assert sorted(written) == sorted(stated)  # every state kept, none made up


@settings(max_examples=150, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=mutated_detections() | mutated_detections(with_contact(VALID)))
def test_a_broken_document_is_refused_by_all_or_read_alike(data, tmp_path_factory, monkeypatch):
    try:
        doc = json.loads(data)
    except (ValueError, RecursionError):
        doc = None  # not JSON: only the file path sees it
    expected = None
    if doc is not None:
        try:
            expected = careful(doc, monkeypatch)
        except (DetectionsError, RecursionError):
            pass
    readers = [lambda: from_file(data, tmp_path_factory.mktemp("f"), monkeypatch)[0]]
    if doc is not None:
        readers.append(lambda: parse_detections(doc, source="f.json"))
    for read in readers:
        try:
            got = read()
        except (DetectionsError, RecursionError) as exc:
            assert expected is None, f"a bulk path refused what the careful path accepts: {exc}"
            continue
        assert expected is not None, "a bulk path accepted what the careful path refuses"
        assert_same(got, expected)


def _object(doc):
    return next(f for f in doc["frames"] if f["objects"])["objects"][0]


def _hand_frame(doc):
    return next(f for f in doc["frames"] if f["hands"])


BROKEN = {
    "bool coordinate": lambda d: _object(d)["box"].__setitem__(1, True),
    "huge coordinate": lambda d: _object(d)["box"].__setitem__(1, 10**400),
    "text coordinate": lambda d: _object(d)["box"].__setitem__(1, "3"),
    "nan coordinate": lambda d: _object(d)["box"].__setitem__(1, float("nan")),
    "inverted box": lambda d: _object(d).__setitem__("box", [50, 10, 20, 40]),
    "far box": lambda d: _object(d).__setitem__("box", [0, 0, 2e9, 40]),
    "probs off": lambda d: _object(d).__setitem__("probs", [p * 1.5 for p in _object(d)["probs"]]),
    "negative prob": lambda d: _object(d)["probs"].__setitem__(0, -0.1),
    "negative score": lambda d: _object(d).__setitem__("score", -1),
    "track twice": lambda d: next(f for f in d["frames"] if f["objects"])["objects"].append(dict(_object(d))),
    "hand twice": lambda d: _hand_frame(d)["hands"].append(dict(_hand_frame(d)["hands"][0])),
    "bad side": lambda d: _hand_frame(d)["hands"][0].__setitem__("side", "up"),
    "unknown contact state": lambda d: _hand_frame(d)["hands"][0].__setitem__("contact", "X"),
    "lower-case contact state": lambda d: _hand_frame(d)["hands"][0].__setitem__("contact", "p"),
    "contact as a number": lambda d: _hand_frame(d)["hands"][0].__setitem__("contact", 3),
    "contact as a list": lambda d: _hand_frame(d)["hands"][0].__setitem__("contact", ["P"]),
    "frame twice": lambda d: d["frames"][1].__setitem__("index", d["frames"][0]["index"]),
    "frame out of range": lambda d: d["frames"][-1].__setitem__("index", 10**6),
    "persons null": lambda d: d["frames"][0].__setitem__("persons", None),
    "persons null everywhere": lambda d: [f.__setitem__("persons", None) for f in d["frames"]],
    "person twice": lambda d: d["frames"][0].__setitem__(
        "persons", [{"id": 1, "box": [0, 0, 5, 5], "score": 1}] * 2),
}


@pytest.mark.parametrize("name", BROKEN)
def test_each_broken_rule_goes_to_the_careful_path(name, tmp_path, monkeypatch):
    doc = random_clip(20, seed=1).to_dict()
    BROKEN[name](doc)
    assert bulk.gather(doc["frames"], limits(doc)) is None
    with pytest.raises(DetectionsError, match=r"^f\.json: "):
        parse_detections(doc, source="f.json")
    data = json.dumps(doc).encode()
    read = bulk.read_json(data)
    assert read is None or bulk.gather_arrow(read[1], limits(doc)) is None
    with pytest.raises(DetectionsError, match=r"f\.json: "):
        from_file(data, tmp_path, monkeypatch)


HOSTILE = {
    "null": b"null", "spaced null": b" \n null", "null then object": b"null {}",
    "deep in a known field": b'{"frames": [{"index": 0, "hands": [{"box": ' + b"[" * 200_000 + b"]" * 200_000 + b"}]}]}",
    "deep in an unknown field": b'{"x": ' + b"[" * 200_000 + b"]" * 200_000 + b"}",
    "deep objects": b'{"clip": ' + b'{"a": ' * 100_000 + b"1" + b"}" * 100_000 + b"}",
    "bad UTF-8": b'{"format": "\x80"}', "two documents": b"{} {}",
}


def test_hostile_files_are_refused_in_words_not_by_a_crash(tmp_path):
    """Arrow's reader is C++: a segfault there would kill the tool, so each case
    runs in a child process, which must refuse the file and exit normally."""
    import subprocess
    import sys
    files = {name: tmp_path / f"{i}.json" for i, name in enumerate(HOSTILE)}
    for name, data in HOSTILE.items():
        files[name].write_bytes(data)
    script = ("import sys\nfrom pipeline import DetectionsError, load_detections\n"
              "for path in sys.argv[1:]:\n"
              "    try:\n        load_detections(path)\n    except DetectionsError:\n        continue\n"
              "    print('accepted', path)\n")
    for name, path in files.items():
        r = subprocess.run([sys.executable, "-c", script, str(path)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and not r.stdout, (name, r.returncode, r.stdout, r.stderr[-300:])


class ReplayDetector:
    """Stands in for ``detect.Detector``: each frame's detections from a synthetic
    clip, so ``detect`` writes its real header (settings, cache stamp) around them."""

    def __init__(self, doc):
        self.labels = doc["labels"]
        self._frames = {f["index"]: f for f in doc["frames"]}
        self._next = 0

    def hand_finder(self):
        return None

    def frame(self, image, object_tracker, person_tracker, hand_finder=None):
        found = self._frames.get(self._next, {})
        self._next += 1
        return {name: found.get(name, []) for name in ("hands", "objects", "persons")}

    def close(self):
        pass


def test_files_detect_writes_take_the_arrow_path(tmp_path, monkeypatch):
    """``detect``'s header (``detector``: every setting, of each type; a cache entry's
    ``cache`` stamp) is in the bulk reader's schema, so its files open in bulk."""
    import cv2
    from pipeline.perception.detect import DetectSettings, cached_detections, strip_entry_header
    doc = with_persons(random_clip(50, seed=7).to_dict())
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(50):
        cv2.imwrite(str(frames / f"{i:06d}.png"), np.zeros((8, 8, 3), np.uint8))
    models = {name: tmp_path / f"{name}.bin" for name in ("objects", "poses", "classes", "class_map")}
    for path in models.values():
        path.write_bytes(b"model")
    settings = DetectSettings(**{k: str(v) for k, v in models.items()}, object_score=0.4, palm_interval=3,
                              persons=2)
    entry, cached = cached_detections(frames, settings, detector=ReplayDetector(doc))
    assert not cached
    written = json.loads(entry.read_text())
    assert "cache" in written and written["detector"]["palm_interval"] == 3 and written["detector"]["object_score"] == 0.4
    out = json.dumps(strip_entry_header(written), separators=(",", ":")).encode()  # what ``detect --out`` writes
    for name, data in (("cache entry", entry.read_bytes()), ("detect --out", out)):
        read, by_arrow = from_file(data, tmp_path, monkeypatch)
        assert by_arrow, f"a file detect writes ({name}) must be read by Arrow's path"
        assert_same(read, dataclasses.replace(careful(json.loads(data), monkeypatch), source="f.json"))


def test_the_unique_check_finds_a_pair_twice_whatever_the_ranges():
    """One integer key where the ranges fit, numpy's row-wise unique where they do not: the
    same answer as ``np.unique(axis=0)`` either way (ids as large as int64 holds included)."""
    from pipeline.bulk import Doubt, _unique
    rng = np.random.default_rng(1)
    for _ in range(400):
        n = int(rng.integers(1, 40))
        wide = rng.random() < 0.3
        cols = [rng.integers(-2**62, 2**62, n) if wide and k == 0 else rng.integers(-3, int(rng.integers(1, 6)), n)
                for k in range(int(rng.integers(1, 4)))]
        if wide and n > 1 and rng.random() < 0.5:
            for c in cols:
                c[-1] = c[0]                                # the same row twice, far apart in range
        twice = len(np.unique(np.stack(cols, axis=1), axis=0)) != n
        try:
            _unique(*cols)
            found = False
        except Doubt:
            found = True
        assert found == twice, cols
