"""`collabviz fit`: Params as the search space, Optuna's TPE, cross-validation that tells the truth."""

import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

pytest.importorskip("optuna")

from pipeline import Params
from pipeline import params as params_mod
from collabviz import fit as fit_mod
from collabviz.errors import UserError

from conftest import ROOT, shared

SAMPLES = ROOT / "sample_clips"


def test_the_search_space_is_params_with_its_slider_ranges():
    knobs = fit_mod.space()
    assert [f.name for f in knobs] == [f.name for f in params_mod.fields()]
    dists = fit_mod.distributions(knobs)
    k1 = next(f for f in knobs if f.name == "k1")
    assert (dists["k1"].low, dists["k1"].high, dists["k1"].step) == (k1.metadata["min"], k1.metadata["max"], 1)
    assert dists["grammar"].choices == ("auto", "collab", "yang")
    t = dists["tool_object_threshold"]
    assert (t.low, t.step) == (0.0, 0.005) and abs(t.high - 0.5) < 1e-9
    assert [f.name for f in fit_mod.space(["k1", "q1"])] == ["k1", "q1"]
    with pytest.raises(UserError, match="--param k9: not a parameter"):
        fit_mod.space(["k9"])


def test_scores_rank_a_setting_below_the_recall_floor_under_every_one_above_it():
    rows = lambda tp, fp, tn, fn: [{"name": "c", "tp": tp, "fp": fp, "tn": tn, "fn": fn}]  # noqa: E731
    high_ba_low_recall = fit_mod.score("contact", rows(50, 0, 100, 50), min_recall=0.85)
    low_ba_enough_recall = fit_mod.score("contact", rows(90, 90, 10, 10), min_recall=0.85)
    assert high_ba_low_recall.headline > low_ba_enough_recall.headline
    assert high_ba_low_recall.value < low_ba_enough_recall.value
    one = {"name": "a", "correct": 1, "generated": 1, "extra": 0, "expected": 1, "missing": 0}
    worse_tie = {"name": "b", "correct": 0, "generated": 9, "extra": 9, "expected": 1, "missing": 1}
    better_tie = {"name": "b", "correct": 0, "generated": 1, "extra": 1, "expected": 1, "missing": 1}
    assert fit_mod.score("sentences", [one, worse_tie]).value < fit_mod.score("sentences", [one, better_tie]).value
    # the tie-break is worth less than one more clip correct
    assert fit_mod.score("sentences", [one, better_tie]).value < fit_mod.score("sentences", [one, {**one, "name": "b"}]).value


def test_folds_are_disjoint_and_cover_every_clip():
    folds = fit_mod.folds_of(list(range(32)), 5, seed=3)
    assert sorted(i for f in folds for i in f) == list(range(32)) and {len(f) for f in folds} <= {6, 7}


def small_fit(out, workers=1, trials=8, **kw):
    return fit_mod.fit(SAMPLES, "sentences", out, names=["tool_object_threshold", "k1", "comotion_window"],
                       trials=trials, folds=3, seed=7, workers=workers, progress=lambda _: None, **kw)


