"""One clip at any parameters, memoised stage by stage on what each stage read
(the package docstring says why that is exact), scored on its truth."""

from __future__ import annotations

import functools
import hashlib
import inspect
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

import pipeline
from pipeline import Params, ParamsError
from pipeline import breakpoints
from pipeline.memo import PairingMemo
from pipeline.pairing import pair

from .. import contact_eval
from ..evaluate import OBJECTIVES, ClipScore, clip_dirs, score_clip
from ..truth import Truth

SENTENCES, CONTACT = OBJECTIVES
#: cue configurations a clip's memo keeps: every value of the longest window slider and a few more;
#: together they keep at most as many cue values as the panel's memo (8 configurations x 2M
#: cells, 16 bytes a cell: ~256 MB a clip), so a long clip's bands cannot take gigabytes
CUE_CONFIGS, CUE_CELLS = 128, 8 * 2_000_000


# --- one clip, memoised by what each stage read ----------------------------

class _Reads:
    """A stand-in for a stage's input (its Params, or the previous stage's
    output) that records which fields the stage reads.

    A method or property of the input (``Pairing.label``, ``top_labels``) runs
    on the stand-in, so the fields *it* reads are recorded: a bound method has
    no content to key on (its digest was the address of a fresh object, so
    every call missed the memo)."""

    def __init__(self, target):
        self._target = target
        self._names: set[str] = set()

    def __getattr__(self, name: str):
        derived = _derived(type(self._target), name)
        if derived is not None:
            return derived(self)
        self._names.add(name)
        value = getattr(self._target, name)
        self.__dict__[name] = value   # recorded once: later reads skip this hook (a run reads a knob ~90 times)
        return value


@functools.cache
def _derived(cls: type, name: str) -> Callable[[_Reads], Any] | None:
    """How a ``_Reads`` over a ``cls`` computes attribute ``name`` from the fields it
    reads (a method, a property), or None for a field (recorded, read as it is)."""
    attr = inspect.getattr_static(cls, name, None)
    if isinstance(attr, property):
        return attr.fget
    if isinstance(attr, functools.cached_property):
        return attr.func
    if isinstance(attr, types.FunctionType):  # a method: bound to the stand-in
        return attr.__get__
    if isinstance(attr, (staticmethod, classmethod)):  # reads no field of the input
        return lambda reads: getattr(reads._target, name)
    return None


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


class Cancelled(Exception):
    """A newer change made this sweep pointless."""


def _groups(keys) -> list[list[int]]:
    """Indices of equal keys, each group in order, groups by their first index."""
    groups: dict = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    return list(groups.values())


def _current_first(group: list[int], values: Sequence, current) -> list[int]:
    """``group`` (indices into ``values`` of one class) with the index of ``current``
    first when it holds it: any member scores the class, and the knob's current value
    is the one ``params`` itself has already run (Alg. 1 and Alg. 2 both hit the memo;
    every slider has one such class, a sixth of a panel's band runs)."""
    for n, i in enumerate(group):
        if values[i] == current:
            return [i] + group[:n] + group[n + 1:] if n else group
    return group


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
        # round 1 and cue values across thresholds and K, and a cue's values at every
        # value of a window slider (``along``: tool_motion_window has 101)
        self._pairing_memo = PairingMemo(self.detections, cue_configs=CUE_CONFIGS, max_cells=CUE_CELLS // CUE_CONFIGS)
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

    def along(self, params: Params, name: str, values: Sequence, objective: str = SENTENCES,
              cancelled: Callable[[], bool] = lambda: False) -> list:
        """``score`` (or ``contact_score``) at ``params`` with knob ``name`` at each of
        ``values``, each class of values that give the same result (``pipeline.breakpoints``)
        scored once: a slider's hundred values are a handful of runs. Equal to scoring
        every value (``tests/test_sweep.py`` checks it on the sample clips)."""
        scorer = self.score if objective == SENTENCES else self.contact_score
        base = self._pairings.get(params, None, self._pair).value
        keys = breakpoints.pairing_keys(self.detections, params, base, name, values, self._pairing_memo)
        if keys is None:
            keys = range(len(values))
        out: list = [None] * len(values)
        current = getattr(params, name)
        for group in _groups(keys):
            if cancelled():
                raise Cancelled
            group = _current_first(group, values, current)
            first = params.replace(**{name: values[group[0]]})
            if objective == SENTENCES and breakpoints.read_by_alg2(name):  # Alg. 2 compares it too
                pairing = self._pairings.get(first, None, self._pair).value
                members = [values[i] for i in group]
                sub = _groups(breakpoints.found_keys(self.detections, pairing, first, name, members)
                              or range(len(group)))
                for part in sub:
                    part = _current_first(part, members, current)
                    score = scorer(first if part[0] == 0 else params.replace(**{name: values[group[part[0]]]}))
                    for i in part:
                        out[group[i]] = score
                continue
            score = scorer(first)
            for i in group:
                out[i] = score
        return out

    def _contact(self, _params, pairing) -> dict:
        return contact_eval.score_pairing(self.name, self.contact, self.detections, pairing)

    def _pair(self, params, _none) -> _Upstream:
        self.runs += 1
        return _Upstream(pair(self.detections, params, self._pairing_memo))

    def _finish(self, params, pairing) -> ClipScore:
        """The verdict: ``pipeline.run`` from the memoised pairing (``pairing`` records which
        of its arrays Alg. 2 reads), stopping before the parse (a verdict reads tokens only)."""
        result = pipeline.run(self.detections, params, self.model, pairer=lambda _det, _params: pairing,
                              parse=_unparsed, aligned=self._aligned)
        return score_clip(self._truth, result)


def _unparsed(s, *_stage_inputs):
    """The parse stage of a sweep: none (a verdict depends on the tokens only)."""
    return s


def load_clips(target: Path, model: pipeline.ActionModel | None = None) -> list[ClipEvaluator]:
    """Every clip with truth (sentences or contact) at or below ``target`` (a clip
    directory or a directory of clips); the clip set is the folder holding the clip."""
    from ..clip import open_clip
    from ..errors import UserError
    from ..truth import FILENAME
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
        raise ParamsError(f"--objective {wanted}: no clip has {TRUTH_FILES[wanted]}")
    return wanted


TRUTH_FILES = {SENTENCES: "sentence truth (truth.json)", CONTACT: "contact truth (contact.json)"}


