"""A run and an explanation as notebook HTML.

The verdict is the tool's own (``clip.verdict``: ``evaluate.score_clip`` against
the clip's truth.json) and the evidence ``pipeline.explain``'s; this module only
lays them out. Every piece of text from a clip or a truth file (labels, tokens,
captions, clip names, error messages) goes through ``pipeline.markup.text``.
"""

from __future__ import annotations

from pipeline import markup
from pipeline.explain import Explanation, SentenceExplanation

RED, GREEN, GREY = "#c62828", "#2e7d32", "#777"


def _tokens(tokens) -> str:
    return markup.html_code(" ".join(tokens))


def run_html(clip: str, outcome, changed: list[tuple[str, object, object]] = ()) -> str:
    """Verdict, sentences (the ones the truth does not expect in red), missing ones.
    ``outcome``: a ``session.Outcome``; ``changed``: the knobs away from their defaults."""
    r, truth = outcome.result, outcome.truth
    wrong = {tuple(t) for t in truth.extra} if truth is not None else set()
    if truth is None:
        verdict = f'<span data-verdict="none" style="color:{GREY}">no truth.json: not scored</span>'
    elif truth.correct:
        verdict = f'<b data-verdict="correct" style="color:{GREEN}">correct</b> against truth.json'
    else:
        verdict = f'<b data-verdict="incorrect" style="color:{RED}">INCORRECT</b> against truth.json'
    caption = f' — {markup.text(truth.caption)}' if truth is not None and truth.caption else ""
    knobs = ", ".join(f"{markup.text(k)} = {markup.text(v)}" for k, _, v in changed) or "defaults"
    items = []
    for n, s in enumerate(r.sentences, 1):
        bad = tuple(s.tokens) in wrong
        style = f' style="color:{RED}"' if bad else ""
        note = " <small>(not in the truth)</small>" if bad else ""
        items.append(f'<li data-sentence="{n}" data-wrong="{int(bad)}"{style}>{_tokens(s.tokens)} '
                     f'<small style="color:{GREY}">frames {s.start}–{s.end}</small>{note}</li>')
    body = f'<ol class="collabviz-sentences">{"".join(items)}</ol>' if items else "<p><i>no sentences</i></p>"
    missing = ""
    if truth is not None and truth.missing:
        lis = "".join(f'<li data-missing="1">{_tokens(t)}</li>' for t in truth.missing)
        missing = f'<p style="margin:4px 0 0 0">missing (the truth expects them):</p><ul>{lis}</ul>'
    return (f'<div class="collabviz-run" data-clip="{markup.text(clip)}" data-run="{outcome.generation}">'
            f'<div><b>{markup.text(clip)}</b>: {verdict}{caption}</div>'
            f'<div style="color:{GREY};font-size:90%">run #{outcome.generation}: {len(r.sentences)} '
            f'sentence(s) in {outcome.latency_s * 1e3:.0f} ms; parameters: {knobs}</div>'
            f'{body}{missing}</div>')


def sentence_html(expl: SentenceExplanation) -> str:
    rows = "".join(
        f'<tr><td>{markup.text(e.stage)}</td><td style="color:{GREEN if e.passed else RED}">'
        f'{"✓" if e.passed else "✗"}</td><td>{markup.text(e.detail)}</td></tr>' for e in expl.evidence)
    colour = f' style="color:{RED}"' if expl.wrong else ""
    cause = f'<p><b>why it is wrong:</b> {markup.text(expl.cause)}</p>' if expl.cause else ""
    return (f'<div class="collabviz-explanation" data-sentence="{expl.index}">'
            f'<h4{colour}>[{expl.index}] {_tokens(expl.tokens)} <small>frames {expl.start}–{expl.end}'
            f'{" — not in the truth" if expl.wrong else ""}</small></h4>{cause}'
            f'<table><tr><th>stage</th><th></th><th>evidence</th></tr>{rows}</table></div>')


def missing_html(expl: Explanation) -> str:
    return "".join(f'<p data-missing="1"><b>missing</b> {_tokens(m.tokens)} — rejected at '
                   f'<b>{markup.text(m.stage)}</b>: {markup.text(m.detail)}</p>' for m in expl.missing)


def error_html(message: object) -> str:
    return f'<div class="collabviz-error" style="color:{RED}"><b>refused:</b> {markup.text(message)}</div>'
