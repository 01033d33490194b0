"""Each sentence's views: ``sentences/<n>/tree`` (its parse tree, laid out as a
tree), ``/actions`` (eq. (1)'s distribution) and ``/summary`` (text); and the
run's ``sentences/all`` document and ``sentences/events`` log lines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline import markup
from pipeline.result import Result

from ..video import TIMELINE
from .base import Content, Roots, View, digest, layer
from .run import document_layer

ALL_SENTENCES = "sentences/all"
NO_SENTENCES = "no sentences in this run"


def tree_layout(tree) -> tuple[list[str], list[str], list[tuple[float, float]], list[tuple[str, str]]]:
    """Node ids, labels, positions and edges of a parse tree, laid out as a tree:
    leaves left to right 90 px apart, parents centred over their children, 80 px per level."""
    ids, labels, positions, edges = [], [], [], []
    next_leaf = [0]

    def visit(node, depth: int, path: str) -> float:
        if isinstance(node, str):
            x = next_leaf[0] * 90.0
            next_leaf[0] += 1
        else:
            xs = [visit(child, depth + 1, f"{path}.{i}") for i, child in enumerate(node)]
            x = sum(xs) / len(xs)
            for i, _ in enumerate(node):
                edges.append((path, f"{path}.{i}"))
        ids.append(path)
        labels.append(node if isinstance(node, str) else node.label())
        positions.append((x, depth * 80.0))
        return x

    visit(tree, 0, "n")
    return ids, labels, positions, edges




@dataclass(frozen=True)
class SentenceView:
    """What one sentence looks like in a recording; equal views log the same
    entities, so the tuning session sends a sentence only when its view is new."""

    n: int
    text: str
    start: int
    end: int
    person: int
    markdown: str
    tree: tuple | None = field(compare=False, default=None)  # (ids, labels, positions, edges)
    bracketed: str | None = None
    probs: bytes | None = None  # float32 action distribution


def sentence_view(n: int, s, content: Content) -> SentenceView:
    tree = tree_layout(s.parse.tree) if s.parse is not None else None
    probs = s.action_probs.astype(np.float32).tobytes() if s.action_probs is not None else None
    return SentenceView(n, " ".join(s.tokens), s.start, s.end, s.hands[0].person,
                        markdown_of(content, n, s), tree,
                        s.parse.bracketed if s.parse is not None else None, probs)


def markdown_of(content: Content, n: int, s) -> str:
    """Sentence ``n``'s markdown, from ``content.memo`` when an earlier run built it
    from the same stage outputs (``ViewMemo``)."""
    actions = content.result.actions.actions
    if content.memo is None:
        return sentence_markdown(n, s, actions)
    probs = None if s.action_probs is None else s.action_probs.tobytes()
    key = (n, s.kind, s.tokens, s.start, s.end, probs, id(s.parse), s.parse_error, actions)
    return content.memo.markdown.get_or_make(key, lambda: (s.parse, sentence_markdown(n, s, actions)))[1]


def sentences_document(content: Content) -> str:
    """Every sentence's summary in one document (the live layout gives only the first
    few sentences tabs of their own)."""
    parts = [markdown_of(content, n, s) for n, s in enumerate(content.result.sentences, 1)]
    return "\n\n---\n\n".join(parts) or NO_SENTENCES




def log_sentence_details(rec: rr.RecordingStream, v: SentenceView, root: str = "") -> None:
    """Sentence ``v.n``'s parse tree, eq. (1) bars and summary. A tree or bars it lacks
    are cleared: at a fixed root (``View.fixed``) the run before's sentence ``v.n`` may
    have had them, and its view must not go on showing another sentence's."""
    if v.tree is not None:
        ids, labels, positions, edges = v.tree
        rec.log(f"{root}sentences/{v.n}/tree", rr.GraphNodes(ids, labels=labels, positions=positions),
                rr.GraphEdges(edges, graph_type="directed"), static=True)
    else:
        rec.log(f"{root}sentences/{v.n}/tree", rr.Clear(recursive=False), static=True)
    if v.probs is not None:
        rec.log(f"{root}sentences/{v.n}/actions", rr.BarChart(np.frombuffer(v.probs, dtype=np.float32)),
                static=True)
    else:
        rec.log(f"{root}sentences/{v.n}/actions", rr.Clear(recursive=False), static=True)
    rec.log(f"{root}sentences/{v.n}/summary", rr.TextDocument(v.markdown, media_type="text/markdown"),
            static=True)


