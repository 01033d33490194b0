"""collabviz batch: real detectors on the real street video, two sample clips, a
truncated video and a broken detections file; the local pool and a real local
Ray instance (2 CPUs, no dashboard) must give the same table."""

import json
import os
import re
import signal
import shutil
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from collabviz.batch.aggregate import plan_library, plan_of
from collabviz.batch.command import expand_inputs, input_names
from collabviz.batch.work import one_line
from collabviz.cli import main

from conftest import ROOT, shared

CLIPS = ("a-stir-and-cut", "c-hold-pot-for-stir")
MAX_FRAMES = "30"


def cli(*args, env=None, timeout=240):
    return subprocess.run([sys.executable, "-m", "collabviz", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=timeout)


def detector_flags():
    return ["--objects", shared("models", "yolox_nano.onnx"), "--poses", shared("models", "movenet-multipose.onnx"),
            "--max-frames", MAX_FRAMES]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The street video (linked: its detection cache goes beside the link), two
    sample clips, a truncated copy of a clip's video, a detections file with a bad field."""
    d = tmp_path_factory.mktemp("inputs")
    shutil.copy(shared("videos", "street-people.mp4"), d / "street.mp4")
    video = (ROOT / "sample_clips" / "b-handover-plate" / "video.mp4").read_bytes()
    (d / "truncated.mp4").write_bytes(video[: len(video) // 3])
    doc = json.loads((ROOT / "sample_clips" / "quickstart.json").read_text())
    doc["frames"][3]["hands"][0]["box"] = [10, 10, "wide"]
    (d / "bad.json").write_text(json.dumps(doc))
    return [d / "street.mp4", *(ROOT / "sample_clips" / c for c in CLIPS), d / "truncated.mp4", d / "bad.json"]


@pytest.fixture(scope="module")
def local_run(inputs, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch") / "out"
    r = cli("batch", *inputs, "--out", out, "--workers", 2, "--rrd", *detector_flags())
    return out, r, read_rows(out) if r.returncode in (0, 1) else []


def read_rows(out):
    import pyarrow.parquet as pq
    return pq.read_table(out / "sentences.parquet").to_pylist()


def test_failures_are_recorded_and_the_batch_goes_on(local_run):
    out, r, _ = local_run
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "inputs" in r.stderr  # the progress line, no traceback
    failures = {f["name"]: f["error"] for f in json.loads((out / "failures.json").read_text())["failures"]}
    assert set(failures) == {"truncated", "bad"}
    assert "truncated.mp4" in failures["truncated"] and "cannot decode" in failures["truncated"]
    assert "bad.json" in failures["bad"] and "frame 3" in failures["bad"] and "box" in failures["bad"]
    assert all("\n" not in e for e in failures.values())
    from rerun.chunk import RrdReader
    for name in ("street", *CLIPS):
        assert (out / name / "result.json").is_file() and (out / name / "batch.json").is_file()
        assert "/scene/video" in RrdReader(str(out / name / "result.rrd")).store().summary()
    assert "/sentences/1/tree" in RrdReader(str(out / CLIPS[1] / "result.rrd")).store().summary()
    assert not (out / "truncated").exists() and not (out / "bad").exists()


def test_rows_match_collabviz_run_json_of_each_input(local_run, inputs, tmp_path):
    out, _, rows = local_run
    assert rows, "the sample clips have sentences"
    for path, name in zip(inputs[:3], ("street", *CLIPS)):
        flags = detector_flags() if path.suffix == ".mp4" else []
        # `collabviz run --json`, in this process (the street video's detections come from the cache)
        assert main(["run", str(path), "--json", str(tmp_path / f"{name}.json"), "--quiet", *map(str, flags)]) == 0
        expected = json.loads((tmp_path / f"{name}.json").read_text())
        assert json.loads((out / name / "result.json").read_text()) == expected
        mine = sorted((row for row in rows if row["name"] == name), key=lambda row: row["sentence"])
        assert len(mine) == len(expected["sentences"])
        det = json.loads(Path(expected["clip"]["source"]).read_text())
        fps = det["clip"]["fps"]
        for row, s in zip(mine, expected["sentences"]):
            assert row["input"] == str(path) and row["clip"] == expected["clip"]["name"] and row["fps"] == fps
            assert (row["kind"], row["tokens"], row["hands"]) == (s["kind"], s["tokens"], s["hands"])
            assert (row["start_frame"], row["end_frame"]) == (s["start"], s["end"])
            assert row["start_s"] == pytest.approx(s["start"] / fps) and row["end_s"] == pytest.approx(s["end"] / fps)
            assert row["commands"] == s["commands"] and row["log_prob"] == pytest.approx(s["log_prob"])
            probs = s["action_probs"]
            if probs:
                assert row["action"] == max(probs, key=probs.get) and row["action_prob"] == max(probs.values())
            assert row["target"] in s["tokens"] and (row["tool"] is None or row["tool"] in s["tokens"])
            assert row["params_hash"] == rows[0]["params_hash"] and row["preset"] == "paper"


def test_summary_has_the_plan_library(local_run):
    out, _, rows = local_run
    summary = json.loads((out / "summary.json").read_text())
    by_name = {i["name"]: i for i in summary["inputs"]}
    assert by_name["c-hold-pot-for-stir"]["status"] == "ok" and by_name["truncated"]["status"] == "failed"
    assert by_name["street"]["frames"] == int(MAX_FRAMES) and by_name["street"]["detected"]
    plans = {p["plan"]: p for p in summary["plans"]}
    assert plans["A pot Holding B spoon Stir pot"]["inputs"] == ["c-hold-pot-for-stir"]
    assert any(c["commands"][-1] == "Action Stir(spoon, pot)" for c in summary["command_sequences"])
    md = (out / "summary.md").read_text()
    assert "`A pot Holding B spoon Stir pot`" in md and "HoldFor(A, pot, B)" in md


def test_rerun_skips_finished_inputs_and_redoes_failed_ones(local_run, inputs):
    out, _, rows = local_run
    before = {n: (out / n / "result.json").stat().st_mtime_ns for n in ("street", CLIPS[0])}
    (out / CLIPS[1] / "result.rrd").unlink()                              # a missing recording is redone
    r = cli("batch", *inputs, "--out", out, "--workers", 2, "--rrd", *detector_flags())
    assert r.returncode == 1, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    status = {i["name"]: i["status"] for i in summary["inputs"]}
    assert status == {"street": "skipped", CLIPS[0]: "skipped", CLIPS[1]: "ok",
                      "truncated": "failed", "bad": "failed"}
    assert {n: (out / n / "result.json").stat().st_mtime_ns for n in before} == before
    assert (out / CLIPS[1] / "result.rrd").is_file()
    assert len(read_rows(out)) == summary["totals"]["sentences"] > 0     # skipped inputs still counted
    r = cli("batch", inputs[1], "--out", out, "--k1", 6)                  # other parameters: run again
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["inputs"][0]["status"] == "ok"
    assert json.loads((out / "failures.json").read_text())["failures"] == []


def test_ray_engine_gives_the_same_table(local_run, inputs, tmp_path):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'collabviz[ray]' (CI installs it)")
    out, _, rows = local_run
    r = cli("batch", *inputs, "--out", tmp_path / "ray", "--engine", "ray", "--workers", 2, "--rrd",
            *detector_flags())
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr

    def key(row):
        return row["name"], row["sentence"]
    assert sorted(read_rows(tmp_path / "ray"), key=key) == sorted(rows, key=key) and rows
    failures = json.loads((tmp_path / "ray" / "failures.json").read_text())["failures"]
    assert {f["name"] for f in failures} == {"truncated", "bad"}
    summary = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert summary["run"]["engine"] == "ray" and summary["run"]["workers"] == 2


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_sigterm_stops_the_workers_and_leaves_no_partial_file(tmp_path, engine):
    """Both engines: the same line and status 130 (ray.init installs a SIGTERM
    handler of its own, a C++ stack dump and exit 1)."""
    if engine == "ray":
        pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'collabviz[ray]' (CI installs it)")
    video = tmp_path / "street.mp4"
    shutil.copy(shared("videos", "street-people.mp4"), video)   # no cache yet: it must detect
    mark = uuid.uuid4().hex
    env = {**os.environ, "COLLABVIZ_TEST_MARK": mark}
    flags = detector_flags()[:-2]                                # every frame: long enough to interrupt
    err = open(tmp_path / "stderr", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "collabviz", "batch", str(video), "--out", str(tmp_path / "out"),
                             "--engine", engine, *map(str, flags)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=err)
    deadline = time.monotonic() + 120
    while not re.search(r"· [1-9][0-9]*/205 frames", (tmp_path / "stderr").read_text()):  # detecting
        assert time.monotonic() < deadline and proc.poll() is None, (tmp_path / "stderr").read_text()
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(60) == 130, (tmp_path / "stderr").read_text()
    lines = (tmp_path / "stderr").read_text().splitlines()
    assert lines[-1].startswith("collabviz: batch interrupted: 0 of 1 inputs finished"), lines
    assert not [line for line in lines if "Traceback" in line or "***" in line]   # no stack dump
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    assert not (tmp_path / "out" / "sentences.parquet").exists()
    assert not list(tmp_path.glob(".collabviz-cache/*.json"))  # detection did not finish: no cache entry
    deadline = time.monotonic() + 15   # the pool's resource tracker exits once the driver is gone
    while _processes_marked(mark) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes_marked(mark) == []


def _processes_marked(mark):
    found = []
    for env in Path("/proc").glob("[0-9]*/environ"):
        try:
            if f"COLLABVIZ_TEST_MARK={mark}".encode() in env.read_bytes():
                found.append((env.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:200])
        except OSError:
            pass
    return found


def test_persons_are_abstracted_in_order_of_appearance():
    plan, commands = plan_of(["LH_P2", "pot", "Holding", "RH_P1", "spoon", "Stir", "pot"],
                             ["Grasp(LH_P2, pot)", "Grasp(RH_P1, spoon)", "HoldFor(LH_P2, pot, RH_P1)",
                              "Action Stir(spoon, pot)"])
    assert plan == "A pot Holding B spoon Stir pot"
    assert commands == ("Grasp(A, pot)", "Grasp(B, spoon)", "HoldFor(A, pot, B)", "Action Stir(spoon, pot)")
    assert plan_of(["RH_P3", "plate", "Handover", "LH_P1", "plate"], [])[0] == "A plate Handover B plate"
    assert plan_of(["LH_P1", "knife", "Cut", "RH_P1", "meat"], [])[0] == "A knife Cut A meat"
    rows = [{"plan": "A plate Handover B plate", "plan_commands": ["x"], "kind": "handover", "name": n}
            for n in ("v2", "v1", "v2")] + [{"plan": "A spoon Stir pot", "plan_commands": [], "kind": "one_hand",
                                            "name": "v3"}]
    library = plan_library(rows)
    assert library["plans"][0] == {"plan": "A plate Handover B plate", "kind": "handover", "count": 3,
                                   "inputs": ["v2", "v1"]}
    assert library["command_sequences"] == [{"commands": ["x"], "count": 3, "inputs": ["v2", "v1"]}]


def test_input_lists_and_names(tmp_path):
    (tmp_path / "clips").mkdir()
    (tmp_path / "list.txt").write_text("# kitchen\nclips/a.mp4\n\n/abs/b.mp4\nclips/a.mp4\n")
    items = expand_inputs([f"@{tmp_path / 'list.txt'}", str(tmp_path / "other" / "a.mp4")])
    assert items == [str(tmp_path / "clips" / "a.mp4"), "/abs/b.mp4", str(tmp_path / "other" / "a.mp4")]
    assert input_names(items) == ["a", "b", "a-2"]
    assert input_names([str(tmp_path / "x" / "detections.json"), str(tmp_path / "clips")]) == ["x", "clips"]
    from collabviz.errors import UserError
    with pytest.raises(UserError, match="cannot read input list"):
        expand_inputs([f"@{tmp_path / 'missing.txt'}"])


def test_one_line_errors_name_the_file():
    from pipeline import DetectionsError
    line = one_line(DetectionsError(["x.json: frame 3: box: bad", "x.json: frame 4: box: bad"]), "x.json")
    assert line == "x.json: frame 3: box: bad (and 1 more problem)"
    assert one_line(RuntimeError("boom\ndetails"), "v.mp4") == "v.mp4: internal error: RuntimeError: boom"


def test_outputs_never_land_in_an_input(tmp_path, capsys):
    clip = tmp_path / "a-stir-and-cut"
    clip.mkdir()
    (clip / "detections.json").write_text((ROOT / "sample_clips" / "quickstart.json").read_text())
    for out in (tmp_path, clip, clip / "detections.json"):          # DIR/<name>/ would be the clip folder
        assert main(["batch", str(clip), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith(f"collabviz: {clip}") or "--out must be a folder" in line
                                 for line in err)
    assert sorted(p.name for p in clip.iterdir()) == ["detections.json"]


def test_an_address_without_a_cluster_is_one_line(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'collabviz[ray]' (CI installs it)")
    clip = str(ROOT / "sample_clips" / CLIPS[1])
    assert main(["batch", clip, "--out", str(tmp_path), "--engine", "ray", "--address", "127.0.0.1:1",
                 "--quiet"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "127.0.0.1:1" in line and "ray start --head" in line
    assert main(["batch", clip, "--out", str(tmp_path), "--address", "127.0.0.1:1"]) == 2   # local engine
    assert "--address is for --engine ray" in capsys.readouterr().err


def test_a_changed_pipeline_redoes_finished_inputs(monkeypatch):
    """The skip key holds the pipeline's source: results of older code are not kept."""
    from pipeline import Params
    from pipeline.perception.detect import DetectSettings

    from collabviz.batch import work
    worker = work.Worker(work.WorkerConfig(DetectSettings(), Params()))
    clip = ROOT / "sample_clips" / CLIPS[0]
    before = worker.key(clip)
    assert worker.key(clip) == before                       # the same code: the same key
    monkeypatch.setattr(work, "code_fingerprint", lambda: "other code")
    assert worker.key(clip) != before


# --- issue 24: a batch survives its workers, and its workers do not survive it -----------

def _pool_workers(parent: int) -> list[int]:
    """The pool worker processes of the batch process ``parent`` (not its resource tracker)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if ppid == parent and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
                found.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return found


def _wait_for(condition, what, seconds=60):
    deadline = time.monotonic() + seconds
    while True:
        value = condition()
        if value:
            return value
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(0.05)


def test_a_killed_worker_costs_only_its_input(tmp_path):
    """SIGKILL the worker holding the first input, then its replacement: that input is
    failed, naming the signal; the input never started runs in a third worker."""
    out = tmp_path / "out"
    clips = [ROOT / "sample_clips" / c for c in CLIPS]
    proc = subprocess.Popen([sys.executable, "-m", "collabviz", "batch", *map(str, clips), "--out", str(out),
                             "--workers", "1", "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        killed = set()
        for _ in range(2):   # the first try and the one retry
            (pid,) = _wait_for(lambda: [p for p in _pool_workers(proc.pid) if p not in killed], "a worker")
            os.kill(pid, signal.SIGKILL)
            killed.add(pid)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 1, err
    (failure,) = json.loads((out / "failures.json").read_text())["failures"]
    assert failure["name"] == CLIPS[0] and "killed by SIGKILL" in failure["error"] and "2 times" in failure["error"]
    status = {i["name"]: i["status"] for i in json.loads((out / "summary.json").read_text())["inputs"]}
    assert status == {CLIPS[0]: "failed", CLIPS[1]: "ok"}
    assert (out / CLIPS[1] / "result.json").is_file()


def test_the_workers_die_with_the_driver(tmp_path):
    """SIGKILL of the driver (no handler runs) takes its pool workers and the
    resource tracker with it."""
    mark = uuid.uuid4().hex
    clips = [ROOT / "sample_clips" / c for c in CLIPS]
    proc = subprocess.Popen([sys.executable, "-m", "collabviz", "batch", *map(str, clips), "--out",
                             str(tmp_path / "out"), "--workers", "2", "--quiet"], cwd=ROOT,
                            env={**os.environ, "COLLABVIZ_TEST_MARK": mark},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: len(_pool_workers(proc.pid)) == 2, "two workers")
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: _processes_marked(mark) == [], "the workers to exit", seconds=15)


def test_workers_and_threads_are_capped_at_the_cores(tmp_path, capsys):
    from collabviz.batch.engines import cores
    clip = str(ROOT / "sample_clips" / CLIPS[1])
    assert main(["batch", clip, "--out", str(tmp_path), "--threads", "2000", "--workers", "64", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"collabviz: warning: --workers 64 is more than the {cores()} cores here; using {cores()}",
                   f"collabviz: warning: --threads 2000 is more than the {cores()} cores here; using {cores()}"]
    assert json.loads((tmp_path / "summary.json").read_text())["run"]["threads"] == cores()
