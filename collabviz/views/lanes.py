"""``sentences/lanes/<row>``: each sentence's frame span on the timeline, the
sentences packed into as few rows as keep them apart."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..video import TIMELINE
from .base import Content, Roots, View, layer
from .sentences import ALL_SENTENCES
from .style import rgba, sentence_colour


@dataclass(frozen=True)
class LaneSpan:
    n: int
    text: str
    start: int
    end: int
    person: int
    wrong: bool = False    # not in the truth

    @property
    def label(self) -> str:
        return f"[{self.n}] {self.text}"

    @property
    def colour(self) -> tuple[int, int, int]:
        return sentence_colour(self.person, self.wrong)


@dataclass(frozen=True)
class LaneRow:
    """One row of the sentences timeline: sentences that never overlap, in order."""

    row: int
    spans: tuple[LaneSpan, ...]


def lane_rows(sentences, wrong=()) -> list[LaneRow]:
    """The sentences packed into as few timeline rows as keep them apart (first
    fit, by start): a long clip's hundreds of sentences read as a few rows, not
    hundreds of mostly empty ones, and a run sends a few entities, not one per
    sentence. ``wrong``: token lists the truth does not expect (``Verdict.extra``)."""
    wrong = {tuple(t) for t in wrong}
    ends: list[int] = []
    rows: list[list[LaneSpan]] = []
    for n, s in sorted(enumerate(sentences, 1), key=lambda ns: (ns[1].start, ns[0])):
        row = next((r for r, end in enumerate(ends) if end < s.start), len(ends))
        if row == len(ends):
            ends.append(-1)
            rows.append([])
        ends[row] = s.end
        rows[row].append(LaneSpan(n, " ".join(s.tokens), s.start, s.end, s.hands[0].person,
                                  tuple(s.tokens) in wrong))
    return [LaneRow(r, tuple(spans)) for r, spans in enumerate(rows, 1)]


def log_lane_row(rec: rr.RecordingStream, row: LaneRow, root: str = "") -> None:
    """A row's sentence spans on the sentences timeline (``sentences/lanes/<row>``)."""
    path = f"{root}sentences/lanes/{row.row}"
    labels = list(dict.fromkeys(span.label for span in row.spans))
    colours = {span.label: rgba(span.colour) for span in row.spans}
    rec.log(path, rr.StateConfiguration(values=labels, labels=labels,
                                        colors=np.array([colours[x] for x in labels], dtype=np.uint32)),
            static=True)
    frames, states = [], []
    for i, span in enumerate(row.spans):
        frames.append(span.start)
        states.append(span.label)
        if i + 1 == len(row.spans) or row.spans[i + 1].start != span.end + 1:
            frames.append(span.end + 1)
            states.append("")
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=frames)],
                     columns=rr.StateChange.columns(state=states))




def _layers(content: Content):
    return [layer(f"lanes/{row.row}", row, log_lane_row, row)
            for row in lane_rows(content.result.sentences, content.wrong)]


def _parts(content: Content, roots: Roots):
    sentences = content.result.sentences
    rows = len(lane_rows(sentences)) if roots.live else len(sentences)
    if not rows:   # Rerun's empty timeline says "No state data. Drag a state entity…"
        return [("lanes", rrb.TextDocumentView(origin=f"{roots.of(ALL_SENTENCES)}{ALL_SENTENCES}",
                                               name="sentences"))]
    if not roots.live:
        return [("lanes", rrb.StateTimelineView(origin=f"{roots.run}sentences/lanes", name="sentences"))]
    lanes = [f"+ /{roots.of(f'lanes/{r}')}sentences/lanes/{r}" for r in range(1, rows + 1)]
    return [("lanes", rrb.StateTimelineView(origin="/", name="sentences", contents=lanes))]


VIEW = View("lanes", _layers, _parts, compact=True)
