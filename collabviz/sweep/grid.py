"""A sweep over many clips: every grid point scored on every clip with the
objective's truth, split over both cores (forked workers) when it pays."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

from pipeline import Params, ParamsError

from .. import contact_eval
from ..evaluate import summarise
from .axes import MAX_GRID_POINTS, Axis, points
from .evaluator import CONTACT, SENTENCES, ClipEvaluator, choose_objective

#: grid points × clips: pipeline runs of one sweep (a 141×141 grid over 12 clips ran 416 s and 5.7 GB)
MAX_RUNS = 100_000
FORK_WORK = 100_000  # frames × points from which a sweep is split over both cores


# --- sweeps over many clips ------------------------------------------------

@dataclass(frozen=True)
class Point:
    """One grid point scored on sentences: clips correct, sentence precision and recall."""

    values: dict[str, Any]
    correct: int
    total: int
    clips: dict[str, bool]
    precision: float | None
    recall: float | None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def rank(self) -> tuple:
        """What "best" maximises: clips correct, then precision, then recall."""
        return self.correct, self.precision or 0.0, self.recall or 0.0

    @property
    def outcome(self) -> tuple:
        """Equal for two points that score every clip alike."""
        return tuple(sorted(self.clips.items())), self.precision, self.recall


@dataclass(frozen=True)
class ContactPoint:
    """One grid point scored on contact truth: ``contact_eval.summarise`` of its clips'
    scores, the block ``eval`` reports (totals over all annotated frames, per clip)."""

    values: dict[str, Any]
    scores: tuple[dict, ...]     # contact_eval.score_pairing per clip

    @functools.cached_property
    def block(self) -> dict:
        return contact_eval.summarise(list(self.scores))

    def of(self, names: Iterable[str]) -> dict:
        """The block of some of the clips only (a clip set)."""
        wanted = set(names)
        return contact_eval.summarise([s for s in self.scores if s["name"] in wanted])

    @property
    def clips(self) -> dict[str, dict]:
        return {c["name"]: c for c in self.block["clips"]}

    def to_dict(self) -> dict:
        block = self.block
        return {"values": self.values, "contact": {k: v for k, v in block.items() if k != "clips"},
                "clips": {c["name"]: {k: v for k, v in c.items() if k != "name"} for c in block["clips"]}}

    @property
    def rank(self) -> tuple:
        """What "best" maximises: balanced accuracy (recall and specificity alike: with
        mostly-contact truth, "always in contact" has a high F1), then F1."""
        block = self.block
        return block["balanced_accuracy"] or 0.0, block["f1"] or 0.0

    @property
    def outcome(self) -> tuple:
        return tuple((s["name"], s["tp"], s["fp"], s["tn"], s["fn"], tuple(s["onsets"]), tuple(s["offsets"]))
                     for s in self.scores)


@dataclass(frozen=True)
class Sweep:
    axes: tuple[Axis, ...]
    base: Params
    points: tuple[Point | ContactPoint, ...]
    clip_sets: dict[str, str]          # clip name -> clip set, for the clips scored
    seconds: float = 0.0
    objective: str = SENTENCES         # what the points score (choose_objective)
    not_scored: tuple[str, ...] = ()   # clips without the objective's truth
    chosen: bool = False               # the objective was asked for (--objective), not inferred

    def to_json(self) -> dict:
        """The ``--json`` shape of issue 11, and what was scored: the objective (a
        contact point holds eval's contact block instead of clips correct) and the
        clips left out for want of its truth."""
        return {"params": [a.name for a in self.axes], "objective": self.objective,
                "not_scored": list(self.not_scored), "points": [p.to_dict() for p in self.points]}

    @property
    def base_point(self) -> Point | ContactPoint | None:
        base = {a.name: getattr(self.base, a.name) for a in self.axes}
        return next((p for p in self.points if p.values == base), None)

    def best(self) -> list[Point | ContactPoint]:
        """The points of the highest rank (``Point.rank``, ``ContactPoint.rank``)."""
        if not self.points:
            return []
        top = max(p.rank for p in self.points)
        return [p for p in self.points if p.rank == top]


def _score_group(evaluators: Sequence[ClipEvaluator], axes: Sequence[Axis], base: Params,
                 objective: str = SENTENCES) -> list[list]:
    """Each clip's scores at every point of the grid (``points`` order: first axis
    slowest), along the last axis at each value of the first (``ClipEvaluator.along``)."""
    *outer, last = axes
    rows = points(outer, base) if outer else [base]
    return [[s for row in rows for s in ev.along(row, last.name, last.values, objective)] for ev in evaluators]


_FORKED: tuple | None = None  # what forked workers inherit: (evaluators, axes, base, objective)


def _forked_group(indices: list[int]) -> list[list]:
    evaluators, axes, base, objective = _FORKED
    return _score_group([evaluators[i] for i in indices], axes, base, objective)


def _groups(evaluators: Sequence[ClipEvaluator], n: int) -> list[list[int]]:
    """Clip indices in ``n`` groups of about equal frames (whole clips per core
    keep each clip's memo on one core)."""
    groups: list[list[int]] = [[] for _ in range(n)]
    load = [0] * n
    for i in sorted(range(len(evaluators)), key=lambda i: -evaluators[i].frames):
        g = load.index(min(load))
        groups[g].append(i)
        load[g] += evaluators[i].frames
    return [g for g in groups if g]


def workers() -> int:
    try:
        return max(1, min(2, len(os.sched_getaffinity(0))))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, min(2, os.cpu_count() or 1))


