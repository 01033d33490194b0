"""``collabviz fit``: the parameters fitted to labelled clips, and an honest estimate of how well they hold.

The search space is ``pipeline.Params`` itself: every knob with its slider's
range, type and step (``--param`` narrows it), searched by Optuna's TPE
sampler from the ``--preset`` (enqueued as the first trial, then the other
named presets, so a fit never scores below a preset on the clips it saw).
Two objectives:

* ``sentences``: clips whose sentences equal their ``truth.json``, over the
  clips that have one; ties broken by sentence precision and recall (worth
  less than one clip together);
* ``contact``: balanced accuracy of hand-frame contact over the clips with a
  ``contact.json``; with ``--min-recall R`` a setting whose recall is below R
  ranks below every setting that reaches it.

Honesty: K-fold cross-validation over clips. Each fold is fitted with the same
budget on the other folds' clips only and scored on its own; the mean and
spread of those scores estimate what the settings will do on clips nobody
fitted on. Beside them: the in-sample score of the final fit (on every clip,
which is what ``params.toml`` holds) and the starting preset's score, in
sample and on the same folds.

Trials are asked of Optuna four at a time, whatever the number of workers, so
the same seed gives the same fit on one worker or many, locally or on Ray;
each worker loads the clips once.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import pipeline
from pipeline import Params
from pipeline import params as params_mod
from pipeline.atomic import write_bytes_atomic, write_text_atomic

from .errors import UserError
from .evaluate import OBJECTIVES

#: trials asked of the sampler at once (fixed, so the result does not depend on --workers)
BATCH = 4


# --- the search space: Params' own fields ----------------------------------------------------

def space(names: Sequence[str] = ()) -> list[dataclasses.Field]:
    """The knobs searched: ``names`` (all when empty), each a ``Params`` field with its range."""
    fields = {f.name: f for f in params_mod.fields()}
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise UserError(f"--param {unknown[0]}: not a parameter (one of: {', '.join(fields)})")
    return [fields[n] for n in (names or fields)]


def distributions(knobs: Sequence[dataclasses.Field]) -> dict[str, Any]:
    import optuna.distributions as d
    out = {}
    for f in knobs:
        meta = f.metadata
        if meta["choices"]:
            out[f.name] = d.CategoricalDistribution(list(meta["choices"]))
        elif isinstance(f.default, int) and not isinstance(f.default, bool):
            out[f.name] = d.IntDistribution(int(meta["min"]), int(meta["max"]), step=int(meta["step"] or 1))
        else:
            lo, hi, step = float(meta["min"]), float(meta["max"]), meta["step"]
            if step:  # Optuna wants (hi - lo) a whole number of steps
                hi = lo + math.floor(round((hi - lo) / step, 9)) * step
            out[f.name] = d.FloatDistribution(lo, hi, step=step or None)
    return out


def starts(start: Params, knobs) -> list[dict[str, Any]]:
    """The first trials: the starting settings, then every named preset not equal to them
    (a fit never scores below a preset on the clips it saw)."""
    out = []
    for p in [start, *(params_mod.preset(name) for name in params_mod.PRESETS)]:
        values = {f.name: getattr(p, f.name) for f in knobs}
        if values not in out:
            out.append(values)
    return out


def params_of(values: dict[str, Any], start: Params) -> Params:
    return Params.from_dict({**start.to_dict(), **values}, source="fit")


# --- clips and their scores --------------------------------------------------------------------

@dataclass(frozen=True)
class Clip:
    name: str
    folder: str
    detections: Any
    truth: Any = None        # collabviz.truth.Truth, for the sentences objective
    contact: Any = None      # contact_eval's per-hand annotations, for the contact objective


def load_clips(roots: Path | Sequence[Path]) -> list[Clip]:
    """Every clip folder in ``roots`` (clip folders, or folders of them), in a fixed order."""
    from . import contact_eval
    from pipeline.detections_cache import load_detections_cached
    from .evaluate import clip_dirs
    from .truth import FILENAME, load_truth
    roots = [Path(roots)] if isinstance(roots, (str, Path)) else [Path(r) for r in roots]
    out = []
    for d in sorted({d for r in roots for d in clip_dirs(r)}):
        truth = load_truth(d / FILENAME) if (d / FILENAME).exists() else None
        contact = contact_eval.load_contact(d / contact_eval.FILE) if (d / contact_eval.FILE).exists() else None
        out.append(Clip(d.name, str(d), load_detections_cached(d / "detections.json"), truth, contact))
    return out


def raw_score(clip: Clip, params: Params, model, objective: str) -> dict[str, Any]:
    """What one clip contributes to ``objective`` (summed over clips later). Contact reads
    Alg. 1 alone (``contact_eval.score_pairing``, as the sweep does): a quarter of a run."""
    from . import contact_eval
    from .evaluate import score_clip
    out: dict[str, Any] = {"name": clip.name}
    if objective == "contact" and clip.contact is not None:
        from pipeline.pairing import pair
        c = contact_eval.score_pairing(clip.name, clip.contact, clip.detections, pair(clip.detections, params))
        out.update(tp=c["tp"], fp=c["fp"], tn=c["tn"], fn=c["fn"])
    elif objective == "sentences" and clip.truth is not None:
        v = score_clip(clip.truth, pipeline.run(clip.detections, params, model))
        out.update(correct=int(v.correct), generated=len(v.generated), extra=len(v.extra),
                   expected=len(v.truth.expected), missing=len(v.missing))
    return out


@dataclass(frozen=True)
class Score:
    """One setting on a set of clips: ``value`` is what the search maximises, ``headline``
    what a person reads (clips correct, or balanced accuracy); ``detail`` the parts."""

    value: float
    headline: float
    detail: dict[str, Any]


def score(objective: str, raws: Sequence[dict], min_recall: float | None = None) -> Score:
    if objective == "sentences":
        rows = [r for r in raws if "correct" in r]
        n, correct = len(rows), sum(r["correct"] for r in rows)
        gen, exp = sum(r["generated"] for r in rows), sum(r["expected"] for r in rows)
        precision = (gen - sum(r["extra"] for r in rows)) / gen if gen else 0.0
        recall = (exp - sum(r["missing"] for r in rows)) / exp if exp else 0.0
        fraction = correct / n if n else 0.0
        tie = 0.49 * (precision + recall) / 2 / max(n, 1)   # together less than one clip
        return Score(fraction + tie, fraction, {"correct": correct, "clips": n, "precision": round(precision, 4),
                                                "recall": round(recall, 4),
                                                "wrong": [r["name"] for r in rows if not r["correct"]]})
    rows = [r for r in raws if "tp" in r]
    tp, fp, tn, fn = (sum(r[k] for r in rows) for k in ("tp", "fp", "tn", "fn"))
    recall = tp / (tp + fn) if tp + fn else 0.0
    specificity = tn / (tn + fp) if tn + fp else 0.0
    balanced = (recall + specificity) / 2
    feasible = min_recall is None or recall >= min_recall
    detail = {"balanced_accuracy": round(balanced, 4), "recall": round(recall, 4),
              "specificity": round(specificity, 4), "frames": tp + fp + tn + fn, "clips": len(rows),
              "meets_min_recall": feasible}
    return Score(balanced if feasible else recall - 1.0, balanced, detail)


def clips_for(objective: str, clips: Sequence[Clip]) -> list[int]:
    want = "truth" if objective == "sentences" else "contact"
    return [i for i, c in enumerate(clips) if getattr(c, want) is not None]


# --- workers: each keeps the clips loaded --------------------------------------------------------

_CLIPS: list[Clip] = []
_MODEL = None


def _init_worker(roots: list[str]) -> None:
    """A pool worker: Ctrl-C is the driver's (it stops the pool); dies with the driver."""
    import os
    import signal
    from .viewer import set_death_signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_death_signal(signal.SIGTERM, os.getppid())
    _use(load_clips(roots))


