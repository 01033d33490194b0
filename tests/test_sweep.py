"""collabviz sweep and the panel's bands: real clips, real processes, a real browser."""

import json
import random
import time

import pytest

import pipeline
from pipeline import Params
from collabviz import sweep as S
from collabviz.bands import BandWorker, band_html
from collabviz.views.sweep import SweepBands, log_bands
from collabviz.cli import main

from conftest import ROOT, panel_in_browser, shared

CLIPS = ROOT / "sample_clips"
L = "l-not-touching-the-bowl"


@pytest.fixture(scope="module")
def evaluators():
    return S.load_clips(CLIPS)


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_defaults_give_ten_of_twelve_and_zero_fixes_l(capsys):
    code, out, _ = run_cli(capsys, "sweep", str(CLIPS), "--param", "tool_object_threshold",
                           "--values", "0,0.02,0.1", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["params"] == ["tool_object_threshold"]
    assert [set(p) for p in doc["points"]] == [{"values", "correct", "total", "clips", "precision", "recall"}] * 3
    by_value = {p["values"]["tool_object_threshold"]: p for p in doc["points"]}
    assert by_value[0.02]["correct"] == 10 and by_value[0.02]["total"] == 12
    assert not by_value[0.02]["clips"][L] and by_value[0.0]["clips"][L]
    assert by_value[0.0]["correct"] == 11
    assert by_value[0.1]["correct"] < 10 and not by_value[0.1]["clips"]["i-handover-bowl-while-stirring"]
    assert 0 < by_value[0.02]["precision"] < by_value[0.0]["precision"] <= 1


def test_text_report_names_the_base_the_best_and_what_fixes_and_breaks(capsys):
    code, out, _ = run_cli(capsys, "sweep", str(CLIPS), "--param", "tool_object_threshold")
    assert code == 0
    assert "base (tool_object_threshold = 0.02): 10/12 correct" in out
    assert "best: tool_object_threshold = 0: 11/12 correct" in out
    assert f"{L}: fixed by tool_object_threshold = 0; those values break nothing" in out
    code, out, _ = run_cli(capsys, "sweep", str(CLIPS), "--param", "k1", "--values", "5,35")
    assert f"{L}: fixed by k1 = 35; those values break " in out  # K1 = 35 fixes (l) but breaks others
    assert "break nothing" not in out


@pytest.mark.parametrize("argv, message", [
    (["--param", "nope"], "--param nope: unknown parameter"),
    (["--param", "k1", "--range", "0:5:3"], "--range for k1: k1: must be >= 1, got 0"),
    (["--param", "k1", "--values", "3,x"], "--values for k1: k1: expected an integer"),
    (["--param", "distance", "--range", "0:1:2"], "--range for distance: it takes one of gap, centre"),
    (["--param", "k1", "--range", "1:5"], "expected LO:HI:N"),
    (["--param", "q1", "--param", "q1"], "--param q1 given twice"),
    (["--param", "k1", "--param", "k2", "--param", "q1"], "at most two --param"),
    (["--param", "tool_object_threshold", "--values", "0.7"], "must be <= 0.5"),
])
def test_bad_names_and_values_are_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, "sweep", str(CLIPS), *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err


def test_not_a_clip_set_is_exit_2(capsys, tmp_path):
    code, _, err = run_cli(capsys, "sweep", str(tmp_path), "--param", "k1")
    assert code == 2 and "no clip directories" in err


def test_memoised_scores_equal_fresh_runs(evaluators):
    """The stage memo keyed by the fields each call read must never return a
    stale result: random parameter walks against a fresh pipeline.run."""
    rng = random.Random(7)
    fields = [f for f in pipeline.params.fields() if f.name != "grammar"]
    for ev in evaluators[::3]:
        params = Params()
        for _ in range(40):
            f = rng.choice(fields)
            params = params.replace(**{f.name: rng.choice(S.slider_values(f, ev.frames))})
            fresh = [list(s.tokens) for s in pipeline.run(ev.detections, params).sentences]
            assert ev.score(params).generated == fresh, (ev.name, params)


def test_a_stage_reruns_only_when_a_field_it_read_changes(evaluators):
    ev = S.ClipEvaluator(L, evaluators[-1].detections, evaluators[-1].truth, evaluators[-1].model)
    for q1 in range(1, 60):
        ev.score(Params(q1=q1))
    for grammar in ("auto", "collab"):
        ev.score(Params(grammar=grammar))
    assert ev.runs == 1                          # Alg. 1 reads neither q1 nor grammar
    for k1 in (3, 4, 5):
        ev.score(Params(k1=k1))
    assert ev.runs == 3


def test_grid_of_two_and_the_files_it_writes(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "sweep", str(CLIPS), "--param", "k1", "--range", "1:41:5",
                           "--param", "distance", "--out", str(tmp_path))
    assert code == 0 and "wrote" in out
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert doc["params"] == ["k1", "distance"] and len(doc["points"]) == 10
    assert {p["values"]["distance"] for p in doc["points"]} == {"gap", "centre"}
    import cv2
    img = cv2.imread(str(tmp_path / "sweep.png"))
    assert img is not None and img.shape[1] > 600
    assert (img != 255).any(axis=2).sum() > 5000            # axes, labels and lines were drawn
    assert "| k1 | distance | correct |" in (tmp_path / "sweep.md").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_plot_has_one_line_per_clip_set(tmp_path, evaluators):
    sets = [S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model, "set-a" if i % 2 else "set-b")
            for i, ev in enumerate(evaluators)]
    s = S.sweep(sets, [S.axis("q1", "5,10,40")], jobs=1)
    xname, series, ticks = S.plot_series(s)
    assert xname == "q1" and ticks is None
    assert [name for name, _, _ in series] == ["set-a (6 clips)", "set-b (6 clips)", "all clips (12 clips)"]
    assert series[2][2] == [float(p.correct) for p in s.points]
    assert S.plot_png(s, tmp_path / "p.png").stat().st_size > 1000


