"""``run/verdict`` (the truth and whether the run meets it) and ``run/params``
(this run's parameters): one text document each."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from pipeline import markup
from pipeline.result import Result

from ..truth import Verdict
from .base import Content, Roots, View, digest, layer


def verdict_markdown(result: Result, truth: Verdict) -> str:
    verdict = "correct" if truth.correct else "**incorrect**"
    lines = [f"**{markup.text(truth.caption)}** — {verdict}", "", "expected:", ""]
    lines += [f"* {markup.code(' '.join(t))}" for t in truth.expected]
    lines += ["", "generated:", ""] + [f"* {markup.code(' '.join(s.tokens))}" for s in result.sentences]
    if truth.missing:
        lines += ["", "missing:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.missing]
    if truth.extra:
        lines += ["", "not in the truth:", ""] + [f"* {markup.code(' '.join(t))}" for t in truth.extra]
    return "\n".join(lines)


def log_document(rec: rr.RecordingStream, path: str, text: str, root: str = "") -> None:
    """One markdown document (the verdict, the parameters) under ``root``."""
    rec.log(f"{root}{path}", rr.TextDocument(text, media_type="text/markdown"), static=True)


def params_markdown(result: Result) -> str:
    from pipeline import params as params_mod
    rows = ["| parameter | value | unit |", "|---|---|---|"]
    for f in params_mod.fields():
        rows.append(f"| {f.name} | {getattr(result.params, f.name)} | {f.metadata['unit']} |")
    det = result.detections
    head = f"**{markup.text(det.clip.name)}** — {det.num_frames} frames, {len(result.sentences)} sentences\n\n"
    return head + "\n".join(rows)


def document_layer(path: str, text: str):
    """A document keyed by its text: a run that would log the same text re-uses the root that holds it."""
    return layer(path, digest(text), log_document, path, text)


def _verdict_layers(content: Content):
    return [document_layer("run/verdict", verdict_markdown(content.result, content.truth))] if content.truth else []


def _verdict_parts(content: Content, roots: Roots):
    return [("results", rrb.TextDocumentView(origin=f"{roots.of('run/verdict')}run/verdict", name="verdict"))] \
        if content.truth else []


def _params_layers(content: Content):
    return [document_layer("run/params", params_markdown(content.result))]


def _params_parts(content: Content, roots: Roots):
    return [("results", rrb.TextDocumentView(origin=f"{roots.of('run/params')}run/params", name="parameters"))]


VERDICT = View("run/verdict", _verdict_layers, _verdict_parts, fixed=True)
PARAMS = View("run/params", _params_layers, _params_parts, compact=True, fixed=True)
