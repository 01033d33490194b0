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


# --- issue 24 (5, 6) and 23 (2): detection caches keyed by what they depend on, verified, placed ---

import shutil
import subprocess
import sys

from collabviz.cli import main
from pipeline import cachedirs
from pipeline.perception import detect as detect_mod

from conftest import shared, shared_copy

IMAGE_A, IMAGE_B = "COCO_val2017_000000002431.jpg", "COCO_val2017_000000009590.jpg"


@pytest.fixture
def user_cache(tmp_path, monkeypatch):
    """A private user cache, and no --cache choice left over from another test."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.delenv("COLLABVIZ_CACHE_DIR", raising=False)
    monkeypatch.setenv(cachedirs.ENV, "auto")  # restored at teardown, whatever --cache set
    return tmp_path / "xdg" / "collabviz"


def objects_flag():
    return ["--objects", str(shared("models", "yolox_nano.onnx"))]


def cli_lines(capsys, *args):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err.strip().splitlines()


def entries(folder):
    return sorted(p.name for p in folder.rglob("*.json")) if folder.exists() else []


def test_a_replaced_input_never_gets_the_old_inputs_detections(tmp_path, user_cache, capsys):
    """Without models, run takes the entry made from the input's current bytes, not the newest."""
    image = shared_copy(tmp_path / "in", "images", IMAGE_A)
    assert cli_lines(capsys, "detect", image, "--quiet", *objects_flag())[0] == 0
    shutil.copy(shared("images", IMAGE_B), image)             # the same name, other content
    status, _, err = cli_lines(capsys, "run", image, "--quiet")
    assert status == 2 and len(err) == 1 and "current content" in err[0] and "--objects" in err[0], err
    assert cli_lines(capsys, "detect", image, "--quiet", *objects_flag())[0] == 0
    shutil.copy(shared("images", IMAGE_A), image)             # back: A's entry fits again
    chosen = detect_mod.cached_entry(image)
    assert detect_mod.entry_header(chosen)[1] == detect_mod.input_digest(image)
    assert len(entries(tmp_path / "in")) == 2


def test_several_entries_of_one_input_are_not_chosen_between_by_time(tmp_path, user_cache, capsys):
    image = shared_copy(tmp_path / "in", "images", IMAGE_A)
    for score in ("0.3", "0.5"):
        assert cli_lines(capsys, "detect", image, "--quiet", "--object-score", score, *objects_flag())[0] == 0
    status, _, err = cli_lines(capsys, "run", image, "--quiet")
    assert status == 2 and len(err) == 1 and "2 cached detections" in err[0], err


def test_the_key_covers_the_detector_code_models_and_settings(tmp_path, monkeypatch):
    image = shared_copy(tmp_path, "images", IMAGE_A)
    settings = detect_mod.DetectSettings(objects=str(shared("models", "yolox_nano.onnx")))
    key = detect_mod.cache_key(image, settings)
    assert detect_mod.cache_key(image, settings.replace(object_score=0.5)) != key
    assert detect_mod.cache_key(image, settings.replace(objects=str(shared("models", "yolo-fastest-1.1.cfg")))) != key
    monkeypatch.setattr(detect_mod, "code_fingerprint", lambda: "another detector")
    assert detect_mod.cache_key(image, settings) != key


def damage_truncate(entry, other):
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])


def damage_swap(entry, other):
    entry.write_bytes(other.read_bytes())                    # another input's entry under this name


def damage_frames_not_a_list(entry, other):
    doc = json.loads(entry.read_text())                       # its header (first) stays as written
    doc["frames"] = {"0": doc["frames"]}
    entry.write_text(json.dumps(doc, separators=(",", ":")))


def damage_deep(entry, other):
    head = entry.read_bytes()[:entry.read_bytes().index(b"}") + 1]
    entry.write_bytes(head + b',"frames":' + b"[" * 100_000 + b"]" * 100_000 + b"}")