def score_grid(evaluators: Sequence[ClipEvaluator], axes: Sequence[Axis], base: Params,
               jobs: int | None = None, objective: str = SENTENCES) -> list[list]:
    """``scores[clip][point]`` over the grid of ``axes`` about ``base`` (``points``
    order): ClipScores, or contact score dicts (``objective``).
    Forks one worker per core when it pays and is safe (fork with other threads
    running is not: then it runs here). By
    default it pays from ``FORK_WORK`` frame-points (about half a second of
    work): below that, starting the workers costs what the second core saves."""
    global _FORKED
    work = sum(ev.frames for ev in evaluators) * math.prod(len(a.values) for a in axes)
    if jobs is None:
        jobs = workers() if work >= FORK_WORK else 1
    if jobs < 2 or len(evaluators) < 2 or threading.active_count() > 1:
        return _score_group(evaluators, axes, base, objective)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    groups = _groups(evaluators, jobs)
    _FORKED = (list(evaluators), list(axes), base, objective)
    try:
        with ProcessPoolExecutor(len(groups), mp_context=multiprocessing.get_context("fork")) as pool:
            parts = list(pool.map(_forked_group, groups))
    finally:
        _FORKED = None
    out: list[list | None] = [None] * len(evaluators)
    for group, part in zip(groups, parts):
        for i, scores in zip(group, part):
            out[i] = scores
    return out  # type: ignore[return-value]


def sweep(evaluators: Sequence[ClipEvaluator], axes: Sequence[Axis], base: Params | None = None,
          jobs: int | None = None, objective: str | None = None) -> Sweep:
    """Every point of the grid scored on the clips that have the objective's truth
    (``choose_objective``: ``objective``, else sentences if any clip has them, else contact)."""
    base = base or Params()
    chosen = objective is not None
    objective = choose_objective(evaluators, objective)
    not_scored = tuple(ev.name for ev in evaluators if not ev.has_truth(objective))
    evaluators = [ev for ev in evaluators if ev.has_truth(objective)]
    if not 1 <= len(axes) <= 2:
        raise ParamsError("sweep one parameter or the grid of two")
    if len(axes) == 2 and axes[0].name == axes[1].name:
        raise ParamsError(f"--param {axes[0].name} given twice")
    size = math.prod(len(a.values) for a in axes)
    if size > MAX_GRID_POINTS:
        raise ParamsError(f"the grid has {size} points (at most {MAX_GRID_POINTS}); "
                          f"narrow it with --values or --range")
    if size * len(evaluators) > MAX_RUNS:
        raise ParamsError(f"the grid has {size} points over {len(evaluators)} clips: {size * len(evaluators)} "
                          f"runs (at most {MAX_RUNS}); narrow it with --values or --range")
    started = time.perf_counter()
    grid = points(axes, base)
    scores = score_grid(evaluators, axes, base, jobs, objective)
    out = []
    for j, p in enumerate(grid):
        column = [scores[i][j] for i in range(len(evaluators))]
        values = {a.name: getattr(p, a.name) for a in axes}
        if objective == CONTACT:
            out.append(ContactPoint(values, tuple(column)))
            continue
        summary = summarise(column, p)
        out.append(Point(values, summary["correct"], summary["total"], {s.name: s.correct for s in column},
                         summary["sentence_precision"], summary["sentence_recall"]))
    return Sweep(tuple(axes), base, tuple(out), {ev.name: ev.clip_set for ev in evaluators},
                 time.perf_counter() - started, objective, not_scored, chosen)


