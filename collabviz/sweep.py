"""Parameter sweeps: how the verdict of one clip, or of a whole set of clips,
changes along each parameter's range.

``collabviz sweep DIR|CLIP --param NAME [--values ...|--range LO:HI:N]`` runs
the pipeline over every clip with truth for every value (one parameter, or the
grid of two) and reports, per value, how many clips are correct and which,
sentence precision and recall, the best values, and what fixes and breaks
what; ``--out`` writes a PNG plot (drawn with OpenCV), JSON and Markdown.
The tuning panel's bands (``bands.py``) use ``clip_bands``/``set_bands``.

What it scores (the *objective*, ``choose_objective``): the clips' sentence truth
(``truth.json``) when any clip has it, and only the clips that have it (a clip
without sentence truth does not "expect no sentences"); else their contact truth
(``contact.json``, e.g. imported Something-Else clips), scored as ``eval``'s
contact block does, the best values being those of the highest balanced accuracy.

Names, types and valid ranges all come from ``pipeline.Params`` metadata: a
value is checked by building the Params it makes.

Why it is fast enough to be exhaustive (a 30-value sweep of 12 clips, or a
band for every slider of a clip, in well under a second):

* A verdict depends only on the sentences' tokens, never on their parse
  trees, so sweeps stop before nltk (about 1 ms a sentence).
* Each stage is memoised on what it actually *read* in that call, recorded
  by tracing proxies, not listed by hand: the Params fields, and (Alg. 2 and
  the scoring) the pairing's arrays, by content. A stage is a pure function,
  so equal values of everything it read mean the same path through it and
  the same output. Sweeping q1 runs Alg. 1 once, not per value; sweeping
  ``grammar`` runs nothing at all; the many K1 or threshold values that keep
  the same pairs (whatever the raw distances) share one Alg. 2 and scoring.
* Clips are split across both cores (forked workers, when no other thread runs).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import math
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

import pipeline
from pipeline import Params, ParamsError
from pipeline import params as params_mod
from pipeline.interactions import find_interactions
from pipeline.pairing import pair
from pipeline.result import Result
from pipeline.sentences import build_sentences

from . import contact_eval
from .evaluate import OBJECTIVES, ClipScore, clip_dirs, score_clip, summarise
from .truth import Truth

SENTENCES, CONTACT = OBJECTIVES

MAX_GRID_POINTS = 20_000
#: grid points × clips: pipeline runs of one sweep (a 141×141 grid over 12 clips ran 416 s and 5.7 GB)
MAX_RUNS = 100_000
FORK_WORK = 100_000  # frames × points from which a sweep is split over both cores


# --- axes: which values of which parameter ----------------------------------

@dataclass(frozen=True)
class Axis:
    """One swept parameter and its values, in sweep order."""

    name: str
    values: tuple


def field(name: str) -> dataclasses.Field:
    known = {f.name: f for f in params_mod.fields()}
    if name not in known:
        raise ParamsError(f"--param {name}: unknown parameter; known: {', '.join(known)}")
    return known[name]


def slider_values(f: dataclasses.Field, max_frames: int | None = None) -> tuple:
    """Every value the panel's control for ``f`` can take: the choices, or
    min..max by step. A frame count above the clip's length behaves exactly
    like length + 1 (no run is that long), so with ``max_frames`` such ranges
    stop there."""
    meta = f.metadata
    if meta["choices"]:
        return tuple(meta["choices"])
    lo, hi, step = meta["min"], meta["max"], meta["step"]
    if meta["unit"] == "frames" and max_frames is not None:
        hi = min(hi, max_frames + 1)
    n = int(round((hi - lo) / step)) + 1
    if isinstance(f.default, int):
        return tuple(int(lo + i * step) for i in range(n))
    digits = _decimals(step)
    return tuple(round(lo + i * step, digits) for i in range(n))


def _decimals(step: float) -> int:
    return max(0, -math.floor(math.log10(step)) + 1) if step < 1 else 0


def axis(name: str, values: str | None = None, range_: str | None = None,
         max_frames: int | None = None) -> Axis:
    """An axis from the command line's ``--values V1,V2`` or ``--range LO:HI:N``
    (default: the panel slider's whole range). Bad values raise ParamsError."""
    f = field(name)
    if values is not None and range_ is not None:
        raise ParamsError(f"--param {name}: give --values or --range, not both")
    if values is not None:
        raw = [v.strip() for v in values.split(",") if v.strip()]
        if not raw:
            raise ParamsError(f"--param {name}: --values is empty")
        if len(raw) > MAX_GRID_POINTS:
            raise ParamsError(f"--param {name}: {len(raw)} values (at most {MAX_GRID_POINTS})")
        out = [_checked(f, v, "--values") for v in raw]
    elif range_ is not None:
        out = _range(f, range_)
    else:
        out = list(slider_values(f, max_frames))
    return Axis(name, tuple(dict.fromkeys(out)))


def _checked(f: dataclasses.Field, value: Any, flag: str) -> Any:
    try:
        v = params_mod.coerce(f, value)
        params_mod.check_value(f, v)
    except ParamsError as exc:
        raise ParamsError(f"{flag} for {f.name}: {exc}") from None
    return v


def _range(f: dataclasses.Field, text: str) -> list:
    if f.metadata["choices"]:
        raise ParamsError(f"--range for {f.name}: it takes one of {', '.join(f.metadata['choices'])}; "
                          f"use --values")
    parts = text.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise ParamsError(f"--range for {f.name}: expected LO:HI:N (e.g. 0:0.1:30), got {text!r}") from None
    if n < 1 or (n == 1 and lo != hi):
        raise ParamsError(f"--range for {f.name}: N must be >= 2 (or 1 with LO = HI), got {n}")
    if n > MAX_GRID_POINTS:  # refused before a value is made (1e9 values are 8 GB)
        raise ParamsError(f"--range for {f.name}: {n} values (at most {MAX_GRID_POINTS})")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParamsError(f"--range for {f.name}: LO and HI must be finite numbers, got {text!r}")
    with np.errstate(over="ignore", invalid="ignore"):   # ±1e308: the field's range check refuses them
        raw = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        raw = np.round(raw) if isinstance(f.default, int) else np.round(raw, 10)
    return [_checked(f, v.item(), "--range") for v in raw]


def points(axes: Sequence[Axis], base: Params) -> list[Params]:
    """The Params of every point of the grid (first axis slowest)."""
    out = []
    for combo in itertools.product(*(a.values for a in axes)):
        changes = {a.name: v for a, v in zip(axes, combo)}
        out.append(base.replace(**changes))
    return out


# --- one clip, memoised by what each stage read ----------------------------

class _Reads:
    """A stand-in for a stage's input (its Params, or the previous stage's
    output) that records which fields the stage reads."""

    def __init__(self, target):
        self._target = target
        self._names: set[str] = set()

    def __getattr__(self, name: str):
        self._names.add(name)
        return getattr(self._target, name)


class _Upstream:
    """A stage's output as the next stage's key: a digest per field, made
    when a downstream stage is first seen to read that field."""

    def __init__(self, value):
        self.value = value
        self._digests: dict[str, bytes] = {}

    def digest(self, name: str) -> bytes:
        if name not in self._digests:
            data = np.ascontiguousarray(getattr(self.value, name))
            self._digests[name] = hashlib.blake2b(data.data, digest_size=16).digest()
        return self._digests[name]


class _Memo:
    """Outputs of one pure stage, keyed by the values of the parameter fields
    and the (digests of the) upstream fields that the call read. One table per
    distinct pair of read-sets (a few at most)."""

    def __init__(self):
        self._tables: dict[tuple, dict] = {}

    def get(self, params: Params, upstream: _Upstream | None, compute: Callable[[Any, Any], Any]):
        for (names, fields), table in self._tables.items():
            hit = table.get(self._key(params, upstream, names, fields), _MISSING)
            if hit is not _MISSING:
                return hit
        p_reads = _Reads(params)
        u_reads = _Reads(upstream.value) if upstream is not None else None
        out = compute(p_reads, u_reads)
        names = tuple(sorted(p_reads._names))
        fields = tuple(sorted(u_reads._names)) if u_reads is not None else ()
        table = self._tables.setdefault((names, fields), {})
        if len(table) > 20_000:  # a long tuning session: forget, do not grow without bound
            table.clear()
        table[self._key(params, upstream, names, fields)] = out
        return out

    @staticmethod
    def _key(params, upstream, names, fields) -> tuple:
        return (tuple(getattr(params, n) for n in names),
                tuple(upstream.digest(f) for f in fields) if upstream is not None else ())


_MISSING = object()


@dataclass
class ClipEvaluator:
    """One clip: its sentences, and its verdict when it has truth, at any
    Params, without parsing, memoised stage by stage (see the module docstring)."""

    name: str
    detections: pipeline.Detections
    truth: dict | None
    model: pipeline.ActionModel
    clip_set: str = ""
    contact: dict | None = None   # parsed contact.json (contact_eval.parse_contact), if the clip has one

    def __post_init__(self):
        self._aligned = self.model.aligned(self.detections.labels)
        self._truth = self.truth if self.truth is not None else Truth(self.name, ())  # parsed once, not per score
        self._pairings = _Memo()
        self._scores = _Memo()
        self._contact_scores = _Memo()
        self.runs = 0        # how many times Alg. 1 actually ran

    def has_truth(self, objective: str) -> bool:
        return (self.truth if objective == SENTENCES else self.contact) is not None

    @property
    def frames(self) -> int:
        return self.detections.num_frames

    def score(self, params: Params) -> ClipScore:
        pairing = self._pairings.get(params, None, self._pair)
        return self._scores.get(params, pairing, self._finish)

    def contact_score(self, params: Params) -> dict:
        """The clip's contact counts and timing (``contact_eval.score_pairing``): Alg. 1 only."""
        pairing = self._pairings.get(params, None, self._pair)
        return self._contact_scores.get(params, pairing, self._contact)

    def _contact(self, _params, pairing) -> dict:
        return contact_eval.score_pairing(self.name, self.contact, self.detections, pairing)

    def _pair(self, params, _none) -> _Upstream:
        self.runs += 1
        return _Upstream(pair(self.detections, params))

    def _finish(self, params, pairing) -> ClipScore:
        """Alg. 2 and the verdict; ``pairing`` records which of its arrays are read."""
        det = self.detections
        interactions = find_interactions(det, pairing, params)
        sentences = build_sentences(det, pairing, self._aligned, interactions)
        return score_clip(self._truth, Result(params, det, pairing, interactions, sentences, self.model))


def load_clips(target: Path, model: pipeline.ActionModel | None = None) -> list[ClipEvaluator]:
    """Every clip with truth (sentences or contact) at or below ``target`` (a clip
    directory or a directory of clips); the clip set is the folder holding the clip."""
    from .clip import open_clip
    from .errors import UserError
    from .truth import FILENAME
    target = Path(target)
    model = model or pipeline.ActionModel.default()
    if (target / "detections.json").exists() and any((target / f).exists() for f in (FILENAME, contact_eval.FILE)):
        dirs, root = [target], target.parent
    elif target.is_dir():
        dirs, root = clip_dirs(target), target
    else:
        raise UserError(f"{target}: not a clip directory or a directory of clips")
    if not dirs:
        raise UserError(f"{target}: no clip directories (detections.json + truth.json or contact.json) "
                        f"at or below it")
    out = []
    for d in dirs:
        clip = open_clip(d)
        parent = d.parent.relative_to(root) if d.parent != root else Path(root.name or ".")
        contact = d / contact_eval.FILE
        out.append(ClipEvaluator(d.name, clip.detections, clip.truth, model, str(parent),
                                 contact_eval.load_contact(contact) if contact.exists() else None))
    return out


def choose_objective(evaluators: Sequence[ClipEvaluator], wanted: str | None = None) -> str:
    """What a sweep scores: ``wanted`` (``--objective``), else sentences when any clip
    has sentence truth, else contact. Raises ParamsError when no clip has its truth."""
    if wanted is None:
        wanted = SENTENCES if any(ev.has_truth(SENTENCES) for ev in evaluators) else CONTACT
    if wanted not in OBJECTIVES:
        raise ParamsError(f"--objective: expected one of {', '.join(OBJECTIVES)}, got {wanted!r}")
    if not any(ev.has_truth(wanted) for ev in evaluators):
        raise ParamsError(f"--objective {wanted}: no clip has {_TRUTH_FILE[wanted]}")
    return wanted


_TRUTH_FILE = {SENTENCES: "sentence truth (truth.json)", CONTACT: "contact truth (contact.json)"}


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


_SCORER = {SENTENCES: ClipEvaluator.score, CONTACT: ClipEvaluator.contact_score}


def _score_group(evaluators: Sequence[ClipEvaluator], grid: Sequence[Params],
                 objective: str = SENTENCES) -> list[list]:
    scorer = _SCORER[objective]
    return [[scorer(ev, p) for p in grid] for ev in evaluators]


_FORKED: tuple | None = None  # what forked workers inherit: (evaluators, grid, objective)


def _forked_group(indices: list[int]) -> list[list]:
    evaluators, grid, objective = _FORKED
    return _score_group([evaluators[i] for i in indices], grid, objective)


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


def score_grid(evaluators: Sequence[ClipEvaluator], grid: Sequence[Params],
               jobs: int | None = None, objective: str = SENTENCES) -> list[list]:
    """``scores[clip][point]``: ClipScores, or contact score dicts (``objective``).
    Forks one worker per core when it pays and is safe (fork with other threads
    running is not: then it runs here). By
    default it pays from ``FORK_WORK`` frame-points (about half a second of
    work): below that, starting the workers costs what the second core saves."""
    global _FORKED
    work = sum(ev.frames for ev in evaluators) * len(grid)
    if jobs is None:
        jobs = workers() if work >= FORK_WORK else 1
    if jobs < 2 or len(evaluators) < 2 or threading.active_count() > 1:
        return _score_group(evaluators, grid, objective)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    groups = _groups(evaluators, jobs)
    _FORKED = (list(evaluators), list(grid), objective)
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
    scores = score_grid(evaluators, grid, jobs, objective)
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


# --- fixes and breaks ------------------------------------------------------

@dataclass(frozen=True)
class Change:
    """A clip wrong at the base values and the values that fix it, and which
    clips correct at the base those values break."""

    clip: str
    fixed_by: tuple[dict, ...]
    breaks: dict[str, int]   # clip -> at how many of the fixing values it breaks


def changes(s: Sweep) -> list[Change]:
    """Per clip wrong at the base (sentences; a contact score has no right or wrong)."""
    base = s.base_point
    if base is None or s.objective != SENTENCES:
        return []
    out = []
    for clip, ok in base.clips.items():
        if ok:
            continue
        fixing = [p for p in s.points if p.clips[clip]]
        broken: dict[str, int] = {}
        for p in fixing:
            for other, was in base.clips.items():
                if was and not p.clips[other]:
                    broken[other] = broken.get(other, 0) + 1
        out.append(Change(clip, tuple(p.values for p in fixing), broken))
    return out


# --- per-slider bands for the panel ----------------------------------------

@dataclass(frozen=True)
class Band:
    """One parameter's values (others fixed) and, per value, the clip's verdict
    and which of the current sentences exist; or, over a set of clips, how many
    are correct. ``hi`` is the slider's maximum (frame counts stop early)."""

    param: str
    values: tuple
    hi: Any
    current: Any
    correct: tuple[bool, ...] = ()
    sentences: dict[str, tuple[bool, ...]] = dataclasses.field(default_factory=dict)
    clips_correct: tuple[int, ...] = ()
    clips_total: int = 0


class Cancelled(Exception):
    """A newer change made this sweep pointless."""


def _sweepable(names: Iterable[str] | None) -> list[dataclasses.Field]:
    fields = params_mod.fields()
    wanted = set(names) if names is not None else None
    return [f for f in fields if wanted is None or f.name in wanted]


def clip_bands(ev: ClipEvaluator, params: Params, names: Iterable[str] | None = None,
               cancelled: Callable[[], bool] = lambda: False) -> dict[str, Band]:
    """For each parameter, its slider range with the others at ``params``:
    where the clip's verdict is correct, and where each sentence generated at
    ``params`` is generated."""
    current = [" ".join(t) for t in ev.score(params).generated]
    out = {}
    for f in _sweepable(names):
        values = slider_values(f, ev.frames)
        correct, present = [], {s: [] for s in current}
        for v in values:
            if cancelled():
                raise Cancelled
            score = ev.score(params.replace(**{f.name: v}))
            correct.append(score.correct)
            texts = {" ".join(t) for t in score.generated}
            for s in current:
                present[s].append(s in texts)
        out[f.name] = Band(f.name, values, _slider_max(f), getattr(params, f.name),
                           tuple(correct) if ev.truth is not None else (),
                           {s: tuple(m) for s, m in present.items()})
    return out


def set_bands(evaluators: Sequence[ClipEvaluator], params: Params, names: Iterable[str] | None = None,
              cancelled: Callable[[], bool] = lambda: False) -> dict[str, Band]:
    """For each parameter along its slider range (others at ``params``): how
    many of the clips are correct."""
    frames = max((ev.frames for ev in evaluators), default=None)
    out = {}
    for f in _sweepable(names):
        values = slider_values(f, frames)
        counts = []
        for v in values:
            p = params.replace(**{f.name: v})
            n = 0
            for ev in evaluators:
                if cancelled():
                    raise Cancelled
                n += ev.score(p).correct
            counts.append(n)
        out[f.name] = Band(f.name, values, _slider_max(f), getattr(params, f.name),
                           clips_correct=tuple(counts), clips_total=len(evaluators))
    return out


def _slider_max(f: dataclasses.Field):
    return f.metadata["choices"][-1] if f.metadata["choices"] else f.metadata["max"]


def intervals(values: Sequence, mask: Sequence[bool]) -> list[tuple[Any, Any]]:
    """Runs of consecutive values where ``mask`` holds, as (first, last)."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((values[start], values[i - 1]))
            start = None
    if start is not None:
        out.append((values[start], values[-1]))
    return out


def describe(runs: list[tuple[Any, Any]], hi: Any = None, last: Any = None) -> str:
    """``0–0.015, 0.3`` style text; a run that reaches the last computed value
    of a frame-count range extends to the slider's maximum."""
    if not runs:
        return "nowhere"
    parts = []
    for a, b in runs:
        if hi is not None and b == last and b != hi and not isinstance(b, str):
            b = hi
        parts.append(format_value(a) if a == b else f"{format_value(a)}–{format_value(b)}")
    return ", ".join(parts)


def format_value(v: Any) -> str:
    """A parameter value as people read it (``0.02``, not ``0.020000``)."""
    return f"{v:g}" if isinstance(v, float) else str(v)


def band_range(band: Band, mask: Sequence[bool]) -> str:
    """Where along ``band``'s values ``mask`` holds, as text (the panel and the recording alike)."""
    return describe(intervals(band.values, mask), band.hi, band.values[-1])


# --- output -----------------------------------------------------------------

def _groups_of_points(s: Sweep) -> list[tuple[list, tuple]]:
    """Consecutive points (one-parameter sweeps) with the same outcome merged."""
    out: list[tuple[list, tuple]] = []
    for p in s.points:
        key = p.outcome
        if out and out[-1][1] == key and len(s.axes) == 1:
            out[-1][0].append(p)
        else:
            out.append(([p], key))
    return out


def _values_text(s: Sweep, pts: list[Point]) -> str:
    if len(s.axes) == 1:
        a = s.axes[0].name
        lo, hi = pts[0].values[a], pts[-1].values[a]
        return format_value(lo) if lo == hi else f"{format_value(lo)} – {format_value(hi)}"
    return ", ".join(f"{k}={format_value(v)}" for k, v in pts[0].values.items())


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f}%"