@pytest.mark.parametrize("damage", [damage_truncate, damage_swap, damage_frames_not_a_list, damage_deep])
def test_a_damaged_detection_entry_is_removed_and_made_again(tmp_path, user_cache, capsys, damage):
    images = [shared_copy(tmp_path / "in", "images", name) for name in (IMAGE_A, IMAGE_B)]
    for image in images:
        assert cli_lines(capsys, "detect", image, "--quiet", *objects_flag())[0] == 0
    entry_a, entry_b = (detect_mod.cached_entry(image) for image in images)
    good = entry_a.read_bytes()
    damage(entry_a, entry_b)
    status, out, err = cli_lines(capsys, "detect", images[0], "--quiet", *objects_flag())
    assert status == 0 and out.startswith("detected:"), (out, err)   # not "cached:"
    assert len(err) == 1 and str(entry_a) in err[0] and "removed" in err[0], err
    assert json.loads(entry_a.read_bytes())["frames"] == json.loads(good)["frames"]
    damage(entry_a, entry_b)                                  # and run, without models, heals too
    status, _, err = cli_lines(capsys, "run", images[0], "--quiet")
    assert status == 2 and "removed" in err[0] and "current content" in err[-1], err


def test_a_damaged_or_swapped_array_entry_is_rebuilt(tmp_path, capsys):
    cache = tmp_path / "cache"
    a, b = clip_file(tmp_path, "a.json", frames=20), clip_file(tmp_path, "b.json", frames=30)
    fresh_a = load_detections(a)
    load_detections_cached(a, cache)
    load_detections_cached(b, cache)
    entry_a, entry_b = sorted(cache.glob("*.npz"), key=lambda p: p.stat().st_size)
    data = bytearray(entry_a.read_bytes())
    data[len(data) // 2] ^= 0xFF                              # one flipped byte: the zip's CRC
    entry_a.write_bytes(bytes(data))
    assert_same(load_detections_cached(a, cache), fresh_a)
    assert "removed" in capsys.readouterr().err
    assert_same(load_detections_cached(a, cache), fresh_a)     # rebuilt: silent now
    assert capsys.readouterr().err == ""
    entry_a.write_bytes(entry_b.read_bytes())                 # b's arrays under a's key
    assert_same(load_detections_cached(a, cache), fresh_a)
    assert "key does not match" in capsys.readouterr().err


# --- where caches go ---------------------------------------------------------

def test_a_folder_whose_mode_says_read_only_gets_no_cache_even_as_root(tmp_path, user_cache, capsys):
    folder = tmp_path / "shared-data"
    image = shared_copy(folder, "images", IMAGE_A)
    folder.chmod(0o555)
    try:
        status, out, _ = cli_lines(capsys, "detect", image, "--quiet", *objects_flag())
        assert status == 0 and sorted(p.name for p in folder.iterdir()) == [IMAGE_A]
        assert out.split(": ", 1)[1].strip().startswith(str(user_cache / "inputs"))
        assert cli_lines(capsys, "run", image, "--quiet")[0] == 0          # found there again
        status, _, err = cli_lines(capsys, "detect", image, "--quiet", "--cache", "beside", *objects_flag())
        assert status == 2 and len(err) == 1 and "--cache user" in err[0], err
    finally:
        folder.chmod(0o755)


def test_batch_on_a_folder_whose_mode_says_read_only(tmp_path, user_cache, capsys):
    folder = tmp_path / "shared-data"
    image = shared_copy(folder, "images", IMAGE_A)
    folder.chmod(0o555)
    try:
        status, _, err = cli_lines(capsys, "batch", image, "--out", tmp_path / "runs", "--quiet", *objects_flag())
        assert status == 0, err
        assert sorted(p.name for p in folder.iterdir()) == [IMAGE_A] and len(entries(user_cache / "inputs")) == 1
        status, _, err = cli_lines(capsys, "batch", image, "--out", tmp_path / "runs2", "--quiet",
                                   "--cache", "beside", *objects_flag())
        assert status == 1 and "internal error" not in " ".join(err) and "--cache user" in err[-1], err
    finally:
        folder.chmod(0o755)


def test_cache_user_and_off_keep_input_folders_clean(tmp_path, user_cache, capsys):
    image = shared_copy(tmp_path / "in", "images", IMAGE_A)
    status, out, _ = cli_lines(capsys, "detect", image, "--quiet", "--cache", "user", *objects_flag())
    assert status == 0 and entries(tmp_path / "in") == [] and len(entries(user_cache / "inputs")) == 1
    shutil.rmtree(user_cache)
    status, out, _ = cli_lines(capsys, "detect", image, "--quiet", "--cache", "off", *objects_flag(),
                               "--out", tmp_path / "out.json")
    assert status == 0 and json.loads((tmp_path / "out.json").read_text())["frames"]
    assert entries(tmp_path / "in") == [] and not user_cache.exists()
    assert "cache" not in json.loads((tmp_path / "out.json").read_text())   # --out is a plain detections file


def read_only_mount_or_skip():
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1)")
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount --bind -o ro / /mnt 2>/dev/null || "
                            "mount -t tmpfs -o ro tmpfs /mnt"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a read-only mount here: {probe.stderr.decode().strip()}")


