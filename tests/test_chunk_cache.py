"""The viewer's clip layers kept on disk (``collabviz.chunk_cache``): read back equal to
building them, keyed by the detections and the code, refused when swapped or damaged,
never holding the video, and nothing kept with the cache off."""

import dataclasses
import shutil
import warnings

import pytest

import pipeline
from pipeline.synthetic import random_clip
from collabviz import chunk_cache, recording
from collabviz.views.base import Content

from conftest import ROOT

CLIP = ROOT / "sample_clips" / "a-stir-and-cut"


def data(chunks) -> list:
    """The chunks' content, without the row ids that differ per build."""
    out = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        cols = tuple((name, tuple(map(repr, batch.column(name).to_pylist())))
                     for name in batch.schema.names if name != "rerun.controls.RowId")
        out.append((chunk.entity_path, chunk.is_static, cols))
    return sorted(out)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COLLABVIZ_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("COLLABVIZ_CACHE", raising=False)
    return tmp_path / "cache" / "chunks"


@pytest.fixture
def builds(monkeypatch):
    """The views built (not read from the cache), one list per call of ``clip_chunks``."""
    calls = []
    real = recording.clip_chunks

    def counted(content, embeds_input=None):
        chunks = real(content, embeds_input)
        calls.append((embeds_input, {c.entity_path for c in chunks}))
        return chunks
    monkeypatch.setattr(recording, "clip_chunks", counted)
    return calls


def content(frames=120, seed=3, video=None) -> Content:
    return Content(pipeline.run(random_clip(frames, seed=seed)), video=video)


def test_a_second_session_reads_the_boxes_equal_to_building_them(cache, builds):
    c = content()
    built = recording.clip_chunks(c)
    first = chunk_cache.cached_clip_chunks(c)
    assert len(list(cache.glob("*.rrd"))) == 1
    builds.clear()
    again = chunk_cache.cached_clip_chunks(c)
    assert [e for e, _ in builds] == [True], "the boxes must be read from the entry, not built"
    assert data(again) == data(first) == data(built)
    assert {c.entity_path for c in again} >= {"/scene/hands", "/scene/objects"}


def test_other_detections_or_other_code_get_their_own_entry(cache, builds, monkeypatch):
    a, b = content(seed=3), content(seed=4)
    chunk_cache.cached_clip_chunks(a)
    builds.clear()
    assert data(chunk_cache.cached_clip_chunks(b)) == data(recording.clip_chunks(b))
    assert False in [e for e, _ in builds], "other detections must not meet the first clip's boxes"
    det = a.result.detections
    moved = dataclasses.replace(det, hand_box=det.hand_box + 1.0)   # one field of the detections changed
    assert chunk_cache.key_of(a) != chunk_cache.key_of(Content(dataclasses.replace(a.result, detections=moved)))
    before = chunk_cache.key_of(a)
    monkeypatch.setattr(chunk_cache, "code_fingerprint", lambda: b"another collabviz")
    assert chunk_cache.key_of(a) != before
    assert len(list(cache.glob("*.rrd"))) == 2


@pytest.mark.parametrize("harm", ["swapped", "truncated"])
def test_a_swapped_or_damaged_entry_is_removed_and_built_again(cache, builds, harm, capsys):
    a, b = content(seed=3), content(seed=4)
    chunk_cache.cached_clip_chunks(a)
    chunk_cache.cached_clip_chunks(b)
    entry_a, entry_b = (cache / f"{chunk_cache.key_of(c)}.rrd" for c in (a, b))
    if harm == "swapped":
        shutil.copyfile(entry_b, entry_a)        # b's boxes under a's name
    else:
        entry_a.write_bytes(entry_a.read_bytes()[: entry_a.stat().st_size // 2])
    builds.clear()
    with warnings.catch_warnings(record=True) as warned:
        warnings.simplefilter("always")
        again = chunk_cache.cached_clip_chunks(a)
    assert not warned, "the one line on stderr says it; no library warning beside it"
    assert data(again) == data(recording.clip_chunks(a))
    assert False in [e for e, _ in builds]
    assert "damaged viewer cache entry" in capsys.readouterr().err
    assert chunk_cache.read_entry(entry_a, chunk_cache.key_of(a))   # rebuilt, sound


def test_the_video_is_built_each_time_and_never_copied_into_the_cache(cache, builds, tmp_path):
    from rerun.chunk import RrdReader
    video = tmp_path / "video.mp4"
    shutil.copyfile(CLIP / "video.mp4", video)     # a web copy, if one is made, goes beside a copy
    c = content(video=video)
    first = chunk_cache.cached_clip_chunks(c)
    assert "/scene/video" in {x.entity_path for x in first}
    entry, = cache.glob("*.rrd")
    assert "/scene/video" not in {x.entity_path for x in RrdReader(str(entry)).store().stream().to_chunks()}
    builds.clear()
    again = chunk_cache.cached_clip_chunks(c)
    assert builds == [(True, {"/scene/video"})]
    assert data(again) == data(first)


def test_with_the_cache_off_nothing_is_kept(cache, monkeypatch):
    monkeypatch.setenv("COLLABVIZ_CACHE", "off")
    c = content()
    assert data(chunk_cache.cached_clip_chunks(c)) == data(recording.clip_chunks(c))
    assert not cache.exists()


def test_a_cache_that_cannot_be_written_only_costs_speed(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("COLLABVIZ_CACHE_DIR", str(blocker))
    monkeypatch.delenv("COLLABVIZ_CACHE", raising=False)
    c = content()
    assert data(chunk_cache.cached_clip_chunks(c)) == data(recording.clip_chunks(c))


def test_an_entry_this_process_cannot_touch_or_remove_is_still_read(cache, builds, monkeypatch):
    """A cache another user owns (or a read-only one): marking a sound entry as recently
    used fails, and that is no reason to call it damaged; nor is failing to remove a
    damaged one a reason to stop."""
    import os
    from pathlib import Path
    c = content()
    chunk_cache.cached_clip_chunks(c)
    builds.clear()

    def refused(*a, **k):
        raise PermissionError("read-only cache")
    monkeypatch.setattr(os, "utime", refused)
    monkeypatch.setattr(Path, "unlink", refused)
    assert data(chunk_cache.cached_clip_chunks(c)) == data(recording.clip_chunks(c))
    assert [e for e, _ in builds] == [True, None]   # the video's views, then the test's own build: none from the cache
    entry, = cache.glob("*.rrd")
    entry.write_bytes(b"damaged")
    assert data(chunk_cache.cached_clip_chunks(c)) == data(recording.clip_chunks(c))