def _use(clips: list[Clip]) -> None:
    global _CLIPS, _MODEL
    _CLIPS, _MODEL = clips, pipeline.ActionModel.default()


def _evaluate(values: dict[str, Any], start: dict[str, Any], indices: Sequence[int], objective: str) -> list[dict]:
    params = params_of(values, Params.from_dict(start, source="fit"))
    return [raw_score(_CLIPS[i], params, _MODEL, objective) for i in indices]


class LocalPool:
    """Worker processes on this machine (spawned: no thread of the driver is forked)."""

    def __init__(self, roots: list[str], workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_init_worker, initargs=(roots,))

    def submit(self, jobs: list[tuple[dict, dict, list[int]]]) -> Callable[[], list[list[dict]]]:
        futures = [self.pool.submit(_evaluate, *job) for job in jobs]
        return lambda: [f.result() for f in futures]

    def map(self, jobs):
        return self.submit(jobs)()

    def close(self) -> None:
        self.pool.shutdown(wait=False, cancel_futures=True)


class InProcess:
    """One worker: this process (no start-up cost; what ``--workers 1`` means)."""

    def __init__(self, clips: list[Clip]):
        _use(clips)   # the driver's own, already loaded

    def submit(self, jobs):
        return lambda: [_evaluate(*job) for job in jobs]   # run when its results are wanted

    def map(self, jobs):
        return self.submit(jobs)()

    def close(self) -> None:
        pass