def test_both_cores_give_the_same_sweep(evaluators):
    axis = S.axis("tool_object_threshold", range_="0:0.145:30")
    fresh = [S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model) for ev in evaluators]
    one = S.sweep(fresh, [axis], jobs=1)
    two = S.sweep([S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model) for ev in evaluators],
                  [axis], jobs=2)
    assert one.to_json() == two.to_json()


def test_bands_of_clip_l(evaluators):
    ev = next(e for e in evaluators if e.name == L)
    bands = S.clip_bands(ev, Params())
    assert set(bands) == {f.name for f in pipeline.params.fields()}
    tool = bands["tool_object_threshold"]
    assert S.intervals(tool.values, tool.correct) == [(0.0, 0.0)]
    assert S.intervals(tool.values, tool.sentences["LH_P1 bowl Pour pot"]) == [(0.005, 0.5)]
    assert all(tool.sentences["RH_P1 spoon Stir pot"])
    k1 = bands["k1"]
    assert k1.values[-1] == ev.frames + 1 and k1.hi == 300         # frame counts stop at the clip's length
    assert S.describe(S.intervals(k1.values, [False] * (len(k1.values) - 1) + [True]), k1.hi, k1.values[-1]) \
        == f"{ev.frames + 1}–300"
    grammar = next(f for f in pipeline.params.fields() if f.name == "grammar")
    assert bands["grammar"].values == grammar.metadata["choices"]          # every choice, from Params
    html = band_html(pipeline.params.fields()[1], tool, {"RH_P1 spoon Stir pot": 1, "LH_P1 bowl Pour pot": 2})
    assert 'data-correct="0"' in html and 'data-s2="0.005–0.5"' in html


def test_set_bands_count_clips_correct(evaluators):
    bands = S.set_bands(evaluators, Params(), ["tool_object_threshold"])
    band = bands["tool_object_threshold"]
    counts = dict(zip(band.values, band.clips_correct))
    assert counts[0.0] == 11 and counts[0.02] == 10 and band.clips_total == 12


def test_cancelled_sweep_stops():
    ev = S.load_clips(CLIPS / L)[0]
    calls = iter(range(1000))
    with pytest.raises(S.Cancelled):
        S.clip_bands(ev, Params(), cancelled=lambda: next(calls) > 5)