def test_a_read_only_mount_is_usable_and_decided_before_the_work(tmp_path, user_cache):
    """A real read-only bind mount (in a private mount namespace): detect writes its
    cache to the user cache, and ``--cache beside`` refuses before detecting anything."""
    read_only_mount_or_skip()
    ro = tmp_path / "ro"
    image = shared_copy(ro, "images", IMAGE_A)
    env = {**__import__("os").environ, "PYTHONPATH": str(ROOT)}

    def detect_ro(*flags):
        script = 'mount --bind -o ro "$0" "$0" && exec "$@"'
        return subprocess.run(["unshare", "-m", "sh", "-c", script, str(ro), sys.executable, "-m", "collabviz",
                               "detect", str(image), "--quiet", *objects_flag(), *flags],
                              capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    r = detect_ro("--out", tmp_path / "out.json")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in ro.iterdir()) == [IMAGE_A] and len(entries(user_cache / "inputs")) == 1
    assert json.loads((tmp_path / "out.json").read_text())["frames"]
    shutil.rmtree(user_cache)
    r = detect_ro("--cache", "beside")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "read-only" in lines[0] and "Traceback" not in r.stderr
    assert not user_cache.exists()


def test_the_probe_decides_by_trying(tmp_path, monkeypatch):
    """``os.access`` says yes as root on a read-only file system; the probe write does not."""
    import errno
    import tempfile
    assert cachedirs.takes_writes(tmp_path)

    def erofs(*args, **kw):
        raise OSError(errno.EROFS, "Read-only file system")
    monkeypatch.setattr(tempfile, "mkstemp", erofs)
    assert not cachedirs.takes_writes(tmp_path)
    monkeypatch.setenv(cachedirs.ENV, "auto")
    assert cachedirs.write_folder(tmp_path) == cachedirs.user_folder(tmp_path)


def test_an_entry_this_process_cannot_touch_or_remove_is_still_read(tmp_path, monkeypatch, capsys):
    """A read-only cache (another user's): marking a sound entry recently used fails, which
    is no reason to call it damaged; failing to remove a damaged one is no traceback."""
    import os
    from pathlib import Path
    cache, path = tmp_path / "cache", clip_file(tmp_path)
    fresh = load_detections_cached(path, cache)

    def refused(*a, **k):
        raise PermissionError("read-only cache")
    monkeypatch.setattr(os, "utime", refused)
    monkeypatch.setattr(Path, "unlink", refused)
    assert_same(fresh, load_detections_cached(path, cache))
    assert "damaged" not in capsys.readouterr().err
    entry, = cache.glob("*.npz")
    entry.write_bytes(b"damaged")
    assert_same(fresh, load_detections_cached(path, cache))