def _wrong_text(wrong: list[str], total: int) -> str:
    return "-" if not wrong else "all" if len(wrong) == total > 1 else ", ".join(wrong)


def objective_line(s: Sweep) -> str:
    """What the sweep scored, and which clips it left out."""
    if s.objective == SENTENCES:
        text = "objective: sentences (truth.json): clips correct, then sentence precision and recall"
    else:
        text = ("objective: contact (contact.json), as eval's contact block: balanced accuracy, then F1"
                + ("" if s.chosen else "; no clip has sentence truth (truth.json)"))
    if s.not_scored:
        shown = ", ".join(s.not_scored[:8]) + (f" and {len(s.not_scored) - 8} more" if len(s.not_scored) > 8 else "")
        text += f"; not scored, without {_TRUTH_FILE[s.objective]}: {shown}"
    return text


def _where(s: Sweep, pts: Sequence) -> str:
    """The values of some points: ``k1 = 3–7, 12`` on one axis, a list on a grid."""
    if len(s.axes) == 1:
        a = s.axes[0].name
        return f"{a} = " + describe(intervals([p.values[a] for p in s.points], [p in pts for p in s.points]))
    shown = "; ".join(_values_text(s, [p]) for p in pts[:8])
    return shown + (f" (and {len(pts) - 8} more)" if len(pts) > 8 else "")