def test_band_worker_process_newest_request_wins():
    got = []
    worker = BandWorker(got.append)
    try:
        worker.request(CLIPS / "c-hold-pot-for-stir", Params())
        last = worker.request(CLIPS / L, Params(k1=7))
        deadline = time.monotonic() + 60
        while not (got and got[-1].done) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert got and got[-1].done and got[-1].generation == last
        assert all(m.generation == last and m.clip.endswith(L) for m in got)
        assert got[-1].params["k1"] == 7 and len(got[-1].bands) == len(pipeline.params.fields())
        got.clear()
        pair = (CLIPS / L, CLIPS / "h-stir")
        last = worker.request(CLIPS / L, Params(), clip_set=pair)          # "all sample clips" on
        while not any(m.kind == "set" and m.done for m in got) and time.monotonic() < deadline + 60:
            time.sleep(0.05)
        done = next(m for m in got if m.kind == "set" and m.done)
        tool = done.bands["tool_object_threshold"]
        assert done.generation == last and tool.clips_total == 2
        assert dict(zip(tool.values, tool.clips_correct))[0.0] == 2     # both correct at 0, (l) not at 0.02
        assert dict(zip(tool.values, tool.clips_correct))[0.02] == 1
    finally:
        worker.close()
    assert worker._proc.poll() is not None


def test_recording_gets_the_sweep_it_is_given(tmp_path, evaluators):
    """What a recording holds is what its caller passes: no sweep, none (whatever the
    process has seen); the sweep of the run, its bars and summary."""
    from rerun.chunk import RrdReader
    from collabviz.recording import write_rrd
    ev = next(e for e in evaluators if e.name == L)
    params = Params(k1=6)
    result = pipeline.run(ev.detections, params)
    bands = S.clip_bands(ev, params, ["tool_object_threshold", "k1"])
    given = write_rrd(result, tmp_path / "given.rrd", sweep=SweepBands(ev.detections.clip.name, params, bands))
    summary = RrdReader(str(given)).store().summary()
    assert "/sweep/tool_object_threshold" in summary and "/sweep/summary" in summary
    without = write_rrd(result, tmp_path / "without.rrd")
    assert "/sweep/" not in RrdReader(str(without)).store().summary()


def _tensor(chunk, column: str) -> list[float]:
    """The numbers of a tensor column (a BarChart's values or abscissa)."""
    buffer = chunk.to_record_batch().column(column).flatten().field("buffer")
    for i in range(buffer.type.num_fields):
        values = buffer.field(i).flatten() if buffer.type.field(i).type.num_fields else []
        if len(values):
            return values.to_pylist()
    return []


def test_log_bands_bar_chart_x_is_the_value(tmp_path, evaluators):
    import rerun as rr
    from rerun.chunk import RrdReader
    ev = next(e for e in evaluators if e.name == L)
    bands = S.clip_bands(ev, Params(), ["tool_object_threshold", "distance"])
    rec = rr.RecordingStream("collabviz-test", recording_id="t")
    path = tmp_path / "s.rrd"
    rec.save(str(path))
    log_bands(rec, bands)
    rec.flush()
    rec.disconnect()
    chunks = {c.entity_path: c for c in RrdReader(str(path)).store().stream().to_chunks()}
    tool = chunks["/sweep/tool_object_threshold"]
    x, y = _tensor(tool, "BarChart:abscissa"), _tensor(tool, "BarChart:values")
    assert x[:3] == pytest.approx([0.0, 0.005, 0.01]) and len(x) == 101
    assert y[:3] == [1.0, 0.0, 0.0] and sum(y) == 1                   # correct only at 0
    assert _tensor(chunks["/sweep/distance"], "BarChart:abscissa") == [0.0, 1.0]   # choices by index




def test_browser_shows_bands_that_change_with_the_clip():
    with panel_in_browser(CLIPS / L, height=1400) as (page, app):
        panel = app.panel
        band = page.locator('[data-band="tool_object_threshold"][data-stale="0"]')
        band.wait_for(timeout=90_000)
        assert band.get_attribute("data-correct") == "0"          # (l): only at 0
        assert band.get_attribute("data-s2") == "0.005–0.5"       # the phantom Pour, everywhere else
        assert page.get_by_text("LH_P1 bowl Pour pot").first.is_visible()
        k1 = page.locator('[data-band="k1"][data-stale="0"]')
        k1.wait_for(timeout=90_000)
        before = k1.get_attribute("data-correct")
        page.get_by_role("combobox", name="clip").click()            # the clip picker, as a user would
        page.get_by_role("option", name="c-hold-pot-for-stir").click()
        page.wait_for_function(
            """old => { const e = document.querySelector('[data-band="k1"][data-stale="0"]');
                        return e && e.dataset.correct !== old && !e.dataset.s2; }""",
            arg=before, timeout=90_000)
        after = page.locator('[data-band="k1"]').get_attribute("data-correct")
        assert after != before and after.startswith("1–")
        page.wait_for_function(f"document.querySelectorAll('[data-band][data-stale=\"0\"]').length == "
                               f"{len(panel.controls)}", timeout=90_000)   # every slider's band, fresh
        (ROOT / "test-artifacts").mkdir(exist_ok=True)
        page.screenshot(path=str(ROOT / "test-artifacts" / "bands.png"), full_page=True)
    assert app.bands.worker._proc.poll() is not None and app.bands.worker.errors == []