def test_the_same_seed_gives_the_same_fit_on_one_worker_or_two(tmp_path):
    one = small_fit(tmp_path / "one")
    two = small_fit(tmp_path / "two", workers=2)
    assert [t["params"] for t in one["trials"]] == [t["params"] for t in two["trials"]]
    assert one["cv"] == two["cv"] and one["params"] == two["params"]
    assert Params.load_toml(tmp_path / "one" / "params.toml").to_dict() == one["params"]
    report = json.loads((tmp_path / "one" / "fit.json").read_text())
    assert {"objective", "params", "in_sample", "cv", "baseline", "trials"} <= set(report)
    assert set(report["cv"]) == {"mean", "std", "folds"} and set(report["baseline"]) == {"in_sample", "cv"}
    assert (tmp_path / "one" / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "too few for the held-out figure" in (tmp_path / "one" / "fit.md").read_text()


def test_ray_workers_give_the_same_fit_as_this_process(tmp_path):
    pytest.importorskip("ray")
    here = small_fit(tmp_path / "here", trials=4)
    on_ray = small_fit(tmp_path / "ray", trials=4, workers=2, engine="ray")
    assert [t["params"] for t in here["trials"]] == [t["params"] for t in on_ray["trials"]]
    assert here["cv"] == on_ray["cv"]


def test_a_fold_never_sees_its_test_clips_while_fitting(tmp_path, monkeypatch):
    seen = []
    real = fit_mod.search

    def spy(pool, objective, knobs, start, clips, *args, **kw):
        seen.append(list(clips))
        return real(pool, objective, knobs, start, clips, *args, **kw)
    monkeypatch.setattr(fit_mod, "search", spy)
    report = small_fit(tmp_path / "f", trials=4)
    names = report["clips"]
    folds = report["cv"]["folds"]
    assert len(seen) == 1 + len(folds)
    assert len(seen[0]) == len(names)                                  # the final fit: every clip
    clips = fit_mod.load_clips(SAMPLES)
    for train, fold in zip(seen[1:], folds):
        train_names = {clips[i].name for i in train}
        assert not train_names & set(fold["test"]) and len(train) + len(fold["test"]) == len(names)


def test_on_the_sample_clips_the_fit_gets_eleven_of_twelve_in_sample(tmp_path):
    report = fit_mod.fit(SAMPLES, "sentences", tmp_path, trials=6, folds=3, seed=0, progress=lambda _: None)
    assert report["in_sample"]["correct"] >= 11 and report["status"] == "done"
    assert report["baseline"]["in_sample"]["correct"] == 10          # paper: (k) and (l) wrong
    assert report["cv"]["std"] >= 0 and len(report["cv"]["folds"]) == 3


def test_the_cross_validated_estimate_holds_on_videos_outside_the_fit(tmp_path):
    """Fit on half of the 32 Something-Else videos; the other half, never seen, scores
    within 0.05 of the fit's own cross-validated estimate."""
    from collabviz.importers.something_else import import_something_else
    data = shared("data", "something-else")
    every = tmp_path / "all"
    import_something_else(data / "annots_dev.json", data / "phases_dev.csv", every)
    names = sorted(p.name for p in every.iterdir() if p.is_dir())
    fit_half, other_half = tmp_path / "fit", tmp_path / "other"
    for i, name in enumerate(names):
        shutil.copytree(every / name, (fit_half if i % 2 == 0 else other_half) / name)
    report = fit_mod.fit(fit_half, "contact", tmp_path / "out", trials=40, folds=4, seed=1, min_recall=0.85,
                         workers=2, progress=lambda _: None)
    clips = fit_mod.load_clips(other_half)
    params, model = Params.from_dict(report["params"]), fit_mod.pipeline.ActionModel.default()
    outside = fit_mod.score("contact", [fit_mod.raw_score(c, params, model, "contact") for c in clips], 0.85)
    assert abs(report["cv"]["mean"] - outside.headline) <= 0.05, (report["cv"], outside.detail)
    assert report["in_sample"]["balanced_accuracy"] >= report["baseline"]["in_sample"]["balanced_accuracy"]


def test_bad_requests_are_one_line(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "collabviz", "fit", *map(str, args)], capture_output=True,
                              text=True, cwd=ROOT, timeout=120)
    empty = tmp_path / "empty"
    (empty / "c").mkdir(parents=True)
    shutil.copy(SAMPLES / "c-hold-pot-for-stir" / "detections.json", empty / "c")
    for args, needle in (((SAMPLES, "--folds", "1"), "--folds 1"),
                         ((SAMPLES, "--folds", "13"), "--folds 13"),
                         ((SAMPLES, "--param", "k9"), "--param k9"),
                         ((SAMPLES, "--objective", "contact"), "contact.json"),
                         ((SAMPLES, "--min-recall", "0.8"), "--min-recall goes with"),
                         ((tmp_path / "nope",), "not a clip folder")):
        r = cli(*args, "--out", tmp_path / "o")
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
    project = tmp_path / "project"
    project.mkdir()
    (project / "params.toml").write_text("# a user's own settings\n")
    r = cli(SAMPLES, "--trials", "2", "--out", project)
    assert r.returncode == 2 and "holds files a fit did not write" in r.stderr
    assert (project / "params.toml").read_text() == "# a user's own settings\n"


def test_ctrl_c_keeps_the_best_trial_so_far(tmp_path):
    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler);"
                          "from collabviz.cli import main; sys.exit(main(sys.argv[1:]))",
                          "fit", str(SAMPLES), "--trials", "100000", "--folds", "2", "--out", str(out)],
                         cwd=ROOT, stderr=subprocess.PIPE, text=True)
    line = p.stderr.readline()                         # the first progress line: the search is under way
    assert line.startswith("fit: all clips: trial"), line
    assert not (out / "fit.json").exists()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "best setting so far" in err, err
    report = json.loads((out / "fit.json").read_text())
    assert report["status"] == "interrupted" and report["trials"] and report.get("cv") is None
    Params.load_toml(out / "params.toml")
    assert not [f for f in os.listdir(out) if f.startswith(".")]