def _params_text(values: dict) -> str:
    return ", ".join(f"{k} = {format_value(v)}" for k, v in values.items())


def report_lines(s: Sweep) -> list[str]:
    names = " × ".join(a.name for a in s.axes)
    n_clips = len(s.clip_sets)
    lines = [f"sweep of {names}: {len(s.points)} point(s) × {n_clips} clip(s) in {s.seconds:.2f} s",
             objective_line(s), ""]
    base = s.base_point
    base_key = None if base is None else base.values
    width = max([len(_values_text(s, g)) for g, _ in _groups_of_points(s)] + [12])
    contact = s.objective == CONTACT
    lines.append(f"{'values':<{width}}  " + ("balanced  recall  specificity     F1  onset err  offset err"
                                             if contact else "correct  precision  recall  wrong clips"))
    for pts, _ in _groups_of_points(s):
        p = pts[0]
        mark = "  <- base" if base_key is not None and any(q.values == base_key for q in pts) else ""
        if contact:
            b = p.block
            lines.append(f"{_values_text(s, pts):<{width}}  {_f3(b['balanced_accuracy']):>8}  {_f3(b['recall']):>6}  "
                         f"{_f3(b['specificity']):>11}  {_f3(b['f1']):>5}  {_num(b['onset_error']):>9}  "
                         f"{_num(b['offset_error']):>10}{mark}")
            continue
        wrong = [c for c, ok in p.clips.items() if not ok]
        lines.append(f"{_values_text(s, pts):<{width}}  {p.correct:>3}/{p.total:<3}  {_pct(p.precision):>9}  "
                     f"{_pct(p.recall):>6}  {_wrong_text(wrong, p.total)}{mark}")
    lines.append("")
    best = s.best()
    if contact:
        lines += _contact_summary(s, base, best)
        return lines
    if base is not None:
        lines.append(f"base ({_params_text(base.values)}): {base.correct}/{base.total} correct")
    if best:
        if len(s.axes) == 1:
            lines.append(f"best: {_where(s, best)}: {best[0].correct}/{best[0].total} correct, "
                         f"precision {_pct(best[0].precision)}, recall {_pct(best[0].recall)}")
        else:
            lines.append(f"best ({best[0].correct}/{best[0].total} correct): {_where(s, best)}")
    for c in changes(s):
        if not c.fixed_by:
            lines.append(f"{c.clip}: wrong at the base and at every value swept")
            continue
        fixing = [p for p in s.points if p.values in c.fixed_by]
        where = _where(s, fixing) if len(s.axes) == 1 else f"{len(c.fixed_by)} of {len(s.points)} points"
        broken = (", ".join(f"{k} ({n} of {len(c.fixed_by)})" if n < len(c.fixed_by) else k
                            for k, n in c.breaks.items()) or "nothing")
        lines.append(f"{c.clip}: fixed by {where}; those values break {broken}")
    return lines