class RayPool:
    """Ray actors, each with the clips loaded (a local Ray instance, or ``--address``)."""

    def __init__(self, roots: list[str], workers: int, address: str | None):
        try:
            import ray
        except ImportError:
            raise UserError("fit --engine ray needs Ray: pip install 'collabviz[ray]'") from None
        self.ray = ray
        self.started = not ray.is_initialized()   # then it is ours to shut down
        if self.started:
            from .batch.engines import code_root   # the nodes import this collabviz, not another
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": {"PYTHONPATH": code_root()}},
                     **({} if address else {"num_cpus": workers}))
        actor = ray.remote(num_cpus=1)(_RayWorker)
        self.actors = [actor.remote(roots) for _ in range(workers)]

    def submit(self, jobs):
        refs = [self.actors[i % len(self.actors)].evaluate.remote(*job) for i, job in enumerate(jobs)]
        return lambda: self.ray.get(refs)

    def map(self, jobs):
        return self.submit(jobs)()

    def close(self) -> None:
        for a in self.actors:
            self.ray.kill(a)
        if self.started:
            self.ray.shutdown()


class _RayWorker:
    def __init__(self, roots: list[str]):
        _use(load_clips(roots))

    def evaluate(self, values, start, indices, objective):
        return _evaluate(values, start, indices, objective)


def make_pool(roots: list[str], engine: str, workers: int, address: str | None = None,
              clips: list[Clip] | None = None):
    """Workers with the clips of ``roots`` loaded; one worker is this process, with ``clips``."""
    if engine == "ray":
        return RayPool(roots, workers, address)
    return InProcess(clips if clips is not None else load_clips(roots)) if workers == 1 else LocalPool(roots, workers)


# --- one search -----------------------------------------------------------------------------------

@dataclass
class Search:
    """One Optuna study over a set of clips: its trials and the best setting."""

    label: str
    clips: list[int]
    trials: list[dict] = field(default_factory=list)
    best: dict[str, Any] | None = None
    best_score: Score | None = None
    study: Any = None
    interrupted: bool = False


