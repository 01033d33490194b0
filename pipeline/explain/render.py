"""An explanation as text: markdown for the viewer and the panel, plain text for the terminal."""

from __future__ import annotations

from .. import markup
from .model import Explanation, Miss, SentenceExplanation


def markdown(expl: SentenceExplanation) -> str:
    """The explanation of one sentence as markdown (viewer text document, panel). Labels
    come from data files: every text goes through ``markup`` (viser renders HTML)."""
    lines = [f"### [{expl.index}] {markup.code(expl.text)}", "", f"frames {expl.start}–{expl.end}", ""]
    if expl.cause:
        lines += [f"**why it is wrong:** {markup.text(expl.cause)}", ""]
    lines += ["| stage | | evidence |", "|---|---|---|"]
    for e in expl.evidence:
        mark = "✓" if e.passed else "✗"
        lines.append(f"| {markup.text(e.stage)} | {mark} | {markup.text(e.detail)} |")
    return "\n".join(lines)


def miss_markdown(m: Miss) -> str:
    return (f"**missing** {markup.code(m.text)} — rejected at **{markup.text(m.stage)}**: "
            f"{markup.text(m.detail)}")


def text(expl: Explanation, only: int | None = None) -> str:
    """The terminal form of ``collabviz explain``."""
    out = []
    for s in expl.sentences:
        if only is not None and s.index != only:
            continue
        out.append(f"[{s.index}] {s.text}   (frames {s.start}-{s.end})" + ("   NOT IN THE TRUTH" if s.wrong else ""))
        if s.cause:
            out.append(f"    why: {s.cause}")
        for e in s.evidence:
            out.append(f"    {'ok ' if e.passed else 'NO '} {e.stage:<11} {e.detail}")
        out.append("")
    if only is None:
        for m in expl.missing:
            out.append(f"missing: {m.text}")
            out.append(f"    rejected at {m.stage}: {m.detail}")
    return "\n".join(out).rstrip() + "\n"