def _contact_summary(s: Sweep, base: ContactPoint | None, best: list[ContactPoint]) -> list[str]:
    """The base, the best values, and the clips the best values make worse than the base."""
    lines = []

    def scores(p: ContactPoint) -> str:
        b = p.block
        return (f"balanced accuracy {_f3(b['balanced_accuracy'])}, recall {_f3(b['recall'])}, "
                f"specificity {_f3(b['specificity'])}, F1 {_f3(b['f1'])}")
    if base is not None:
        lines.append(f"base ({_params_text(base.values)}): {scores(base)}")
    if not best:
        return lines
    lines.append(f"best: {_where(s, best)}: {scores(best[0])}")
    if base is not None and best[0] is not base:
        before, after = base.clips, best[0].clips
        ba = {c: (before[c]["balanced_accuracy"], after[c]["balanced_accuracy"]) for c in before}
        known = {c: v for c, v in ba.items() if None not in v}
        worse = sorted((c for c, (x, y) in known.items() if y < x), key=lambda c: known[c][1] - known[c][0])
        better = [c for c, (x, y) in known.items() if y > x]
        shown = ", ".join(f"{c} ({_f3(known[c][0])} -> {_f3(known[c][1])})" for c in worse[:5])
        more = f" and {len(worse) - 5} more" if len(worse) > 5 else ""
        lines.append(f"at {_params_text(best[0].values)}, against the base: balanced accuracy up on "
                     f"{len(better)} clip(s), down on {len(worse)}" + (f": {shown}{more}" if worse else ""))
    return lines


