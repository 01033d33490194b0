"""Which values of one knob give the same result as which others, found from one run.

A sweep along one knob (the panel's bands, ``collabviz sweep``) asks for the
verdict at every value of a slider, a hundred values, while a 100-frame clip has
only a handful of different results along it: a threshold between two
consecutive distances that matter admits the same links, a K between two
consecutive run lengths keeps the same runs. These functions read what a stage
decided at the base parameters (``pairing.Round``, ``interactions.Found``: the
candidates, their distances and run lengths) and decide again, for every value
at once, *only* the comparison the knob takes part in, with the stage's own
pieces (``pairing.reach``, ``pick``, ``keep_runs``, a cue's ``active`` and
``admits``, ``usable``). What they return is a key per value: equal keys mean
equal outputs, so a sweep runs the stages once per key (``collabviz.sweep``).

* ``pairing_keys``: equal keys mean an equal ``kept_object`` and ``kept_target``
  (so equal beliefs, and everything Alg. 2 and a verdict read). A score filter
  decides the usable masks; a distance threshold, or a knob only a cue's
  ``admits``/``active`` read (``first_read_by="pairing"``), decides which
  candidate cells are admitted, then the nearest admitted object per row and the
  round's K filter; so does a knob a windowed cue's ``measure`` reads (its window),
  with that cue measured at every value (in one pass: ``Cue.along``). K1 and K2
  decide which raw links lie in long enough runs. A knob the pairing ignores has
  one key; any other knob (the distance measure) gets None: every value is its
  own class.
* ``found_keys``: for one pairing, equal keys mean equal Alg. 2 interactions:
  q1 (two persons) and q2 (one person's hands) decide which runs of two hands'
  interaction are long enough (``Together.run``), K2 which free one-hand runs
  are (``free_actions``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from . import cues as cue_registry
from .cues import Cells, Cue, Pairs
from .detections import Detections
from .interactions import detect, free_actions
from .memo import PairingMemo
from .pairing import NONE, THRESHOLD, Pairing, cue_pairs, keep_runs, pick, reach, round2_links, usable
from .params import Overridden, Params, fields, ignored_by

#: the score filters: they decide the usable hands and objects (``pairing.usable``)
SCORE_FILTERS = ("min_hand_score", "min_object_score")
#: each round's K (its run-length filter)
K = {1: "k1", 2: "k2"}
#: the knobs Alg. 2 (``interactions.detect``) compares run lengths with, and which runs:
#: two persons' hands (q1), one person's two hands (q2), one hand's free actions (K2)
ALG2 = {"q1": "two_persons", "q2": "one_person", "k2": "free"}

_PAIRING_IGNORES = ignored_by("pairing")
#: candidate cells × values decided in one array (a long clip's hundred values in slices)
CHUNK_CELLS = 4_000_000


def _first_read_by(name: str) -> str | None:
    return next((f.metadata["first_read_by"] for f in fields() if f.name == name), None)


def _bits(*masks: np.ndarray) -> bytes:
    return b"".join(np.packbits(np.asarray(m, dtype=bool)).tobytes() for m in masks)


def admission_round(name: str) -> tuple[int, Cue | None] | None:
    """The round whose admission ``name`` takes part in, and the cue whose values it
    changes: a round's distance threshold (no cue's values), a knob only a cue's
    ``admits``/``active`` read (none either), a knob a windowed cue's ``measure`` reads
    (that cue's). None for any other knob."""
    for number, threshold in THRESHOLD.items():
        if name == threshold:
            return number, None
    for cue in cue_registry.CUES:
        if name in cue.params:
            if _first_read_by(name) == "pairing":
                return cue.round, None
            return (cue.round, cue) if cue.windowed else None
    return None


def pairing_keys(det: Detections, params: Params, pairing: Pairing, name: str, values: Sequence,
                 memo: PairingMemo | None = None) -> list[bytes] | None:
    """Per value of knob ``name`` (the others at ``params``; ``pairing`` is
    ``pair(det, params)``): a key, equal for values whose pairings keep the same links;
    None when there is no rule for the knob. ``memo``: the clip's, which then holds the
    cue values measured here for the runs that follow."""
    if name in _PAIRING_IGNORES:
        return [b""] * len(values)
    if name in SCORE_FILTERS:
        return [_bits(*usable(det, Overridden(params, name, v))) for v in values]
    if name == K[1]:
        return [_bits(keep_runs(pairing.raw_object, v, pairing.round1.run) != NONE) for v in values]
    if name == K[2]:
        return [_bits(keep_runs(pairing.raw_target, v, pairing.round2.run) != NONE) for v in values]
    found = admission_round(name)
    if found is None or not len(values):
        return None
    return _admission_keys(det, params, pairing, *found, name, values, memo)


def _admission_keys(det, params, pairing, number, changing, name, values, memo) -> list[bytes]:
    """The round's kept links at each value of a knob of its admission (see the module
    docstring); ``changing``: the cue whose values the knob changes, if any."""
    record = pairing.round1 if number == 1 else pairing.round2
    c = record.candidates
    F, H = pairing.raw_object.shape
    T = pairing.belief.shape[0]
    pairs = cue_pairs(det, number, *usable(det, params), memo.pairs if memo else Pairs)
    threshold = THRESHOLD[number]
    widest = max(values) if name == threshold else getattr(params, threshold)  # the cells any value reaches
    r, t = np.nonzero(c.primary <= reach(widest, pairs.diagonal))
    primary = c.primary[r, t]
    cells = Cells(pairs, c.f[r], c.anchor[r], t)
    at = [Overridden(params, name, v) for v in values]
    round_cues = cue_registry.of_round(number)
    # every other cue's values do not change with the knob: measured once, for the
    # cues active at some value; the changing cue's at each value where it is active
    measure = memo.measure if memo else _measure
    fixed = {cue.name: np.asarray(measure(cue, cells, params), dtype=float)
             for cue in round_cues if cue is not changing and (cue.active(params) or name in cue.params)}
    varying: dict[int, np.ndarray] = {}
    if changing is not None:
        live = [i for i, p in enumerate(at) if changing.active(p)]
        if memo:
            got = memo.measure_along(changing, cells, params, name, [values[i] for i in live])
        else:
            got = [changing.measure(cells, at[i]) for i in live]
        varying = {i: np.asarray(g, dtype=float) for i, g in zip(live, got)}
    keys: list[bytes] = []
    step = max(1, CHUNK_CELLS // max(c.primary.size, 1))  # values decided at once, memory bounded
    for lo in range(0, len(at), step):
        chunk = at[lo:lo + step]
        admitted = np.zeros((len(chunk),) + c.primary.shape, dtype=bool)
        for j, p in enumerate(chunk):
            ok = primary <= reach(getattr(p, threshold), pairs.diagonal)
            for cue in round_cues:
                if cue.active(p):
                    measured = varying[lo + j] if cue is changing else fixed[cue.name]
                    ok &= np.asarray(cue.admits(measured, p), dtype=bool)
            admitted[j, r, t] = ok
        raw = np.full((len(chunk), F, H), NONE)
        raw[:, c.f, c.hand] = pick(c, admitted)
        k = getattr(params, K[number])  # not the swept knob: the same K for every value
        links = raw if number == 1 else round2_links(pairing.kept_object, raw, T)
        # the K filter of every value at once: the values' [frame, hand] tables side by side
        side_by_side = links.transpose(1, 0, 2).reshape(F, -1)
        kept = keep_runs(side_by_side, k).reshape(F, len(chunk), H).transpose(1, 0, 2)
        if number == 2:
            kept = np.where(kept != NONE, raw, NONE)
        keys += [kept[j].tobytes() for j in range(len(chunk))]
    return keys


def _measure(cue, cells, params):
    return cue.measure(cells, params)


def read_by_alg2(name: str) -> bool:
    """Whether Alg. 2 reads knob ``name`` itself (not only through the pairing)."""
    return name in ALG2 or _first_read_by(name) == "interactions"


def found_keys(det: Detections, pairing: Pairing, params: Params, name: str, values: Sequence
               ) -> list[bytes] | None:
    """Per value of knob ``name``, Alg. 2 on one pairing (``pair(det, params)``, equal
    at all the values): a key, equal for values that find the same interactions; None
    for a knob Alg. 2 reads that has no rule here."""
    which = ALG2.get(name)
    if which is None:
        return None if read_by_alg2(name) else [b""] * len(values)
    if which == "free":
        free = free_actions(pairing)
        if free is None:
            return [b""] * len(values)
        code, run = free.code, free.run
    else:
        found = detect(det, pairing, params)
        records = [r for r in found.together.values() if r.two_persons == (which == "two_persons")]
        if not records:
            return [b""] * len(values)
        code = np.concatenate([r.key for r in records])
        run = np.concatenate([r.run for r in records])
    return [_bits((code != NONE) & (run >= v)) for v in values]
