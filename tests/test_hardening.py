"""Issue 14: hostile inputs get one line naming file, frame or field and exit 2
(or a warning and exit 0); no output overwrites an input; nothing is left behind.

Each case checks the exit status, that stderr is exactly one line without a
traceback, and that the user's files are untouched (bytes and mode).
"""

import copy
import gzip
import json
import os
import re
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from collabviz.cli import main

from conftest import ROOT, shared, shared_copy

CLIP_C = ROOT / "sample_clips" / "c-hold-pot-for-stir"
QUICKSTART = ROOT / "sample_clips" / "quickstart.json"


# --- helpers ----------------------------------------------------------------

def run_main(capsys, *args):
    """The CLI in this process (fast): (status, stdout, stderr lines)."""
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err.strip().splitlines()


def cli(*args, cwd=ROOT, preexec_fn=None, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "collabviz", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, preexec_fn=preexec_fn, timeout=timeout, **kw)


def one_line(lines, *needles) -> str:
    assert len(lines) == 1, lines
    line = lines[0]
    assert "Traceback" not in line and "internal error" not in line, line
    for needle in needles:
        assert str(needle) in line, (needle, line)
    return line


def snapshot(*paths) -> dict:
    out = {}
    for p in paths:
        for f in ([p] if Path(p).is_file() else sorted(Path(p).rglob("*"))):
            if f.is_file():
                out[str(f)] = (f.read_bytes(), f.stat().st_mode)
    return out


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def clip(tmp_path) -> Path:
    """A copy of sample clip (c): detections, video, truth."""
    d = tmp_path / "c"
    shutil.copytree(CLIP_C, d)
    return d


def detections_doc() -> dict:
    return json.loads((CLIP_C / "detections.json").read_text())


# --- 1, 5: detections files that are small but claim a lot, or are not UTF-8 JSON

def mutate(**where):
    def apply(doc):
        for path, value in where.items():
            node = doc
            keys = path.split(".")
            for k in keys[:-1]:
                node = node[int(k)] if isinstance(node, list) else node[k]
            last = keys[-1]
            node[int(last) if isinstance(node, list) else last] = value
        return doc
    return apply


DETECTION_CASES = {  # in this process: 10**8 frames, which a regression would allocate, runs in a bounded child below
    "num_frames 10**12": (mutate(**{"clip.num_frames": 10**12}), ["clip.num_frames", "limit"]),
    "box of 10**400": (mutate(**{"frames.0.hands.0.box": [10**400, 1, 2, 3]}), ["frame 0", "hands[0].box"]),
    "box beyond 1e9": (mutate(**{"frames.0.objects.0.box": [-1e300, 1, 2, 3]}), ["frame 0", "objects[0].box"]),
    "width 10**400": (mutate(**{"clip.width": 10**400}), ["clip.width"]),
    "empty label": (mutate(**{"labels.0": ""}), ["labels[0]"]),
    "label with a newline": (mutate(**{"labels.1": "po\nt"}), ["labels[1]"]),
}


@pytest.mark.parametrize("case", DETECTION_CASES)
def test_hostile_detections_are_one_line(capsys, clip, case):
    change, needles = DETECTION_CASES[case]
    path = clip / "detections.json"
    path.write_text(json.dumps(change(detections_doc())))
    before = snapshot(clip)
    start = time.perf_counter()
    status, _, err = run_main(capsys, "run", clip, "--quiet")
    assert status == 2 and time.perf_counter() - start < 10  # refused, not allocated
    one_line(err, path, *needles)
    assert snapshot(clip) == before