def test_two_picker_clips_of_one_detections_name_keep_their_own_sweeps():
    """An edited copy of a clip keeps its detections' clip name: its bands are not the original's."""
    from types import SimpleNamespace
    from collabviz.session import TuningSession
    from collabviz.views.sweep import SweepBands
    session = TuningSession({"original": CLIPS / L, "copy": CLIPS / L}, connect=None)
    try:
        params = Params(k2=9)
        session.log_sweep("original", SweepBands(L, params, {}))
        run = SimpleNamespace(params=params)
        assert session.sweep_for("original", run) is not None
        assert session.sweep_for("copy", run) is None
    finally:
        session.close()


def test_bands_computed_after_the_run_go_into_the_live_recording(tmp_path, evaluators):
    """The panel's path: the session sends the run to its live recording of the
    clip; the bands arrive later and are logged into that same recording."""
    from rerun.chunk import RrdReader
    from collabviz import bands as B
    from collabviz.session import TuningSession
    files = []

    def to_file(rec):
        files.append(tmp_path / f"live-{len(files)}.rrd")
        rec.save(files[-1])
    session = TuningSession({L: CLIPS / L}, connect=to_file)
    params = Params(k2=9)
    try:
        session.request(L, params)
        outcome = session.wait_idle(60)
        ev = next(e for e in evaluators if e.name == L)
        ready = B.Ready(3, "clip", str(CLIPS / L), params.to_dict(), S.clip_bands(ev, params, ["k2"]), 0.1,
                        clip_name=ev.detections.clip.name)
        B._send_to_viewer(session, ready)
        kept = session.sweep_for(L, outcome.result)       # what the session's exports of this run get
        assert kept is not None and kept.bands is ready.bands
    finally:
        session.close()
    (path,) = files
    summary = RrdReader(str(path)).store().summary()
    assert "/sweep/k2 " in summary and "/sweep/summary" in summary and "/runs/1/" in summary


# --- what a sweep scores: sentence truth where there is some, else contact truth ----

def contact_only_clips(root, k1: int) -> list:
    """Clip folders with detections and a contact.json, no truth.json: the bundled
    clips (c) and (l) with, as contact truth, the kept round 1 pairs at ``k1``."""
    import shutil
    import numpy as np
    from pipeline.pairing import NONE
    made = []
    for name in ("c-hold-pot-for-stir", L):
        d = root / name
        d.mkdir(parents=True)
        for f in ("detections.json", "video.mp4"):
            shutil.copy(CLIPS / name / f, d / f)
        det = pipeline.load_detections(d / "detections.json")
        kept = pipeline.run(det, Params(k1=k1)).pairing.kept_object
        hands = {}
        for j, hand in enumerate(det.hands):
            held = np.concatenate([[False], kept[:, j] != NONE, [False]])
            edges = np.flatnonzero(np.diff(held.astype(int)))
            hands[hand.token] = {"annotated": [[0, det.num_frames - 1]],
                                 "contact": [{"start": int(a), "end": int(b) - 1} for a, b in zip(edges[::2], edges[1::2])]}
        (d / "contact.json").write_text(json.dumps({"format": "collabviz.contact", "version": 1, "hands": hands}))
        made.append(d)
    return made


def test_clips_with_only_contact_truth_are_swept_on_contact(tmp_path, capsys):
    """No clip has sentence truth: the sweep scores contact as eval's contact block does
    (not "expects no sentences", which any value suppressing everything would win)."""
    from collabviz.evaluate import evaluate
    contact_only_clips(tmp_path / "set", k1=3)
    code, out, _ = run_cli(capsys, "sweep", str(tmp_path / "set"), "--param", "k1", "--values", "3,60", "--json")
    assert code == 0
    doc = json.loads(out)
    assert all("correct" not in p for p in doc["points"])   # no clip expects "no sentences"
    assert doc["objective"] == "contact" and doc["not_scored"] == []
    by_k1 = {p["values"]["k1"]: p for p in doc["points"]}
    assert set(by_k1[3]) == {"values", "contact", "clips"} and len(by_k1[3]["clips"]) == 2
    assert by_k1[3]["contact"]["balanced_accuracy"] == 1.0 > by_k1[60]["contact"]["balanced_accuracy"]
    eval_block = evaluate(tmp_path / "set", Params(k1=3))["contact"]
    assert by_k1[3]["contact"] == {k: v for k, v in eval_block.items() if k != "clips"}  # the same objective
    code, out, _ = run_cli(capsys, "sweep", str(tmp_path / "set"), "--param", "k1", "--values", "3,60")
    assert "objective: contact (contact.json)" in out and "no clip has sentence truth" in out
    assert "best: k1 = 3: balanced accuracy 1.000" in out
    code, out, _ = run_cli(capsys, "eval", str(tmp_path / "set"))
    assert code == 0 and "0/0" not in out and "clips correct" not in out
    assert "sentences: not scored, no clip has sentence truth (truth.json)" in out and "contact: recall" in out