def search(pool, objective: str, knobs, start: Params, clips: list[int], trials: int, seed: int,
           min_recall: float | None, label: str, progress: Callable[[str], None]) -> Search:
    """Up to ``trials`` settings tried on ``clips``; Ctrl-C ends it with the best so far."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dists = distributions(knobs)
    sampler = optuna.samplers.TPESampler(seed=seed, constant_liar=True, multivariate=True,
                                         n_startup_trials=min(10, max(trials // 5, 1)))
    study = optuna.create_study(direction="maximize", sampler=sampler)
    for first in starts(start, knobs):
        study.enqueue_trial(first)
    out = Search(label, clips, study=study)
    begun = time.monotonic()
    start_dict = start.to_dict()
    asked_so_far = 0

    def ask_batch():
        nonlocal asked_so_far
        batch = [study.ask(dists) for _ in range(min(BATCH, trials - asked_so_far))]
        asked_so_far += len(batch)
        return batch, pool.submit([(t.params, start_dict, clips, objective) for t in batch])

    try:
        # Two batches in flight: the next is asked (the sampler's own time, ~50 ms a trial with
        # 200 behind it) while the workers run this one. The order of asks and tells is the
        # same for any pool, so a seed still gives one fit.
        pending = [ask_batch()]
        while pending:
            if asked_so_far < trials:
                pending.append(ask_batch())
            asked, results = pending.pop(0)
            for t, raw in zip(asked, results()):
                s = score(objective, raw, min_recall)
                study.tell(t, s.value)
                out.trials.append({"number": len(out.trials), "params": dict(t.params), "value": round(s.value, 6),
                                   "score": s.headline, **s.detail})
                if out.best_score is None or s.value > out.best_score.value:
                    out.best, out.best_score = dict(t.params), s
            progress(f"fit: {label}: trial {len(out.trials)}/{trials}, best {_headline(objective, out.best_score)}, "
                     f"{time.monotonic() - begun:.0f} s")
    except KeyboardInterrupt:
        out.interrupted = True
    return out


def _headline(objective: str, s: Score | None) -> str:
    if s is None:
        return "-"
    if objective == "sentences":
        return f"{s.detail['correct']}/{s.detail['clips']} clips correct"
    text = f"balanced accuracy {s.headline:.3f} (recall {s.detail['recall']:.3f})"
    return text if s.detail["meets_min_recall"] else text + " below --min-recall"


# --- the whole fit: final search, folds, baseline ---------------------------------------------------

def folds_of(clips: list[int], k: int, seed: int) -> list[list[int]]:
    import numpy as np
    order = np.random.default_rng(seed).permutation(clips).tolist()
    return [sorted(order[i::k]) for i in range(k)]


def fit(roots: Path | Sequence[Path], objective: str, out: Path, *, names: Sequence[str] = (), preset: str = "paper",
        base: Params | None = None, trials: int = 200, folds: int = 5, seed: int = 0,
        min_recall: float | None = None, engine: str = "local", workers: int = 1,
        address: str | None = None, progress: Callable[[str], None] | None = None) -> dict:
    """Fit, cross-validate, write ``out``; returns fit.json's content."""
    if objective not in OBJECTIVES:
        raise UserError(f"--objective {objective}: expected one of {', '.join(OBJECTIVES)}")
    progress = progress or _stderr_progress()
    knobs = space(names)
    start = base or params_mod.preset(preset)
    roots = [str(roots)] if isinstance(roots, (str, Path)) else [str(r) for r in roots]
    clips = load_clips(roots)
    chosen = clips_for(objective, clips)
    need = "truth.json" if objective == "sentences" else "contact.json"
    if not chosen:
        raise UserError(f"{' '.join(roots)}: no clip folder with a {need}: nothing to fit the {objective} objective to")
    if folds < 2 or folds > len(chosen):
        raise UserError(f"--folds {folds}: expected 2 to {len(chosen)} (the clips with a {need})")
    names_of = [clips[i].name for i in chosen]
    report: dict[str, Any] = {"objective": objective, "min_recall": min_recall, "preset": preset, "seed": seed,
                              "trials_per_search": trials, "searched": [f.name for f in knobs],
                              "clips": names_of, "status": "running"}
    pool = make_pool(roots, engine, workers, address, clips)
    try:
        final = search(pool, objective, knobs, start, chosen, trials, seed, min_recall, "all clips", progress)
        if final.best is None:
            raise KeyboardInterrupt
        best = params_of(final.best, start)
        (baseline_raw,) = pool.map([({}, start.to_dict(), chosen, objective)])
        report.update(params=best.to_dict(), in_sample=_entry(final.best_score),
                      baseline={"in_sample": _entry(score(objective, baseline_raw, min_recall)), "cv": None},
                      trials=final.trials, importance=_importance(final.study),
                      changed=_changes(start, best))
        report["status"] = "interrupted" if final.interrupted else "cross-validating"
        _write(out, report, best, final)
        if final.interrupted:
            raise KeyboardInterrupt
        fold_rows, baseline_rows = [], []
        for k, test in enumerate(folds_of(chosen, folds, seed)):
            train = [i for i in chosen if i not in test]
            s = search(pool, objective, knobs, start, train, trials, seed + 1 + k, min_recall,
                       f"fold {k + 1}/{folds}", progress)
            if s.best is None:
                raise KeyboardInterrupt
            held_raw, base_raw = pool.map([(s.best, start.to_dict(), test, objective),
                                           ({}, start.to_dict(), test, objective)])
            fold_rows.append({"fold": k + 1, "test": [clips[i].name for i in test],
                              "train_score": s.best_score.headline, **_entry(score(objective, held_raw, min_recall))})
            baseline_rows.append(_entry(score(objective, base_raw, min_recall)))
            report["cv"] = _cv(fold_rows)
            report["baseline"]["cv"] = _cv(baseline_rows)
            _write(out, report, best, final)
            if s.interrupted:
                raise KeyboardInterrupt
        report["status"] = "done"
        _write(out, report, best, final)
        return report
    except KeyboardInterrupt:   # what is known so far stays in ``out``; the caller says so
        report["status"] = "interrupted"
        if "params" in report:
            _write(out, report, params_of(final.best, start), final)
        raise
    finally:
        pool.close()


