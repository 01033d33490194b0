"""Tidy pandas tables of one run, of a sweep and of an eval: one schema each
(docs/notebook.md), plain functions of the tool's own objects.

Where a table overlaps ``collabviz batch``'s ``sentences.parquet`` it *is* that
table: ``sentences_df`` builds its rows with the batch's own ``sentence_rows``
(collabviz/batch/aggregate.py) and its columns in the batch's schema order, so a
notebook's run and a batch's Parquet concatenate. What only a notebook knows
(whether the clip's truth expects the sentence) is added after them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from pipeline.pairing import NONE
from pipeline.result import Result

from ..truth import Verdict

#: columns a notebook adds to the batch's sentence rows
SENTENCE_EXTRA = ("in_truth",)
LINK_COLUMNS = ("round", "hand", "tool", "tool_track", "object", "object_track", "kept",
                "start_frame", "end_frame", "frames", "start_s", "end_s")
OWNERSHIP_COLUMNS = ("object", "object_track", "hand", "start_frame", "end_frame", "frames", "start_s", "end_s")
EVAL_COLUMNS = ("name", "category", "caption", "correct", "failure_expected", "expected", "generated",
                "missing", "extra", "n_generated", "n_missing", "n_extra")


def preset_of(params) -> str | None:
    """The name of the preset ``params`` are exactly, or None (edited knobs)."""
    from pipeline import params as params_mod
    return next((name for name in params_mod.PRESETS if params_mod.preset(name) == params), None)


def sentences_df(result: Result, verdict: Verdict | None = None, input: str = "", name: str = "") -> pd.DataFrame:
    """One row per sentence, in ``sentences.parquet``'s columns (``input``/``name``:
    what the batch would call the input; default the clip's name), plus ``in_truth``
    (False: the truth does not expect it; None: the clip has no truth)."""
    from ..batch.aggregate import InputRecord, schema, sentence_rows
    from ..batch.work import params_hash
    det = result.detections
    name = name or det.clip.name
    record = InputRecord(0, input or name, name, "ok", fps=det.clip.fps)
    doc = {"clip": {"name": det.clip.name}, "sentences": result.sentence_dicts()}
    rows = sentence_rows(doc, record, params_hash(result.params), preset_of(result.params))
    wrong = {tuple(t) for t in verdict.extra} if verdict is not None else set()
    for row in rows:
        row["in_truth"] = None if verdict is None else tuple(row["tokens"]) not in wrong
    columns = [*schema().names, *SENTENCE_EXTRA]
    return pd.DataFrame(rows, columns=columns)


def _seconds(frames: np.ndarray | int, fps: float):
    return frames / fps if fps else None


def _label(result: Result, slot: int) -> str | None:
    """A track's label as the run's sentences name it (its top belief), if the run linked it."""
    p = result.pairing
    if not p.paired_track[slot]:
        return None
    return p.label(result.detections.labels, slot)


def _runs(values: np.ndarray) -> list[tuple[int, int, Any]]:
    """(first, last, value) of each run of equal consecutive rows (rows of a 2-D array)."""
    if not len(values):
        return []
    rows = values.reshape(len(values), -1)
    change = np.flatnonzero(np.any(rows[1:] != rows[:-1], axis=1)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [len(values) - 1]])
    return [(int(s), int(e), tuple(rows[s].tolist())) for s, e in zip(starts, ends)]


def links_df(result: Result) -> pd.DataFrame:
    """One row per run of frames in which a hand has the same link: round 1
    (hand → its nearest object within the threshold) and round 2 (the held tool →
    its nearest other object), ``kept`` where the link survived K1/K2 (False: the
    distance allowed it but the run was too short, or a cue refused it)."""
    det, p = result.detections, result.pairing
    fps, rows = det.clip.fps, []
    for h, hand in enumerate(det.hands):
        rounds = ((1, np.full_like(p.raw_object[:, h], NONE), p.raw_object[:, h], p.kept_object[:, h] == p.raw_object[:, h]),
                  (2, p.kept_object[:, h], p.raw_target[:, h], p.kept_target[:, h] == p.raw_target[:, h]))
        for round_, tool, obj, kept in rounds:
            for start, end, (t, o, k) in _runs(np.stack([tool, obj, kept.astype(tool.dtype)], axis=1)):
                if o == NONE:
                    continue
                rows.append({"round": round_, "hand": hand.token,
                             "tool": _label(result, t) if t != NONE else None,
                             "tool_track": det.tracks[t] if t != NONE else None,
                             "object": _label(result, o), "object_track": det.tracks[o], "kept": bool(k),
                             "start_frame": start, "end_frame": end, "frames": end - start + 1,
                             "start_s": _seconds(start, fps), "end_s": _seconds(end, fps)})
    df = pd.DataFrame(rows, columns=list(LINK_COLUMNS))
    return df.astype({"tool_track": "Int64"}).sort_values(["start_frame", "round", "hand"], kind="stable",
                                                           ignore_index=True)


def ownership_df(result: Result) -> pd.DataFrame:
    """One row per run of frames in which a hand holds an object (kept round-1
    links: ``Result.ownership``)."""
    det, fps = result.detections, result.detections.clip.fps
    rows = [{"object": _label(result, det.tracks.index(track)), "object_track": track, "hand": span.hand,
             "start_frame": span.start, "end_frame": span.end, "frames": span.end - span.start + 1,
             "start_s": _seconds(span.start, fps), "end_s": _seconds(span.end, fps)}
            for track, spans in result.ownership.items() for span in spans]
    return pd.DataFrame(rows, columns=list(OWNERSHIP_COLUMNS))


def sweep_df(sweep) -> pd.DataFrame:
    """One row per point of a ``collabviz.sweep.Sweep``, indexed by the swept
    knob(s): on sentence truth ``correct``/``total`` clips, ``sentence_precision``,
    ``sentence_recall`` and ``wrong`` (the clips it gets wrong); on contact truth
    eval's contact block (``balanced_accuracy``, ``f1``, ...). ``.plot()`` draws
    every numeric column against the knob; ``.plot(y="correct")`` the verdict alone."""
    from ..sweep import CONTACT
    names = [a.name for a in sweep.axes]
    rows = []
    for point in sweep.points:
        row = dict(point.values)
        if sweep.objective == CONTACT:
            row.update({k: v for k, v in point.block.items() if k != "clips"})
        else:
            row.update(correct=point.correct, total=point.total, sentence_precision=point.precision,
                       sentence_recall=point.recall, wrong=sorted(c for c, ok in point.clips.items() if not ok))
        rows.append(row)
    df = pd.DataFrame(rows).set_index(names)
    df.attrs.update(objective=sweep.objective, base={n: getattr(sweep.base, n) for n in names},
                    seconds=sweep.seconds)
    return df


def eval_df(report: dict) -> pd.DataFrame:
    """One row per clip of ``collabviz.evaluate.evaluate``'s report (eval.json's
    ``clips``), its totals in ``.attrs`` (``correct``, ``sentence_precision``, ...)."""
    rows = [{**{k: c[k] for k in EVAL_COLUMNS[:9]}, "n_generated": len(c["generated"]),
             "n_missing": len(c["missing"]), "n_extra": len(c["extra"])} for c in report["clips"]]
    df = pd.DataFrame(rows, columns=list(EVAL_COLUMNS))
    df.attrs.update({k: v for k, v in report.items() if k not in ("clips",)})
    return df