def test_a_clip_without_sentence_truth_is_not_scored_on_sentences(tmp_path, capsys):
    import shutil
    shutil.copytree(CLIPS / "c-hold-pot-for-stir", tmp_path / "set" / "c-hold-pot-for-stir")
    contact_only = contact_only_clips(tmp_path / "contact", k1=3)[1]
    shutil.move(contact_only, tmp_path / "set" / L)
    code, out, _ = run_cli(capsys, "sweep", str(tmp_path / "set"), "--param", "k1", "--values", "3,60", "--json")
    doc = json.loads(out)
    assert all(p["total"] == 1 and set(p["clips"]) == {"c-hold-pot-for-stir"} for p in doc["points"])
    assert doc["objective"] == "sentences" and doc["not_scored"] == [L]
    code, out, _ = run_cli(capsys, "sweep", str(tmp_path / "set"), "--param", "k1", "--values", "3",
                           "--objective", "contact", "--json")
    doc = json.loads(out)
    assert doc["objective"] == "contact" and doc["not_scored"] == ["c-hold-pot-for-stir"]
    assert doc["points"][0]["contact"]["balanced_accuracy"] == 1.0


def test_imported_something_else_clips_are_swept_on_contact(tmp_path):
    """The issue's case: `sweep se --param k1` said "k1 = 37–66: 32/32 correct"."""
    import subprocess
    import sys
    data = shared("data", "something-else")

    import os
    env = {**os.environ, "PYTHONPATH": str(ROOT)}   # run in tmp_path, the repository's code all the same

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "collabviz", *map(str, args)], capture_output=True,
                              text=True, cwd=tmp_path, timeout=240, env=env)
    assert cli("import", "something-else", data / "annots_dev.json", data / "phases_dev.csv",
               "--out", "se").returncode == 0
    r = cli("sweep", "se", "--param", "k1")
    assert r.returncode == 0 and "32/32 correct" not in r.stdout and "objective: contact" in r.stdout, r.stdout
    r = cli("sweep", "se", "--param", "k1", "--json")
    doc = json.loads(r.stdout)
    assert doc["objective"] == "contact" and all("correct" not in p for p in doc["points"])
    best = max(doc["points"], key=lambda p: p["contact"]["balanced_accuracy"])
    assert best["contact"]["recall"] > 0.5 and best["values"]["k1"] < 37   # not "suppress everything"
    r = cli("eval", "se")
    assert r.returncode == 0 and "0/0 clips correct" not in r.stdout and "contact: recall" in r.stdout


def test_a_remembered_cue_value_still_keys_the_sweep_memo_on_its_knobs(evaluators):
    """The evaluator pairs through a ``PairingMemo``: a K change re-uses the
    windowed cues' values without measuring them, and the sweep's memo must still key
    that pairing on the knobs only the cue reads (``tool_motion_window``), or a later
    window change would be answered with the pairing of the old window."""
    base = next(ev for ev in evaluators if ev.name == L)

    def generated(ev, k2, window):
        return ev.score(Params(k2=k2, tool_min_motion=0.5, tool_motion_window=window)).generated
    windows = (1.0, 3.0)
    fresh = {w: generated(S.ClipEvaluator(base.name, base.detections, base.truth, base.model), 4, w)
             for w in windows}
    assert fresh[1.0] != fresh[3.0], "the window must change this clip's sentences for the test to mean anything"
    ev = S.ClipEvaluator(base.name, base.detections, base.truth, base.model)
    for w in windows:
        generated(ev, 3, w)                           # measures the cue at this window
        assert generated(ev, 4, w) == fresh[w], w     # a K change re-uses those values: keyed on the window still