def _f3(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:g}"


def markdown(s: Sweep) -> str:
    names = [a.name for a in s.axes]
    rows = [f"# collabviz sweep: {' × '.join(names)}", "", "```", *report_lines(s), "```", ""]
    if s.objective == CONTACT:
        rows += ["| " + " | ".join(names) + " | balanced accuracy | recall | specificity | F1 | onset err | "
                 "offset err |", "|" + "---|" * (len(names) + 6)]
        for p in s.points:
            b = p.block
            rows.append("| " + " | ".join(format_value(p.values[n]) for n in names)
                        + f" | {_f3(b['balanced_accuracy'])} | {_f3(b['recall'])} | {_f3(b['specificity'])} | "
                        f"{_f3(b['f1'])} | {_num(b['onset_error'])} | {_num(b['offset_error'])} |")
        return "\n".join(rows) + "\n"
    rows += ["| " + " | ".join(names) + " | correct | precision | recall | wrong clips |",
             "|" + "---|" * (len(names) + 4)]
    for p in s.points:
        wrong = ", ".join(c for c, ok in p.clips.items() if not ok) or "—"
        rows.append("| " + " | ".join(format_value(p.values[n]) for n in names)
                    + f" | {p.correct}/{p.total} | {_pct(p.precision)} | {_pct(p.recall)} | {wrong} |")
    return "\n".join(rows) + "\n"


