"""The registry of what a recording shows: every view, in layout order.

Both ways of building a recording iterate ``VIEWS``: the export
(``recording.log_result``, ``write_rrd``) logs every view's layers at the top,
and the live session (``session.py``) logs each view as its ``live`` says
(``clip``: once per recording; ``run``: under each run's root, re-using an
earlier root when the layer's key is equal, or at one fixed root, over the run
before, for a ``fixed`` view; ``after``: likewise once the layout is out;
``top``: at the top when its key changes). ``layout.py`` builds the
blueprint from every view's ``parts``, in this order within each slot.

Adding a view is one module in this package (its ``View``) and one line below
(docs/views.md).
"""

from __future__ import annotations

from . import boxes, cues, distance, explain, keypoints, lanes, links, ownership, run, sentences, sweep, video
from .base import View

VIEWS: tuple[View, ...] = (
    video.VIEW,
    boxes.VIEW,
    keypoints.VIEW,
    links.HAND_LINKS,
    links.TOOL_LINKS,
    ownership.VIEW,
    distance.VIEW,
    cues.VIEW,
    lanes.VIEW,
    run.VERDICT,         # the results tabs, in this order: verdict, why, all sentences, commands, parameters, sweep
    explain.VIEW,
    sentences.ALL,
    sentences.SENTENCES,
    sentences.EVENTS,
    run.PARAMS,
    sweep.VIEW,
)