def _plain_verdicts(ev, params, name, values):
    """The verdict at every value by a plain pipeline.run (no memo, no classes)."""
    out = []
    for v in values:
        result = pipeline.run(ev.detections, params.replace(**{name: v}), ev.model, parse=lambda s, *_: s)
        out.append(S.evaluator.score_clip(ev._truth, result))
    return out


EVERY_VALUE_CLIPS = (L, "i-handover-bowl-while-stirring")   # the clips with the most classes


@pytest.mark.parametrize("base", [Params(), Params.preset("contact")], ids=["defaults", "contact"])
def test_scores_along_a_slider_equal_a_plain_run_at_every_value(evaluators, base):
    """ClipEvaluator.along scores each class of values (pipeline.breakpoints) once: on the
    clips with the most classes, at every value of every slider, it equals a plain
    pipeline.run at that value."""
    for ev in (e for e in evaluators if e.name in EVERY_VALUE_CLIPS):
        fast = S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model)
        for f in pipeline.params.fields():
            values = S.slider_values(f, ev.frames)
            got = [(s.correct, s.generated) for s in fast.along(base, f.name, values)]
            want = [(s.correct, s.generated) for s in _plain_verdicts(ev, base, f.name, values)]
            assert got == want, (ev.name, f.name)


@pytest.mark.slow
def test_scores_along_every_slider_of_every_clip_equal_a_plain_run(evaluators):
    """Every slider's values on every other clip, from one of two bases in turn (every clip
    from both took 2.5 minutes of plain runs, a quarter of the suite; the test above holds
    the two clips with the most classes from the defaults and the contact preset)."""
    bases = [Params(),  # and two more cues switched on, K and q off their defaults
             Params(k1=2, k2=12, q1=3, hand_object_threshold=0.06, tool_object_threshold=0.08,
                    min_hand_overlap=0.1, detector_contact="object", tool_min_motion=0.3)]
    others = [e for e in evaluators if e.name not in EVERY_VALUE_CLIPS]
    assert len(others) == len(evaluators) - 2
    for n, ev in enumerate(others):
        for base in bases[n % 2:n % 2 + 1]:
            fast = S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model)
            for f in pipeline.params.fields():
                values = S.slider_values(f, ev.frames)
                got = [(s.correct, s.generated) for s in fast.along(base, f.name, values)]
                want = [(s.correct, s.generated) for s in _plain_verdicts(ev, base, f.name, values)]
                assert got == want, (ev.name, base, f.name)


def test_bands_run_each_stage_once_per_class_of_values(evaluators):
    """Every slider of clip (l), 943 values: Alg. 1 runs once per distinct set of kept
    links (it ran 544 times, once per value its memo could not tell apart)."""
    ev = next(e for e in evaluators if e.name == L)
    ev = S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model)
    S.clip_bands(ev, Params())
    assert ev.runs <= 100


def test_the_class_holding_the_current_value_costs_no_run(evaluators):
    """Once ``params`` itself has run, a slider's class that holds its current value is
    scored from the memo: Alg. 1 runs once per other class (a sixth of the bands' runs)."""
    ev = next(e for e in evaluators if e.name == L)
    ev = S.ClipEvaluator(ev.name, ev.detections, ev.truth, ev.model)
    params = Params()
    base = pipeline.pairing.pair(ev.detections, params)
    ev.score(params)
    for name in ("k1", "hand_object_threshold", "min_object_score"):
        f = next(f for f in pipeline.params.fields() if f.name == name)
        values = S.slider_values(f, ev.frames)
        assert getattr(params, name) in values
        classes = len(set(pipeline.breakpoints.pairing_keys(ev.detections, params, base, name, values)))
        runs = ev.runs
        ev.along(params, name, values)
        assert ev.runs - runs == classes - 1, name


def test_a_method_of_the_pairing_keys_the_memo_on_the_fields_it_reads(evaluators):
    """Alg. 2 reads a track's label through Pairing.label: the memo must key on the
    belief it reads, not on the bound method (a fresh object every call: every score missed)."""
    ev = evaluators[0]
    pairing = pipeline.pairing.pair(ev.detections, Params())
    reads = S.evaluator._Reads(pairing)
    assert reads.label(ev.detections.labels, 0) == pairing.label(ev.detections.labels, 0)
    assert list(reads.top_labels) == list(pairing.top_labels)
    assert reads._names == {"belief"}
