"""``sentences/<n>/explain`` (why each sentence exists) and ``run/missing`` (the
stage that rejected each expected sentence the run lacks): ``pipeline.explain``
as text documents. Exports only: the live window shows them itself."""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from .base import Content, Roots, View, layer


def log_explanations(rec: rr.RecordingStream, content: Content, root: str = "") -> None:
    from pipeline.explain import explain, markdown, miss_markdown
    truth = content.truth
    expl = explain(content.result, truth.missing if truth else (), truth.extra if truth else ())
    for s in expl.sentences:
        rec.log(f"{root}sentences/{s.index}/explain", rr.TextDocument(markdown(s), media_type="text/markdown"),
                static=True)
    if expl.missing:
        rec.log(f"{root}run/missing", rr.TextDocument("\n\n".join(miss_markdown(m) for m in expl.missing),
                                                      media_type="text/markdown"), static=True)


def _layers(content: Content):
    return [layer("explain", None, log_explanations, content)]


def _parts(content: Content, roots: Roots):
    if roots.live:
        return []
    why = [("results", rrb.TextDocumentView(origin=f"sentences/{i}/explain", name=f"[{i}] why"))
           for i in range(1, len(content.shown) + 1)]
    truth = content.truth
    return why + ([("results", rrb.TextDocumentView(origin="run/missing", name="missing"))]
                  if truth and truth.missing else [])


VIEW = View("explain", _layers, _parts, live=None)