# --- the plot (OpenCV: no plotting dependency) ------------------------------

COLOURS_BGR = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
               (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23)]


def plot_series(s: Sweep) -> tuple[str, list[tuple[str, list[float], list[float]]], list[str] | None]:
    """What the plot draws: x axis name, one (label, xs, ys) line per clip set (and
    all clips, when there are several sets; for a grid, per value of the second
    parameter), and tick labels for a choice parameter. ys: clips correct, or the
    balanced accuracy of contact (``y_axis``)."""
    a = s.axes[0]
    categorical = any(isinstance(v, str) for v in a.values)
    xpos = {v: float(i) if categorical else float(v) for i, v in enumerate(a.values)}
    sets = sorted(set(s.clip_sets.values()))
    series = []
    if len(s.axes) == 1:
        for name in sets + (["all clips"] if len(sets) > 1 else []):
            members = [c for c, cs in s.clip_sets.items() if name == "all clips" or cs == name]
            ys = [_contact_y(p.of(members)) if s.objective == CONTACT else float(sum(p.clips[c] for c in members))
                  for p in s.points]
            series.append((f"{name} ({len(members)} clips)", [xpos[p.values[a.name]] for p in s.points], ys))
    else:
        b = s.axes[1]
        for v in b.values:
            pts = [p for p in s.points if p.values[b.name] == v]
            series.append((f"{b.name} = {format_value(v)}", [xpos[p.values[a.name]] for p in pts],
                           [_contact_y(p.block) if s.objective == CONTACT else float(p.correct) for p in pts]))
    return a.name, series, ([str(v) for v in a.values] if categorical else None)