def _entry(s: Score) -> dict:
    return {"score": round(s.headline, 4), **s.detail}


def _cv(rows: list[dict]) -> dict:
    import numpy as np
    scores = np.array([r["score"] for r in rows], dtype=float)
    return {"mean": round(float(scores.mean()), 4), "std": round(float(scores.std(ddof=1)) if len(scores) > 1 else 0.0, 4),
            "folds": rows}


def _changes(a: Params, b: Params) -> list[dict]:
    return [{"name": f.name, "from": getattr(a, f.name), "to": getattr(b, f.name)}
            for f in params_mod.fields() if getattr(a, f.name) != getattr(b, f.name)]


def _importance(study) -> dict[str, float]:
    """Which knobs mattered (Optuna's PED-ANOVA importance, no scikit-learn needed); empty when it cannot say."""
    import warnings

    import optuna
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            values = optuna.importance.get_param_importances(study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
    except (RuntimeError, ValueError, ZeroDivisionError, ImportError):
        return {}
    return {k: round(float(v), 4) for k, v in values.items()}


# --- outputs -------------------------------------------------------------------------------------------

def _write(out: Path, report: dict, best: Params, final: Search) -> None:
    out.mkdir(parents=True, exist_ok=True)
    best.save_toml(out / "params.toml")
    write_text_atomic(out / "fit.json", json.dumps(report, indent=1, default=str) + "\n")
    write_text_atomic(out / "fit.md", markdown(report))
    write_bytes_atomic(out / "fit.png", plot_png(report))


def _fmt(objective: str, entry: dict | None) -> str:
    if not entry:
        return "—"
    if objective == "sentences":
        return f"{entry['correct']}/{entry['clips']} clips correct ({entry['score']:.3f})"
    return (f"balanced accuracy {entry['balanced_accuracy']:.3f} (recall {entry['recall']:.3f}, "
            f"specificity {entry['specificity']:.3f})")


def _cv_text(cv: dict | None) -> str:
    if not cv:
        return "—"
    return f"{cv['mean']:.3f} ± {cv['std']:.3f} over {len(cv['folds'])} folds"


def markdown(report: dict) -> str:
    obj = report["objective"]
    lines = [f"# collabviz fit — {obj}" + (f", recall ≥ {report['min_recall']}" if report.get("min_recall") else ""),
             "", f"status: {report['status']}; {len(report['clips'])} clips; {report['trials_per_search']} trials "
             f"per search from the `{report['preset']}` preset (seed {report['seed']})", "",
             "| | in sample | held out (cross-validation) |", "|---|---|---|",
             f"| fitted | {_fmt(obj, report.get('in_sample'))} | {_cv_text(report.get('cv'))} |",
             f"| `{report['preset']}` | {_fmt(obj, report.get('baseline', {}).get('in_sample'))} | "
             f"{_cv_text(report.get('baseline', {}).get('cv'))} |", ""]
    n = len(report["clips"])
    if n < 20:
        lines += [f"**{n} clips are too few for the held-out figure to mean much**: each fold tests on "
                  f"{max(n // max(len((report.get('cv') or {}).get('folds', [])) or 1, 1), 1)} clip(s), and the "
                  "spread above shows how far one fold is from another.", ""]
    lines += ["The held-out figure is what to expect on clips like these that nobody fitted on; the "
              "in-sample one is optimistic by construction. Each search also tries the named presets first: "
              "a preset tuned by hand on these very clips (as `contact` was on the 32 Something-Else videos) "
              "makes the held-out figure optimistic too.", "", "## What changed", ""]
    lines += [f"- `{c['name']}`: {c['from']} → {c['to']}" for c in report.get("changed", [])] or ["- nothing"]
    if report.get("importance"):
        lines += ["", "## Knobs that mattered (PED-ANOVA importance over the final search's trials)", ""]
        lines += [f"- `{k}`: {v:.2f}" for k, v in list(report["importance"].items())[:8]]
    wrong = (report.get("in_sample") or {}).get("wrong")
    if wrong is not None:
        lines += ["", "## Clips still wrong with the fitted settings", ""] + ([f"- {w}" for w in wrong] or ["- none"])
    if report.get("cv"):
        lines += ["", "## Folds", "", "| fold | test clips | train score | held-out score |", "|---|---|---|---|"]
        lines += [f"| {r['fold']} | {len(r['test'])} | {r['train_score']:.3f} | {r['score']:.3f} |"
                  for r in report["cv"]["folds"]]
    return "\n".join(lines) + "\n"


def plot_png(report: dict, size: tuple[int, int] = (900, 420)) -> bytes:
    """Score of every trial of the final search and the best so far; right: each fold's held-out score."""
    import cv2
    import numpy as np
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    values = [t["score"] for t in report.get("trials", [])]
    left, right, top, bottom = 60, w - 200, 30, h - 50
    cv2.putText(img, f"fit ({report['objective']}): score per trial, best so far", (left, 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (right, bottom), (0, 0, 0), 1)
    lo = min(values + [0.0]) if values else 0.0
    hi = max(values + [1.0]) if values else 1.0

    def y(v: float) -> int:
        return int(bottom - (v - lo) / ((hi - lo) or 1.0) * (bottom - top))
    for v in (lo, (lo + hi) / 2, hi):
        cv2.putText(img, f"{v:.2f}", (10, y(v) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1, cv2.LINE_AA)
    if values:
        xs = np.linspace(left + 2, right - 2, len(values)).astype(int)
        for x, v in zip(xs, values):
            cv2.circle(img, (int(x), y(v)), 2, (200, 150, 120), -1)
        best = np.maximum.accumulate(np.array(values))
        pts = np.stack([xs, [y(v) for v in best]], axis=1).astype(np.int32)
        cv2.polylines(img, [pts], False, (40, 90, 200), 2, cv2.LINE_AA)
        cv2.putText(img, f"trials: {len(values)}", (left, h - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                    cv2.LINE_AA)
    cv = report.get("cv")
    cv2.putText(img, "held out, per fold", (right + 20, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    if cv:
        for i, r in enumerate(cv["folds"]):
            x = right + 30 + i * 30
            cv2.rectangle(img, (x, y(r["score"])), (x + 20, bottom), (90, 160, 90), -1)
        cv2.line(img, (right + 20, y(cv["mean"])), (w - 10, y(cv["mean"])), (0, 0, 0), 1)
        cv2.putText(img, f"{cv['mean']:.3f} +- {cv['std']:.3f}", (right + 20, h - 20), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45, (0, 0, 0), 1, cv2.LINE_AA)
    ok, data = cv2.imencode(".png", img)
    return data.tobytes()


def _stderr_progress() -> Callable[[str], None]:
    tty = sys.stderr.isatty()
    last = [0.0]

    def show(line: str) -> None:
        now = time.monotonic()
        if tty:
            print("\r" + line[:150].ljust(150), end="", file=sys.stderr, flush=True)
        elif now - last[0] >= 5:
            print(line, file=sys.stderr, flush=True)
            last[0] = now
    return show


__all__ = ["OBJECTIVES", "Score", "distributions", "fit", "folds_of", "load_clips", "score", "space"]
