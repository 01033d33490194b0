"""The binary cache of validated detections: same arrays back, keyed by the bytes."""

import dataclasses
import json

import numpy as np
import pytest

from pipeline import DetectionsError, load_detections
from pipeline.detections_cache import KEEP, load_detections_cached
from pipeline.synthetic import ClipBuilder

from conftest import ROOT


def assert_same(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            np.testing.assert_array_equal(x, y)
            assert x.dtype == y.dtype, f.name
        else:
            assert x == y, f.name


def clip_file(tmp_path, name="c.json", frames=20):
    b = ClipBuilder(["pot", "spoon"], frames)
    b.hand(0, "right", range(frames), [10, 10, 30, 30], grasp={"PoS": 0.7, "Rest": 0.3})
    b.object(1, range(frames), [15, 15, 40, 40], "pot")
    doc = b.document()
    for fr in doc["frames"]:
        fr["persons"] = [{"id": 0, "box": [0, 0, 60, 120], "score": 0.9}]
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_a_cached_load_equals_a_fresh_one(tmp_path):
    cache = tmp_path / "cache"
    for path in (clip_file(tmp_path), ROOT / "sample_clips" / "l-not-touching-the-bowl" / "detections.json"):
        fresh = load_detections(path)
        first = load_detections_cached(path, cache)
        again = load_detections_cached(path, cache)      # from the .npz
        assert_same(fresh, first)
        assert_same(fresh, again)
    assert len(list(cache.glob("*.npz"))) == 2


def test_edited_bytes_miss_and_bad_files_are_never_cached(tmp_path):
    cache = tmp_path / "cache"
    path = clip_file(tmp_path)
    load_detections_cached(path, cache)
    doc = json.loads(path.read_text())
    doc["frames"][3]["hands"][0]["score"] = "high"           # now invalid
    path.write_text(json.dumps(doc))
    with pytest.raises(DetectionsError, match="score"):
        load_detections_cached(path, cache)
    assert len(list(cache.glob("*.npz"))) == 1
    doc["frames"][3]["hands"][0]["score"] = 0.5
    path.write_text(json.dumps(doc))
    assert load_detections_cached(path, cache).hand_score[3, 0] == 0.5


def test_the_cache_keeps_only_the_newest_entries(tmp_path):
    cache = tmp_path / "cache"
    for n in range(KEEP + 3):
        load_detections_cached(clip_file(tmp_path, f"c{n}.json", frames=10 + n), cache)
    assert len(list(cache.glob("*.npz"))) == KEEP
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]
