"""The recording's default layout, built from the views' blueprint items (``views/``).

The skeleton is fixed: left, the scene (one 2D view; ``scene`` items are entity
expressions added to it when a live recording keeps layers under several roots)
over the ``pairing`` views; right, the ``lanes`` (the sentences timeline), the
``trees`` tabs and the ``results`` tabs. What goes in each slot, and in which
order, is the registry's (``views.VIEWS``). A live layout can add, one tab away,
the run before in a compact layout of the views marked ``compact``.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

from pipeline.result import Result

from .compat.rerun import BlueprintSender
from .video import TIMELINE
from .views.base import Content, Roots
from .views.registry import VIEWS

APP_ID = "collabviz"
SLOTS = ("scene", "pairing", "lanes", "trees", "results")


def blueprint(content: Content | Result, roots: Roots | None = None,
              previous: tuple[Content, Roots] | None = None) -> rrb.Blueprint:
    """The layout of ``content`` whose layers are where ``roots`` says (a live
    recording), or at the top (an export); ``previous``: the run before, as a tab.
    A ``Result`` alone is laid out as its export with no truth or sweep."""
    if isinstance(content, Result):
        content = Content(content)
    layout = _layout(content, roots or Roots())
    if previous is not None:
        before, before_roots = previous
        layout = rrb.Tabs(layout, _layout(before, before_roots, compact=True), active_tab=0)
    return rrb.Blueprint(layout, rrb.TimePanel(state="expanded", timeline=TIMELINE,  # plays at the clip's rate
                                               fps=content.result.detections.clip.fps), collapse_panels=False)


def parts(content: Content, roots: Roots, compact: bool = False) -> dict[str, list]:
    """Every view's blueprint items, by slot, in registry order."""
    out: dict[str, list] = {slot: [] for slot in SLOTS}
    for view in VIEWS:
        if compact and not view.compact:
            continue
        for slot, item in view.parts(content, roots):
            out[slot].append(item)
    return out


def _layout(content: Content, roots: Roots, compact: bool = False):
    by_slot = parts(content, roots, compact)
    if roots.live:
        scene = rrb.Spatial2DView(origin="/", name="detections and pairs", contents=["+ /scene/**", *by_slot["scene"]])
    else:   # one run: every scene item is under scene/ already
        scene = rrb.Spatial2DView(origin="scene", name="detections and pairs")
    pairing = by_slot["pairing"]
    left = rrb.Vertical(scene, *pairing, row_shares=[3] + [1.3] * len(pairing))
    if compact:   # a run to compare against: the scene, its lanes and timelines, its parameters
        right = [*by_slot["lanes"], *by_slot["results"]]
        return rrb.Horizontal(left, rrb.Vertical(*right, row_shares=[1] * len(right)),
                              column_shares=[3, 2], name=roots.label or "previous run")
    right = list(by_slot["lanes"])
    if by_slot["trees"]:
        right.append(rrb.Tabs(*by_slot["trees"], name="trees"))
    right.append(rrb.Tabs(*by_slot["results"], name="results"))
    return rrb.Horizontal(left, rrb.Vertical(*right, row_shares=[1, 2.2, 1.6][: len(right)]),
                          column_shares=[3, 2], **({"name": roots.label} if roots.label else {}))


def blueprint_sender(rec: rr.RecordingStream) -> BlueprintSender:
    """The one blueprint stream of a live recording (``compat.rerun.BlueprintSender``: flat
    in threads and memory however many layouts a tuning session sends)."""
    return BlueprintSender(rec, APP_ID)