def _contact_y(block: dict) -> float:
    return block["balanced_accuracy"] or 0.0


def y_axis(s: Sweep) -> tuple[str, float, list[float]]:
    """The plot's y: its name, its top, its gridlines."""
    if s.objective == CONTACT:
        return "balanced accuracy", 1.0, [i / 5 for i in range(6)]
    total = max(len(s.clip_sets), 1)
    return "clips correct", float(total), [float(v) for v in range(0, total + 1, max(1, total // 6))]


def plot_png(s: Sweep, path: Path, size: tuple[int, int] = (960, 560)) -> Path:
    """Clips correct against the swept value, axes labelled, one line per clip set."""
    import cv2
    from pipeline.atomic import atomic_path
    xname, series, ticks = plot_series(s)
    W, H = size
    left, right, top, bottom = 80, 250, 50, 70
    img = np.full((H, W, 3), 255, np.uint8)
    xs = [x for _, sx, _ in series for x in sx]
    x0, x1 = min(xs), max(xs)
    if x1 == x0:
        x0, x1 = x0 - 0.5, x1 + 0.5
    yname, total, gridlines = y_axis(s)
    font = cv2.FONT_HERSHEY_SIMPLEX

    def px(x: float, y: float) -> tuple[int, int]:
        return (int(round(left + (x - x0) / (x1 - x0) * (W - left - right))),
                int(round(H - bottom - y / total * (H - top - bottom))))

    for yv in gridlines:
        p, q = px(x0, yv), px(x1, yv)
        cv2.line(img, p, q, (228, 228, 228), 1, cv2.LINE_AA)
        cv2.putText(img, f"{yv:g}", (left - 30, p[1] + 5), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    tick_values = list(range(len(ticks))) if ticks else list(np.linspace(x0, x1, 6))
    for i, xv in enumerate(tick_values):
        p = px(xv, 0)
        cv2.line(img, p, (p[0], p[1] + 5), (60, 60, 60), 1)
        text = ticks[i] if ticks else f"{xv:g}" if abs(xv) >= 1e-9 else "0"
        cv2.putText(img, text, (p[0] - 14, p[1] + 22), font, 0.45, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.line(img, px(x0, 0), px(x1, 0), (0, 0, 0), 1)
    cv2.line(img, px(x0, 0), px(x0, total), (0, 0, 0), 1)
    base = getattr(s.base, xname)
    if not isinstance(base, str) or ticks:
        bx = px(ticks.index(base) if ticks else base, 0)[0]
        cv2.line(img, (bx, top), (bx, H - bottom), (150, 150, 150), 1, cv2.LINE_AA)
        near_right = bx > W - right - 40
        cv2.putText(img, "base", (bx - 34 if near_right else bx + 4, top + 14), font, 0.4, (120, 120, 120), 1,
                    cv2.LINE_AA)
    cv2.putText(img, xname, (left + (W - left - right) // 2 - 5 * len(xname), H - 20), font, 0.55,
                (0, 0, 0), 1, cv2.LINE_AA)
    label = np.full((24, 200, 3), 255, np.uint8)
    cv2.putText(label, yname, (4, 17), font, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    rotated = cv2.rotate(label, cv2.ROTATE_90_COUNTERCLOCKWISE)
    y = top + (H - top - bottom) // 2 - 100
    img[y:y + 200, 8:32] = rotated
    cv2.putText(img, f"collabviz sweep: {' x '.join(a.name for a in s.axes)}", (left, 30), font, 0.6,
                (0, 0, 0), 1, cv2.LINE_AA)
    for k, (name, sx, sy) in enumerate(series):
        colour = COLOURS_BGR[k % len(COLOURS_BGR)]
        lift = (k - (len(series) - 1) / 2) * 3  # pixels: equal lines stay side by side, not hidden
        pts = np.array([(px(x, y)[0], px(x, y)[1] - lift) for x, y in zip(sx, sy)], np.int32)
        cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, tuple(int(c) for c in p), 3, colour, -1, cv2.LINE_AA)
        ly = top + 10 + 22 * k
        cv2.line(img, (W - right + 15, ly), (W - right + 40, ly), colour, 2, cv2.LINE_AA)
        cv2.putText(img, name[:28], (W - right + 46, ly + 5), font, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    path = Path(path)
    with atomic_path(path) as tmp:
        ok, data = cv2.imencode(".png", img)
        if not ok:
            raise OSError(f"{path}: could not encode the plot")
        Path(tmp).write_bytes(data.tobytes())
    return path