ENCODED = {
    "UTF-16": (lambda text: text.encode("utf-16"), "encoded as UTF-16"),
    "Latin-1": (lambda text: text.replace('"pot"', '"p\u00f4t"').encode("latin-1"), "not UTF-8 text (byte 0xf4"),
    "binary": (lambda text: os.urandom(3000) + b"\x00" + text.encode(), "binary data"),
    "nesting 100,000 deep": (lambda text: ("[" * 100_000 + "]" * 100_000).encode(), "nested too deeply"),
    "an integer of 5000 digits": (lambda text: text.replace('"num_frames":100', '"num_frames":1' + "0" * 5000)
                                  .encode(), "4300 digits"),
    "truncated": (lambda text: text[: len(text) // 2].encode(), "not JSON"),
}


@pytest.mark.parametrize("case", ENCODED)
def test_detections_in_another_encoding_are_one_line(capsys, clip, case):
    encode, needle = ENCODED[case]
    path = clip / "detections.json"
    path.write_bytes(encode(path.read_text()))
    status, _, err = run_main(capsys, "run", path, "--quiet")
    assert status == 2
    one_line(err, path, needle)


def test_the_memory_limit_is_checked_before_any_allocation(tmp_path):
    """A child limited to 1.5 GB of address space: the refusal comes first, no MemoryError."""
    path = tmp_path / "big.json"
    doc = detections_doc()
    doc["clip"]["num_frames"] = 10**8
    del doc["clip"]["video"]
    path.write_text(json.dumps(doc))
    r = cli("run", path, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (1536 << 20,) * 2))
    assert r.returncode == 2
    one_line(r.stderr.splitlines(), "clip.num_frames", "GiB", "the file lists frames up to 99")


# --- 5: params TOML, action tables, beliefs ----------------------------------

@pytest.mark.parametrize("text, needle", [
    (b"params = 5\n", "params: expected a table"),
    (b'params = "k1"\n', "params: expected a table"),
    (b"[params]\nk1 = 3\n# caf\xe9\n", "not UTF-8"),
    (b"\xff\xfe[\x00p\x00", "UTF-16"),
    (b"a = " + b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
])
def test_hostile_params_toml_is_one_line(capsys, tmp_path, text, needle):
    toml = tmp_path / "p.toml"
    toml.write_bytes(text)
    status, _, err = run_main(capsys, "run", QUICKSTART, "--params", toml, "--quiet")
    assert status == 2
    one_line(err, toml, needle)
    assert toml.read_bytes() == text


def shipped_table() -> dict:
    return json.loads((ROOT / "pipeline" / "data" / "action_table.json").read_text())


@pytest.mark.parametrize("case", ["utf16", "objects", "pair", "probs", "huge"])
def test_hostile_action_tables_are_one_line(capsys, tmp_path, case):
    table = shipped_table()
    path = tmp_path / "t.json"
    if case == "utf16":
        path.write_bytes(json.dumps(table).encode("utf-16"))
        needle = "UTF-16"
    else:
        if case == "objects":
            table["objects"], needle = 5, "objects"
        elif case == "pair":
            table["pairs"], needle = [{"first": "knife", "second": "unicorn", "probs": [1] * 10}], "pairs[0].second"
        elif case == "probs":
            table["pairs"], needle = [{"first": "knife", "second": "meat", "probs": ["x"] * 10}], "pairs[0].probs"
        else:
            table["objects"], needle = [f"o{i}" for i in range(50_000)], "limit"
        path.write_text(json.dumps(table))
    for command in (["actions", "knife", "meat"], ["run", QUICKSTART, "--quiet"]):
        status, _, err = run_main(capsys, *command, "--actions-table", path)
        assert status == 2
        one_line(err, path, needle)


@pytest.mark.parametrize("belief", ["knife=inf", "knife=nan", "knife=1e400", "knife=-1", "knife=0"])
def test_hostile_beliefs_are_one_line(capsys, belief):
    status, _, err = run_main(capsys, "actions", belief, "meat")
    assert status == 2
    one_line(err, belief)


def test_beliefs_near_the_float_limit_do_not_overflow(capsys):
    status, out, err = run_main(capsys, "actions", "knife=1e308,spoon=1e308", "meat", "--json")
    assert status == 0 and err == []
    assert abs(sum(v for k, v in json.loads(out).items() if k not in ("backoff", "evidence")) - 1) < 1e-6


# --- 5, 6: truth files ---------------------------------------------------------

TRUTHS = {
    "broken JSON": ('{"format":', "not JSON"),
    "foreign format": ('{"format": "labelme", "shapes": []}', "format"),
    "no expected list": ('{"format": "collabviz.truth", "version": 1, "expected": 3}', "expected"),
    "tokens not a list": ('{"format": "collabviz.truth", "version": 1, "expected": [{"tokens": "RH_P1"}]}',
                          "expected[0].tokens"),
    "a list": ("[1, 2]", "top level"),
}


@pytest.mark.parametrize("case", TRUTHS)
def test_eval_reports_a_bad_truth_file_as_one_line(capsys, tmp_path, case):
    text, needle = TRUTHS[case]
    d = tmp_path / "clips" / "x"
    shutil.copytree(CLIP_C, d)
    (d / "truth.json").write_text(text)
    before = snapshot(tmp_path / "clips")
    status, _, err = run_main(capsys, "eval", tmp_path / "clips")
    assert status == 2
    one_line(err, d / "truth.json", needle)
    assert snapshot(tmp_path / "clips") == before


@pytest.mark.parametrize("case", TRUTHS)
def test_run_warns_about_a_foreign_truth_file_and_runs(capsys, clip, case):
    (clip / "truth.json").write_text(TRUTHS[case][0])
    status, out, err = run_main(capsys, "run", clip)
    assert status == 0 and "Action Stir(spoon, pot)" in out and "truth:" not in out
    assert one_line(err, clip / "truth.json", "running without a verdict").startswith("collabviz: warning:")


# --- 2: outputs never overwrite inputs ----------------------------------------

@pytest.mark.parametrize("flags, needle", [
    (["--json", "{c}/detections.json"], "the detections"),
    (["--rrd", "{c}/video.mp4"], "the video"),
    (["--json", "{c}/truth.json"], "the truth file"),
    (["--json", "{c}/./../c/detections.json"], "the detections"),
    (["--json", "{c}/link.json"], "the detections"),
    (["--json", "{c}/out", "--rrd", "{c}/out"], "both --json and --rrd"),
    (["--json", "-", "--rrd", "-"], "standard output"),
    (["--params", "{c}/p.toml", "--json", "{c}/p.toml"], "the parameter file"),
])
def test_run_refuses_outputs_that_are_inputs(capsys, clip, flags, needle):
    (clip / "p.toml").write_text("[params]\nk1 = 3\n")
    (clip / "link.json").symlink_to("detections.json")
    before = snapshot(clip)
    status, _, err = run_main(capsys, "run", clip, *[f.format(c=clip) for f in flags])
    assert status == 2
    one_line(err, needle)
    assert snapshot(clip) == before and (clip / "link.json").is_symlink()


def test_json_dash_is_standard_output(capsys, clip):
    status, out, err = run_main(capsys, "run", clip, "--json", "-")
    assert status == 0 and err == []
    assert json.loads(out)["format"] == "collabviz.result"


def test_rrd_dash_is_standard_output(capsysbinary, clip, tmp_path):
    status = main(["run", str(clip), "--rrd", "-"])
    out, err = capsysbinary.readouterr()
    assert status == 0 and err == b"" and out[:4] == b"RRF2"
    (tmp_path / "x.rrd").write_bytes(out)
    from rerun.chunk import RrdReader
    assert "/scene/video" in RrdReader(str(tmp_path / "x.rrd")).store().summary()


def test_writing_through_a_symlink_writes_its_target_and_keeps_mode(capsys, clip, tmp_path):
    target = tmp_path / "result.json"
    target.write_text("old")
    os.chmod(target, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(target)
    status, _, _ = run_main(capsys, "run", clip, "--json", link, "--quiet")
    assert status == 0 and link.is_symlink() and os.readlink(link) == str(target)
    assert json.loads(target.read_text())["format"] == "collabviz.result"
    assert target.stat().st_mode & 0o777 == 0o640
    assert leftovers(tmp_path) == []


def test_a_new_output_gets_the_umask_mode(capsys, clip, tmp_path):
    old = os.umask(0o027)
    try:
        status, _, _ = run_main(capsys, "run", clip, "--json", tmp_path / "new.json", "--quiet")
    finally:
        os.umask(old)
    assert status == 0 and (tmp_path / "new.json").stat().st_mode & 0o777 == 0o640


def test_lm_build_refuses_to_overwrite_its_corpus(capsys, tmp_path):
    corpus = tmp_path / "x.txt"
    corpus.write_text("Cut the tomato with a knife.\n")
    before = snapshot(corpus)
    status, _, err = run_main(capsys, "lm", "build", "--corpus", corpus, "--out", corpus)
    assert status == 2
    one_line(err, corpus, "the corpus")
    assert snapshot(corpus) == before


def test_detect_refuses_to_overwrite_its_input(capsys, tmp_path):
    image = tmp_path / "v.jpg"
    image.write_bytes(b"\xff\xd8\xff\xe0 not much of a jpeg")
    before = snapshot(image)
    status, _, err = run_main(capsys, "detect", image, "--out", image, "--objects", tmp_path / "m.onnx")
    assert status == 2
    one_line(err, image, "the input")
    assert snapshot(image) == before


def test_eval_out_refuses_to_overwrite_a_clip_file(capsys, tmp_path):
    d = tmp_path / "clips" / "x"
    shutil.copytree(CLIP_C, d)
    (tmp_path / "clips" / "eval.json").symlink_to(d / "detections.json")
    before = snapshot(d)
    status, _, err = run_main(capsys, "eval", tmp_path / "clips", "--out", tmp_path / "clips")
    assert status == 2
    one_line(err, "eval.json", "the detections")
    assert snapshot(d) == before


# --- 5: lm build on broken corpora ---------------------------------------------

@pytest.mark.parametrize("case, needle", [("truncated gzip", "truncated or corrupt gzip"),
                                          ("empty", "no trigrams found"), ("binary", "no trigrams found")])
def test_lm_build_refuses_a_corpus_without_evidence(capsys, tmp_path, case, needle):
    pytest.importorskip("lemminflect")
    corpus = tmp_path / "corpus.txt"
    if case == "truncated gzip":
        corpus.write_bytes(gzip.compress(b"Stir the pot with a spoon.\n" * 200)[:40])
    elif case == "binary":
        corpus.write_bytes(bytes(range(256)) * 20)
    else:
        corpus.write_bytes(b"")
    out = tmp_path / "table.json"
    status, _, err = run_main(capsys, "lm", "build", "--corpus", corpus, "--out", out)
    assert status == 2
    one_line(err, corpus, needle)
    assert not out.exists() and leftovers(tmp_path) == []


# --- 5, 7: full disk, SIGTERM, error messages name the user's path -------------

def small_files():
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, like a full disk
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


@pytest.mark.parametrize("flag", ["--rrd", "--json"])
def test_a_full_disk_is_one_line_naming_the_output(clip, tmp_path, flag):
    out = tmp_path / "out" / "result.out"
    out.parent.mkdir()
    start = time.perf_counter()
    r = cli("run", clip, "--quiet", flag, out, preexec_fn=small_files)
    assert r.returncode == 2 and time.perf_counter() - start < 60
    line = one_line(r.stderr.splitlines(), out, "File too large")
    assert ".tmp" not in line
    assert not out.exists() and leftovers(out.parent) == []


def test_sigterm_during_a_write_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("previous")
    code = f"""
import os, signal, sys
sys.path.insert(0, {str(ROOT)!r})
from pipeline.atomic import atomic_path
with atomic_path({str(target)!r}) as tmp:
    tmp.write_text("half")
    print(tmp, flush=True)
    os.kill(os.getpid(), signal.SIGTERM)
    import time; time.sleep(5)
print("not reached")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == -signal.SIGTERM and "not reached" not in r.stdout
    assert Path(r.stdout.strip()).name.endswith(".tmp")   # it existed while writing
    assert leftovers(tmp_path) == [] and target.read_text() == "previous"


def test_an_exception_during_a_write_leaves_the_old_file(tmp_path):
    from pipeline.atomic import atomic_path
    target = tmp_path / "out.json"
    target.write_text("previous")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise KeyboardInterrupt
    assert leftovers(tmp_path) == [] and target.read_text() == "previous"


def test_write_errors_name_the_users_path(tmp_path):
    from pipeline.atomic import write_text_atomic
    folder = tmp_path / "a-folder"
    folder.mkdir()
    with pytest.raises(IsADirectoryError) as info:
        write_text_atomic(folder, "x")
    assert info.value.filename == str(folder) and leftovers(tmp_path) == []


# --- 6: silently accepted before ------------------------------------------------

def test_a_truncated_video_warns_how_many_frames_were_read(tmp_path):
    video = tmp_path / "street.mp4"
    video.write_bytes(shared("videos", "street-people.mp4").read_bytes()[:100_000])
    r = cli("detect", video, "--objects", shared("models", "yolox_nano.onnx"), "--quiet")
    assert r.returncode == 0
    line = one_line(r.stderr.splitlines(), video, "decoded only", "of the 205 frames")
    read = int(re.search(r"only (\d+) of", line).group(1))
    assert 0 < read < 205
    cache = next((tmp_path / ".collabviz-cache").glob("street-*.json"))
    assert json.loads(cache.read_text())["clip"]["num_frames"] == read


def test_a_whole_video_does_not_warn(tmp_path):
    import cv2
    import numpy as np
    video = tmp_path / "short.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (160, 96))
    for i in range(12):
        writer.write(np.full((96, 160, 3), 20 * i, np.uint8))
    writer.release()
    r = cli("detect", video, "--objects", shared("models", "yolox_nano.onnx"), "--quiet")
    assert r.returncode == 0 and r.stderr == ""
    cache = next((tmp_path / ".collabviz-cache").glob("short-*.json"))
    assert json.loads(cache.read_text())["clip"]["num_frames"] == 12


@pytest.mark.parametrize("flag, data, needle", [
    ("--classes", "\ufeffcup\n".encode("utf-16"), "class names: encoded as UTF-16"),
    ("--classes", b"caf\xe9\n", "class names: not UTF-8"),
    ("--class-map", b'[classes]\ncup = "caf\xe9"\n', "class map: not UTF-8"),
    ("--class-map", b"classes = 5\n", "expected a [classes] table"),
])
def test_class_files_that_do_not_decode_are_one_line(capsys, tmp_path, flag, data, needle):
    import cv2
    import numpy as np
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.zeros((32, 32, 3), np.uint8))
    names = tmp_path / "names.txt"
    names.write_bytes(data)
    status, _, err = run_main(capsys, "detect", image, "--objects", shared("models", "yolox_nano.onnx"),
                              flag, names, "--quiet")
    assert status == 2
    one_line(err, names, needle)


def test_clip_video_that_is_a_directory_or_not_a_video_warns(capsys, clip, tmp_path):
    (clip / "video.mp4").unlink()
    (clip / "video.mp4").mkdir()
    status, _, err = run_main(capsys, "run", clip, "--quiet", "--rrd", tmp_path / "a.rrd")
    assert status == 0
    one_line(err, "clip.video", "not a file")
    (clip / "video.mp4").rmdir()
    (clip / "video.mp4").write_text("not a video at all\n")
    status, _, err = run_main(capsys, "run", clip, "--quiet", "--rrd", tmp_path / "b.rrd")
    assert status == 0
    one_line(err, "clip.video", "not a video")


# --- 8: a closed pipe ends quietly ---------------------------------------------

@pytest.mark.parametrize("args", [["actions", "knife", "tomato"], ["params"]])
def test_a_closed_pipe_ends_quietly(args):
    p = subprocess.Popen([sys.executable, "-m", "collabviz", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, cwd=ROOT)
    p.stdout.close()  # as `| head -1` does once it has its line: every write now fails with EPIPE
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0 and err == b""


# --- 3, 4: the tuning panel -------------------------------------------------------

@pytest.mark.parametrize("flags, needle", [
    (["--host", "0.0.0.0"], "--allow-remote"),
    (["--host", "192.168.1.5"], "--allow-remote"),
    (["--port", "99999"], "--port 99999"),
    (["--port", "http"], "--port http"),
])
def test_tune_refuses_a_bad_address_before_starting_anything(flags, needle):
    start = time.perf_counter()
    r = cli("tune", "sample_clips/quickstart.json", "--no-browser", *flags, timeout=60)
    assert r.returncode == 2 and time.perf_counter() - start < 30
    one_line(r.stderr.splitlines(), needle)


def test_tune_refuses_a_busy_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = cli("tune", "sample_clips/quickstart.json", "--no-browser", "--port", port, timeout=60)
    assert r.returncode == 2
    one_line(r.stderr.splitlines(), f"--port {port}", "in use")


def test_a_remote_host_needs_the_flag_and_is_warned_about(capsys):
    from collabviz.errors import UserError
    from collabviz.tune import checked_address, is_loopback
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("example.org")
    with pytest.raises(UserError, match="--allow-remote"):
        checked_address("0.0.0.0", "8080", allow_remote=False)
    assert capsys.readouterr().err == ""
    with pytest.raises(UserError, match="--port"):
        checked_address("127.0.0.1", "0", allow_remote=False)


def test_the_warning_for_a_remote_host_is_loud(capsys, monkeypatch):
    from collabviz import tune
    monkeypatch.setattr(tune, "port_free", lambda host, port: True)  # no socket is opened on 0.0.0.0
    assert tune.checked_address("0.0.0.0", "8080", allow_remote=True) == ("0.0.0.0", 8080)
    line = one_line(capsys.readouterr().err.strip().splitlines(), "SERVING ON 0.0.0.0", "secret", "viewer")
    assert line.startswith("collabviz: warning:")


def children(pid: int) -> list[int]:
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        out += [int(k) for k in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")  # a zombie is dead, only not yet reaped by init


def listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_sigkill_of_tune_takes_the_viewer_with_it():
    from collabviz.viewer import free_port
    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "collabviz", "tune", "sample_clips/quickstart.json",
                          "--no-browser", "--port", str(port)], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True, cwd=ROOT)
    try:
        deadline = time.monotonic() + 90
        line = ""
        while not line.startswith("collabviz: open") and time.monotonic() < deadline:
            line = p.stdout.readline()
            assert line or p.poll() is None, "tune exited early"
        assert re.fullmatch(rf"collabviz: open http://127\.0\.0\.1:{port}/\?token=[\w-]{{32}}\n", line), line
        viewer = children(p.pid)
        argv = Path(f"/proc/{viewer[0]}/cmdline").read_bytes().split(b"\0")
        grpc, web = (int(argv[argv.index(flag) + 1]) for flag in (b"--port", b"--web-viewer-port"))
        assert viewer and all(alive(v) for v in viewer) and listening(web) and listening(grpc)
    except BaseException:
        p.kill()
        raise
    p.kill()  # SIGKILL: no handler, no finally, no atexit in tune runs
    p.wait(timeout=30)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and (any(alive(v) for v in viewer) or listening(web) or listening(grpc)):
        time.sleep(0.1)
    assert not any(alive(v) for v in viewer), "the rerun viewer outlived collabviz tune"
    assert not listening(web) and not listening(grpc) and not listening(port)


# --- import: everything stays in --out, whole, loadable (issue 24) ---------------------------

def se_label(category, annotation, x1=10, y1=10, x2=50, y2=50):
    return {"box2d": {"x1": x1, "y1": y1, "x2": x2, "y2": y2}, "category": category, "gt_annotation": annotation}


def se_frames(video, n=3, **box):
    return [{"name": f"{video}/{i:04d}.jpg", "labels": [se_label("hand", "object hand"),
                                                         se_label("cup", "object 0", 60, 10, 90, 40)]}
            for i in range(1, n + 1)]


def se_inputs(tmp_path, videos: dict, phases: dict | None = None, csv_text: str | None = None):
    annots, csv = tmp_path / "annots.json", tmp_path / "phases.csv"
    annots.write_text(json.dumps(videos))
    rows = [f"{v},1,{(phases or {}).get(v, '1-1,2-2,3-3')}" for v in videos]
    csv.write_text(csv_text if csv_text is not None else "video_id,action_id,approach,action,leave\n" + "\n".join(rows) + "\n")
    return annots, csv


def import_se(annots, csv, out):
    return cli("import", "something-else", annots, csv, "--out", out)


def tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("video", ["../../escaped", "/tmp/collabviz-abs-escape", ".", "..", "a/b",
                                   "x\ty", "-rf", "a" * 300, "ünïcode <b>", "CON", "~"])
def test_an_import_never_writes_outside_out(tmp_path, video):
    work = tmp_path / "work"
    work.mkdir()
    annots, csv = se_inputs(work, {video: se_frames(video)})
    out = work / "deep" / "out"
    r = import_se(annots, csv, out)
    assert r.returncode == 0, r.stderr
    outside = [p for p in tree(tmp_path) if not p.startswith("work/deep/out/") and p not in
               ("work", "work/annots.json", "work/phases.csv", "work/deep", "work/deep/out")]
    assert outside == [] and not Path("/tmp/collabviz-abs-escape").exists()
    (folder,) = [p for p in out.iterdir()]
    assert folder.parent == out and folder.name not in (".", "..") and len(folder.name) <= 96
    det = json.loads((folder / "detections.json").read_text())
    assert det["clip"]["name"] == video                     # the id itself is kept, in the file


def test_ids_that_name_one_path_get_two_folders(tmp_path):
    annots, csv = se_inputs(tmp_path, {"a": se_frames("a"), "./a": se_frames("./a")})
    out = tmp_path / "out"
    assert import_se(annots, csv, out).returncode == 0
    names = sorted(p.name for p in out.iterdir())
    assert len(names) == 2 and "a" in names
    assert {json.loads((out / n / "detections.json").read_text())["clip"]["name"] for n in names} == {"a", "./a"}


def test_an_import_replaces_its_own_folder_whole_and_refuses_a_strangers(tmp_path):
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v")})
    out = tmp_path / "out"
    assert import_se(annots, csv, out).returncode == 0
    (out / "v" / "truth.json").write_text("{}")          # a user's file, beside the boxes
    r = import_se(annots, csv, out)
    one_line(r.stderr.splitlines(), "v/ holds files import did not write (truth.json)")
    assert r.returncode == 2 and (out / "v" / "truth.json").read_text() == "{}"
    (out / "v" / "truth.json").unlink()
    (out / "v" / "contact.json").write_text("stale")     # one of its own files, changed: replaced
    assert import_se(annots, csv, out).returncode == 0
    assert sorted(p.name for p in (out / "v").iterdir()) == [".collabviz-import", "contact.json", "detections.json"]
    assert (out / "v" / "contact.json").read_text() != "stale"
    (out / "w").mkdir()
    (out / "w" / "mine.txt").write_text("a user's file")
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v"), "w": se_frames("w")})
    before = snapshot(out / "v" / "detections.json")
    r = import_se(annots, csv, out)
    one_line(r.stderr.splitlines(), "w/ exists and was not written by collabviz import")
    assert r.returncode == 2 and (out / "w" / "mine.txt").read_text() == "a user's file"
    assert snapshot(out / "v" / "detections.json") == before and leftovers(out) == []


def test_a_huge_phase_span_costs_nothing(tmp_path):
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v")}, {"v": "-,3-999999999,-"})
    out = tmp_path / "out"
    r = import_se(annots, csv, out)
    assert r.returncode == 0, r.stderr
    assert sum(p.stat().st_size for p in out.rglob("*")) < 10_000
    assert json.loads((out / "v" / "detections.json").read_text())["clip"]["num_frames"] == 3


@pytest.mark.parametrize("frames, needle", [
    ([{"name": "v/0000.jpg", "labels": []}], "frame numbers run from 1"),
    ([{"name": "v/99999999999.jpg", "labels": []}], "frames 1 to"),
    ([{"name": "v/0001.jpg", "labels": [se_label("cup", "object 0", 0, 0, 1e300, 5)]}], "box2d"),
    ([{"name": "v/0001.jpg", "labels": [se_label("cup\nx", "object 0")]}], "category"),
    ([{"name": "v/0001.jpg", "labels": [se_label("cup\x00", "object 0")]}], "category"),
    ("not a list", "expected a list of frames"),
])
def test_hostile_annotations_are_one_line_and_write_nothing(tmp_path, frames, needle):
    annots, csv = se_inputs(tmp_path, {"v": frames})
    out = tmp_path / "out"
    r = import_se(annots, csv, out)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "internal error" not in r.stderr
    one_line(r.stderr.splitlines(), str(annots), needle)
    assert not out.exists()


@pytest.mark.parametrize("which, data, needle", [
    ("annots", '{"v": [{"name": "v/0001.jpg", "labels": [], "x": "caf\xe9"}]}'.encode("latin-1"), "not UTF-8"),
    ("annots", b"[" * 200_000 + b"]" * 200_000, "nested too deeply"),
    ("annots", b"\x89PNG\r\n\x1a\n\x00\x00", "not UTF-8"),
    ("csv", b"\x00\x01\x02video_id\x00", "CSV"),
    ("csv", b"video_id,approach,action,leave\n\xff\xfe", "not UTF-8"),
    ("csv", b"video_id,approach,action,leave\nv,-,1-2,-\nv,-,1-2,-\n", "listed twice"),
], ids=["latin-1", "deep", "binary", "nul-csv", "binary-csv", "twice"])
def test_unreadable_import_files_are_one_line(tmp_path, which, data, needle):
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v")})
    (annots if which == "annots" else csv).write_bytes(data)
    r = import_se(annots, csv, tmp_path / "out")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    one_line(r.stderr.splitlines(), needle)
    assert not (tmp_path / "out").exists()

# --- issue 24/23: batch's output folder, its keys and its inputs ------------------------

def batch_main(capsys, *args):
    status = main(["batch", *map(str, args), "--quiet"])
    out, err = capsys.readouterr()
    return status, err.strip().splitlines()


def clip_copy(tmp_path, name="c-hold-pot-for-stir"):
    clip = tmp_path / "clips" / name
    shutil.copytree(CLIP_C, clip)
    return clip


def statuses(out):
    return {i["name"]: i["status"] for i in json.loads((out / "summary.json").read_text())["inputs"]}


def test_batch_redoes_a_damaged_result_and_retires_a_failed_ones(capsys, tmp_path):
    clip, out = clip_copy(tmp_path), tmp_path / "out"
    assert batch_main(capsys, clip, "--out", out)[0] == 0
    result = out / clip.name / "result.json"
    good = result.read_bytes()
    result.write_bytes(good[: len(good) // 2])                         # cut: redone, not an internal error
    assert batch_main(capsys, clip, "--out", out)[0] == 0
    assert statuses(out) == {clip.name: "ok"} and result.read_bytes() == good
    (out / clip.name / "batch.json").write_text('{"format": "collabviz.batch.input", "key": ')  # cut too
    assert batch_main(capsys, clip, "--out", out)[0] == 0 and statuses(out) == {clip.name: "ok"}
    doc = json.loads((clip / "detections.json").read_text())
    doc["frames"][3]["hands"][0]["box"] = [10, 10, "wide"]
    (clip / "detections.json").write_text(json.dumps(doc))            # now it fails: no stale result left
    status, err = batch_main(capsys, clip, "--out", out)
    assert status == 1 and "frame 3" in err[0]
    assert not result.exists() and json.loads((out / clip.name / "batch.json").read_text())["status"] == "failed"


def test_batch_key_covers_the_video_the_detections_name(capsys, tmp_path):
    clip, out = clip_copy(tmp_path), tmp_path / "out"
    shutil.move(clip / "video.mp4", tmp_path / "video.mp4")            # named from elsewhere
    doc = json.loads((clip / "detections.json").read_text())
    doc["clip"]["video"] = "../../video.mp4"
    (clip / "detections.json").write_text(json.dumps(doc))
    assert batch_main(capsys, clip, "--out", out, "--rrd")[0] == 0
    assert batch_main(capsys, clip, "--out", out, "--rrd")[0] == 0 and statuses(out) == {clip.name: "skipped"}
    shutil.copy(ROOT / "sample_clips" / "a-stir-and-cut" / "video.mp4", tmp_path / "video.mp4")
    assert batch_main(capsys, clip, "--out", out, "--rrd")[0] == 0 and statuses(out) == {clip.name: "ok"}


@pytest.mark.parametrize("foreign", ["summary.md", "failures.json", "c-hold-pot-for-stir/result.json"])
def test_batch_out_refuses_files_it_did_not_write(capsys, tmp_path, foreign):
    out = tmp_path / "out"
    (out / foreign).parent.mkdir(parents=True, exist_ok=True)
    (out / foreign).write_text("mine")
    status, err = batch_main(capsys, CLIP_C, "--out", out)
    assert status == 2 and one_line(err, out, "not a collabviz batch folder")
    assert (out / foreign).read_text() == "mine" and not (out / ".collabviz-batch").exists()
    if "/" in foreign:   # inside a folder a batch did make, an input folder it did not make
        shutil.rmtree(out)
        out.mkdir()
        (out / ".collabviz-batch").write_text("{}")
        (out / foreign).parent.mkdir()
        (out / foreign).write_text("mine")
        status, err = batch_main(capsys, CLIP_C, "--out", out)
        assert status == 2 and one_line(err, "not written by collabviz batch")
        assert (out / foreign).read_text() == "mine"


def test_batch_out_may_hold_other_files(capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert batch_main(capsys, CLIP_C, "--out", out)[0] == 0
    assert (out / ".collabviz-batch").is_file() and (out / "notes.txt").read_text() == "mine"


def test_batch_inputs_named_like_its_outputs_get_their_own_folders(capsys, tmp_path):
    names = ["sentences.parquet.json", "summary.json", "failures.json"]
    for name in names:
        shutil.copy(QUICKSTART, tmp_path / name)
    out = tmp_path / "out"
    assert batch_main(capsys, *(tmp_path / n for n in names), "--out", out)[0] == 0
    assert set(statuses(out)) == {"sentences.parquet-2", "summary-2", "failures-2"}
    assert (out / "sentences.parquet").is_file() and (out / "summary-2" / "result.json").is_file()
    assert batch_main(capsys, *(tmp_path / n for n in names), "--out", out)[0] == 0      # not broken for good
    assert set(statuses(out).values()) == {"skipped"}


def test_batch_never_writes_through_a_symlinked_folder_into_an_input(capsys, tmp_path):
    clip, out = clip_copy(tmp_path), tmp_path / "out"
    out.mkdir()
    (out / clip.name).symlink_to(clip)
    before = snapshot(clip)
    status, err = batch_main(capsys, clip, "--out", out)
    assert status == 2 and one_line(err, clip, "would write into this input")
    assert snapshot(clip) == before


def test_batch_records_a_truncated_video_as_partial(capsys, tmp_path):
    video = tmp_path / "trunc.mp4"
    video.write_bytes(shared("videos", "street-people.mp4").read_bytes()[:100_000])
    out = tmp_path / "out"
    status, err = batch_main(capsys, video, "--out", out, "--objects", shared("models", "yolox_nano.onnx"))
    assert status == 3, err                                                # documented: partial
    line = one_line(err, video, "warning", "decoded only", "of the 205 frames")
    read = int(re.search(r"only (\d+) of", line).group(1))
    (failure,) = json.loads((out / "failures.json").read_text())["failures"]
    assert failure["partial"] and (failure["frames"], failure["listed_frames"]) == (read, 205)
    assert f"partial: {read} of 205 frames" in (out / "summary.md").read_text()
    assert (out / "trunc" / "result.json").is_file()                      # the part there is, kept
    assert batch_main(capsys, video, "--out", out)[0] == 3                 # skipped: still partial


def test_batch_refuses_pipes_devices_and_binary_lists(capsys, tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    listing = tmp_path / "list.txt"
    listing.write_text(f"{fifo}\n")
    for args in ([fifo], ["/dev/zero"], [f"@{fifo}"], ["@/dev/zero"], [f"@{listing}"]):
        status, err = batch_main(capsys, *args, "--out", tmp_path / "out")
        assert status == 2 and one_line(err, "not a regular file or folder")
    for data in (b"a.mp4\0b.mp4\n", b"\xff\xfe\x00binary", b"caf\xe9.mp4\n"):
        listing.write_bytes(data)
        status, err = batch_main(capsys, f"@{listing}", "--out", tmp_path / "out")
        assert status == 2 and one_line(err, listing, "line 1")
    assert not (tmp_path / "out").exists()


def test_batch_workers_keep_numpy_warnings_off_stderr(capsys, monkeypatch):
    import warnings

    import numpy as np
    import pipeline
    from pipeline import Params
    from pipeline.perception.detect import DetectSettings
    from collabviz.batch import work

    real = pipeline.run

    def noisy(*args, **kw):
        np.array([0.0]) / np.array([0.0])                                   # invalid value
        warnings.warn("Mean of empty slice", RuntimeWarning)
        return real(*args, **kw)
    monkeypatch.setattr(pipeline, "run", noisy)
    worker = work.Worker(work.WorkerConfig(DetectSettings(), Params()))
    with warnings.catch_warnings(record=True) as shown:   # what would reach stderr (pytest catches them)
        warnings.simplefilter("always")
        outcome = worker.process(work.Task(0, str(CLIP_C), "c", None))
    assert outcome.status == "ok" and [str(w.message) for w in shown] == [] and capsys.readouterr().err == ""


def test_batch_and_run_classify_a_bad_file_alike(capsys, tmp_path):
    """errors.classify decides for both: a user error in `run` is no internal error in `batch`."""
    from collabviz.batch.work import one_line as batch_line
    from collabviz.errors import classify
    from collabviz.truth import TruthError
    from pipeline.inputfile import InputFileError
    for exc in (TruthError("t.json: bad"), InputFileError("d.json", "not UTF-8"), PermissionError(13, "no", "d.json")):
        lines, status = classify(exc)
        assert status == 2 and "internal error" not in batch_line(exc, "d.json")
    clip = clip_copy(tmp_path)
    (clip / "detections.json").write_bytes(b"\xff\xfe not json")
    status, _, err = run_main(capsys, "run", clip / "detections.json")
    assert status == 2
    assert main(["batch", str(clip), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    (failure,) = json.loads((tmp_path / "out" / "failures.json").read_text())["failures"]
    assert failure["error"] == err[0].removeprefix("collabviz: ")

# --- issue 24, item 9: inputs that hang, spin or crash the detector -----------

YOLOX = ("models", "yolox_nano.onnx")
IMAGE = ("images", "COCO_val2017_000000002431.jpg")


@pytest.fixture
def private_caches(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("COLLABVIZ_CACHE", "auto")  # restored at teardown, whatever --cache set


@pytest.mark.parametrize("command", ["detect", "run", "tune"])
@pytest.mark.parametrize("kind", ["fifo.mp4", "fifo.json", "/dev/zero"])
def test_a_fifo_or_device_is_refused_not_waited_on(tmp_path, command, kind):
    path = Path(kind) if kind.startswith("/") else tmp_path / kind
    if not kind.startswith("/"):
        os.mkfifo(path)
    flags = {"detect": ["--objects", shared(*YOLOX)], "run": ["--quiet"], "tune": ["--no-browser"]}[command]
    r = cli(command, path, *flags, timeout=60, env={**os.environ, "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert r.returncode == 2
    one_line(r.stderr.strip().splitlines(), path, "not a regular file")


def test_an_image_folder_skips_a_fifo_named_like_an_image(tmp_path):
    folder = tmp_path / "frames"
    shared_copy(folder, *IMAGE)
    os.mkfifo(folder / "z.jpg")
    r = cli("detect", folder, "--quiet", "--objects", shared(*YOLOX), timeout=60,
            env={**os.environ, "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_a_1x30000_image_is_detected(tmp_path, capsys, private_caches):
    import cv2
    import numpy as np
    for shape in ((1, 30000, 3), (30000, 1, 3)):
        image = tmp_path / f"strip-{shape[0]}.png"
        cv2.imwrite(str(image), np.full(shape, 128, np.uint8))
        status, _, err = run_main(capsys, "detect", image, "--quiet", "--objects", shared(*YOLOX),
                                  "--poses", shared("models", "movenet-multipose.onnx"))
        assert status == 0 and err == [], err


def test_a_float_input_pose_model_runs(tmp_path, capsys, private_caches):
    """A MoveNet conversion whose input is float (0-255) instead of int32."""
    import numpy as np
    from test_perception import constant_model
    out = np.zeros((1, 6, 56))
    out[0, 0, 51:55] = [0.1, 0.1, 0.9, 0.5]                 # a person box, normalised
    out[0, 0, 55] = 0.9
    model = constant_model(tmp_path / "movenet-float.onnx", out, input_shape=(1, 256, 256, 3))
    image = shared_copy(tmp_path / "in", *IMAGE)
    status, _, err = run_main(capsys, "detect", image, "--quiet", "--poses", model, "--out", tmp_path / "o.json")
    assert status == 0 and err == [], err
    assert any(fr["persons"] for fr in json.loads((tmp_path / "o.json").read_text())["frames"])


def test_a_model_with_an_unusable_input_type_is_one_line(tmp_path, capsys, private_caches):
    """A MoveNet-layout model whose image input is boolean: refused when loaded, in one line."""
    import numpy as np
    from test_perception import constant_model
    path = constant_model(tmp_path / "bool.onnx", np.zeros((1, 6, 56)), input_shape=(1, 256, 256, 3),
                          input_type="BOOL")
    image = shared_copy(tmp_path / "in", *IMAGE)
    status, _, err = run_main(capsys, "detect", image, "--quiet", "--poses", path)
    assert status == 2
    one_line(err, path, "tensor(bool)")


def test_no_numpy_warning_reaches_stderr(tmp_path):
    """A YOLOX-layout model whose size logits overflow ``exp``: boxes clipped, stderr silent."""
    import numpy as np
    from test_perception import constant_model
    out = np.zeros((1, 3549, 85))
    out[..., 2:4], out[..., 4], out[..., 5 + 41] = 1000.0, 1.0, 1.0   # huge cups everywhere
    model = constant_model(tmp_path / "yolox-huge.onnx", out, input_shape=(1, 3, 416, 416))
    image = shared_copy(tmp_path / "in", *IMAGE)
    r = cli("detect", image, "--quiet", "--objects", model, "--out", tmp_path / "o.json",
            env={**os.environ, "XDG_CACHE_HOME": str(tmp_path / "xdg"), "PYTHONWARNINGS": "default"})
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_a_long_input_name_works_and_a_long_output_name_is_refused_before_detecting(tmp_path, capsys,
                                                                                      private_caches):
    image = shared_copy(tmp_path / "in", *IMAGE).rename(tmp_path / "in" / ("x" * 226 + ".jpg"))  # 230 characters
    status, _, err = run_main(capsys, "detect", image, "--quiet", "--objects", shared(*YOLOX),
                              "--out", tmp_path / ("y" * 230 + ".json"))
    assert status == 0 and err == [], err
    shutil.rmtree(tmp_path / "in" / ".collabviz-cache")
    too_long = tmp_path / ("z" * 245 + ".json")
    status, _, err = run_main(capsys, "detect", image, "--quiet", "--objects", shared(*YOLOX), "--out", too_long)
    assert status == 2
    one_line(err, too_long.name, "too long")
    assert not (tmp_path / "in" / ".collabviz-cache").exists()          # refused before the work


# --- sweep: the size of a sweep is checked before it is built (issue 24, item 9) ----------------

@pytest.mark.parametrize("args, needle", [
    (("--param", "tool_object_threshold", "--range", "0:0.1:1000000000"), "1000000000 values (at most 20000)"),
    (("--param", "tool_object_threshold", "--values", ",".join(["0.01"] * 20001)), "20001 values"),
    (("--param", "tool_object_threshold", "--range", "0:0.5:141", "--param", "hand_object_threshold",
      "--range", "0:0.5:141"), "19881 points over 12 clips"),
])
def test_a_sweep_too_large_is_refused_before_it_is_built(args, needle):
    r = cli("sweep", "sample_clips", *args,
            preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (1536 << 20,) * 2))
    assert r.returncode == 2, r.stderr
    one_line(r.stderr.splitlines(), needle)


def test_a_forged_marker_never_deletes_a_users_file(tmp_path):
    """A marker travels with a copied folder: it is trusted only for the names an importer writes."""
    from collabviz.importers.output import MARKER, checks, write_clip
    clip = tmp_path / "clip"
    clip.mkdir()
    for name in ("video.mp4", "truth.json", "notes.txt"):
        (clip / name).write_text(name)
    (clip / MARKER).write_text(json.dumps({"importer": "x", "files": ["video.mp4", "truth.json", "notes.txt",
                                                                      "../escaped"]}))
    det = json.loads((CLIP_C / "detections.json").read_text())
    write_clip(clip, {"detections.json": json.dumps(det)}, checks(), "import test")
    assert sorted(p.name for p in clip.iterdir()) == [MARKER, "detections.json", "notes.txt", "truth.json",
                                                        "video.mp4"]
    (clip / MARKER).write_text("not json")        # unreadable: no import wrote here, so --force is needed
    from collabviz.errors import UserError
    with pytest.raises(UserError, match="--force"):
        write_clip(clip, {"detections.json": json.dumps(det)}, checks(), "import test")


def test_an_import_is_all_clips_or_none(tmp_path):
    annots, csv = se_inputs(tmp_path, {"v1": se_frames("v1"), "v2": se_frames("v2")})
    out = tmp_path / "out"
    out.mkdir()
    (out / "v2").symlink_to(tmp_path / "nowhere")   # a dangling symlink where v2 would go
    r = import_se(annots, csv, out)
    assert r.returncode == 2
    one_line(r.stderr.splitlines(), "v2 exists and is not a folder import wrote")
    assert sorted(p.name for p in out.iterdir()) == ["v2"] and not (tmp_path / "nowhere").exists()


# --- found by the second hostile pass -------------------------------------------------------

@pytest.mark.parametrize("args", [
    ("import", "something-else", "{fifo}", "{csv}", "--out", "{out}"),
    ("import", "something-else", "{annots}", "{fifo}", "--out", "{out}"),
    ("import", "openpose", "{kp}", "--objects", "{mot}", "--label", "cup", "--out", "{out}", "--size", "640x360",
     "--fps", "30"),
    ("import", "openpose", "{kp_ok}", "--objects", "{fifo}", "--label", "cup", "--out", "{out}", "--size",
     "640x360", "--fps", "30"),
    ("import", "epic-hoa", "{fifo}", "--out", "{out}", "--size", "640x360", "--labels", "cup"),
    ("import", "epic-hoa", "/dev/zero", "--out", "{out}", "--size", "640x360", "--labels", "cup"),
], ids=["annots", "phases", "openpose-frame", "openpose-objects", "epic", "epic-dev-zero"])
def test_importers_refuse_pipes_and_devices(tmp_path, args):
    fifo = tmp_path / "in.json"
    os.mkfifo(fifo)
    kp = tmp_path / "kp"
    kp.mkdir()
    os.mkfifo(kp / "clip_000000000000_keypoints.json")
    kp_ok = tmp_path / "kp_ok"
    kp_ok.mkdir()
    (kp_ok / "clip_000000000000_keypoints.json").write_text('{"version": 1.3, "people": []}')
    mot = tmp_path / "det.txt"
    mot.write_text("1,-1,655.0,440.0,120.5,48.25,0.83,-1,-1,-1\n")
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v")})
    values = {"fifo": fifo, "csv": csv, "annots": annots, "kp": kp, "kp_ok": kp_ok, "mot": mot,
              "out": tmp_path / "out"}
    r = cli(*[a.format(**values) for a in args], timeout=60)
    assert r.returncode == 2, r.stderr
    one_line(r.stderr.splitlines(), "not a regular file")
    assert not (tmp_path / "out").exists()


def test_a_phase_span_of_thousands_of_digits_is_one_line(tmp_path):
    annots, csv = se_inputs(tmp_path, {"v": se_frames("v")}, {"v": f"-,1-{'9' * 5000},-"})
    r = import_se(annots, csv, tmp_path / "out")
    assert r.returncode == 2
    one_line(r.stderr.splitlines(), "expected 'first-last'")


@pytest.mark.parametrize("spec", ["0:inf:5", "0:nan:5", "-1e308:1e308:5", "0:1e308:3"])
def test_a_sweep_range_of_huge_or_infinite_ends_is_one_line_and_no_warning(spec):
    r = cli("sweep", "sample_clips/c-hold-pot-for-stir", "--param", "hand_object_threshold", f"--range={spec}")
    assert r.returncode == 2 and "Warning" not in r.stderr, r.stderr
    one_line(r.stderr.splitlines(), "--range for hand_object_threshold")


def test_fit_trials_are_bounded():
    r = cli("fit", "sample_clips", "--trials", "99999999999", "--out", "/tmp/never-written-fit")
    assert r.returncode == 2 and not Path("/tmp/never-written-fit").exists()
    one_line(r.stderr.splitlines(), "--trials 99999999999: expected 1 to 100000")
