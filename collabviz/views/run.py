"""``run/verdict`` (the truth and whether the run meets it) and ``run/params``
(this run's parameters): one text document each."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from pipeline import markup
from pipeline.result import Result

from ..truth import Verdict
from .base import Content, Roots, View, layer


def log_verdict(rec: rr.RecordingStream, result: Result, truth: Verdict, root: str = "") -> None:
    verdict = "correct" if truth.correct else "**incorrect**"
    lines = [f"**{markup.text(truth.caption)}** — {verdict}", "", "expected:", ""]
    lines += [f"* {markup.code(' '.join(t))}" for t in truth.expected]
    lines += ["", "generated:", ""] + [f"* {markup.code(' '.join(s.tokens))}" for s in result.sentences]
    if truth.missing:
        lines += ["", "missing:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.missing]
    if truth.extra:
        lines += ["", "not in the truth:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.extra]
    rec.log(f"{root}run/verdict", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)


def log_params(rec: rr.RecordingStream, result: Result, root: str = "") -> None:
    from pipeline import params as params_mod
    rows = ["| parameter | value | unit |", "|---|---|---|"]
    for f in params_mod.fields():
        rows.append(f"| {f.name} | {getattr(result.params, f.name)} | {f.metadata['unit']} |")
    det = result.detections
    head = f"**{markup.text(det.clip.name)}** — {det.num_frames} frames, {len(result.sentences)} sentences\n\n"
    rec.log(f"{root}run/params", rr.TextDocument(head + "\n".join(rows), media_type="text/markdown"), static=True)


def _verdict_layers(content: Content):
    return [layer("run/verdict", None, log_verdict, content.result, content.truth)] if content.truth else []


def _verdict_parts(content: Content, roots: Roots):
    return [("results", rrb.TextDocumentView(origin=f"{roots.run}run/verdict", name="verdict"))] \
        if content.truth else []


def _params_layers(content: Content):
    return [layer("run/params", None, log_params, content.result)]


def _params_parts(content: Content, roots: Roots):
    return [("results", rrb.TextDocumentView(origin=f"{roots.run}run/params", name="parameters"))]


VERDICT = View("run/verdict", _verdict_layers, _verdict_parts)
PARAMS = View("run/params", _params_layers, _params_parts, compact=True)