def sentence_events(result: Result) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """Each sentence's start frame and its log line."""
    starts = tuple(s.start for s in result.sentences)
    events = tuple(f"[{n}] {s.kind.value}: {' '.join(s.tokens)} (frames {s.start}-{s.end})"
                   for n, s in enumerate(result.sentences, 1))
    return starts, events


def log_sentence_events(rec: rr.RecordingStream, starts: Sequence[int], events: Sequence[str], root: str = "") -> None:
    """A log line at each sentence's start (one column for the whole run)."""
    if events:
        rec.send_columns(f"{root}sentences/events", indexes=[rr.TimeColumn(TIMELINE, sequence=starts)],
                         columns=rr.TextLog.columns(text=events, level=["INFO"] * len(events)))


def sentence_markdown(n: int, s, actions: Sequence[str]) -> str:
    lines = [f"### [{n}] {markup.code(' '.join(s.tokens))}", "",
             f"{s.kind.value.replace('_', ' ')}, frames {s.start}–{s.end}", ""]
    if s.action_probs is not None:
        order = np.argsort(-s.action_probs, kind="stable")[:5]
        lines += ["| action | P |", "|---|---|"] + [f"| {markup.text(actions[i])} | {s.action_probs[i]:.3f} |" for i in order]
        lines.append("")
    if s.parse is not None:
        lines += [f"**tree** ({s.parse.grammar}, log p = {s.parse.log_prob:.3f})", "",
                  markup.code(s.parse.bracketed), "", "**commands**", ""]
        lines += [f"1. {markup.code(c)}" for c in s.parse.commands]
    else:
        lines.append(f"no parse: {markup.text(s.parse_error)}")
    return "\n".join(lines)




def _sentence_layers(content: Content):
    views = [sentence_view(n, s, content) for n, s in enumerate(content.shown, 1)]
    return [layer(f"sentence/{v.n}", v, log_sentence_details, v) for v in views]


def _sentence_parts(content: Content, roots: Roots):
    out = []
    for i, s in enumerate(content.shown, 1):
        at = roots.of(f"sentence/{i}")
        out.append(("trees", rrb.GraphView(origin=f"{at}sentences/{i}/tree", name=f"[{i}] tree")))
        if s.action_probs is not None:  # bars in ACTIONS order: Cut, Pour, Transfer, ...
            out.append(("trees", rrb.BarChartView(origin=f"{at}sentences/{i}/actions", name=f"[{i}] P(action)")))
    out += [("results", rrb.TextDocumentView(origin=f"{roots.of(f'sentence/{i}')}sentences/{i}/summary",
                                             name=f"[{i}] commands")) for i in range(1, len(content.shown) + 1)]
    return out


def _all_layers(content: Content):
    """Live, the "all sentences" tab; in an export, the sentences view's note when there are none."""
    if content.live or not content.result.sentences:
        # keyed by its text: a run that changes no sentence sends it no more
        return [document_layer(ALL_SENTENCES, sentences_document(content))]
    return []


def _all_parts(content: Content, roots: Roots):
    if not roots.live:
        return []
    return [("results", rrb.TextDocumentView(origin=f"{roots.of(ALL_SENTENCES)}{ALL_SENTENCES}",
                                             name="all sentences"))]


def _event_layers(content: Content):
    starts, events = sentence_events(content.result)
    return [layer("sentences/events", digest(starts, events), log_sentence_events, starts, events)]


SENTENCES = View("sentence", _sentence_layers, _sentence_parts, fixed=True)
ALL = View("sentences/all", _all_layers, _all_parts, fixed=True)
EVENTS = View("sentences/events", _event_layers)   # the time panel lists them
