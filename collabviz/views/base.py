"""What a view is: the entities it logs (as keyed layers) and its place in the layout.

A recording is assembled by iterating ``collabviz.views.VIEWS`` — the export
(``recording.log_result``) and the live session (``session.py``) alike — so a
view is written once and the two cannot drift. Everything a view shows comes in
through ``Content``: no view reads process state (``tests/test_structure.py``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Hashable, Literal, Mapping

import numpy as np

if TYPE_CHECKING:
    import rerun as rr

    from pipeline.result import Result

    from ..truth import Verdict
    from .sweep import SweepBands


@dataclass(frozen=True)
class Content:
    """Everything one run's recording shows, passed in.

    ``live``: the tuning session's recording, where the window shows the
    explanations, only the first ``sentence_tabs`` sentences get trees and tabs
    (a blueprint costs ~0.5 ms and ~5 KB per view to send) and only the cues that
    are switched on are sent; an export (``live=False``) holds everything."""

    result: Result
    truth: Verdict | None = None
    video: Path | None = None
    sweep: SweepBands | None = None      # the panel's sweep of this clip and parameters, when known
    live: bool = False
    sentence_tabs: int | None = None
    memo: ViewMemo | None = field(default=None, compare=False)  # the live session's, across its runs

    @property
    def wrong(self) -> tuple:
        """Token lists the truth does not expect (red everywhere)."""
        return tuple(self.truth.extra) if self.truth else ()

    @property
    def shown(self) -> list:
        """The sentences that get views of their own (trees, bars, commands)."""
        s = self.result.sentences
        return s if self.sentence_tabs is None else s[: self.sentence_tabs]


class ViewMemo:
    """What the views built for earlier runs of a clip, for later runs to re-use: the
    live session keeps one per clip and passes it in ``Content.memo`` (an export builds
    everything afresh). Each entry is keyed by the stage outputs it is built from, so
    a run that keeps a sentence builds nothing for it again: a sentence's markdown by
    its number, kind, tokens, span, action distribution and the very ``Parse`` object
    the pipeline's parse memo handed out (the entry holds it, so its ``id`` is not
    reused while the entry lives)."""

    def __init__(self, size: int = 4096):
        from pipeline.lru import LRU
        self.markdown = LRU(size)


@dataclass(frozen=True)
class Roots:
    """Where one run's layers live in a live recording that holds many runs.

    ``layers`` maps a layer's name (``links/hand_object``, ``ownership``,
    ``lanes/2``, ``sentence/3`` …) to the root it was logged under, which is an
    earlier run's when this run would have logged the same; ``run`` is this run's
    own root (its parameters, verdict, events and the all-sentences document). A
    one-run recording (``recording.write_rrd``) has every layer at the top
    (``Roots()``)."""

    label: str = ""
    run: str = ""
    layers: Mapping[str, str] = field(default_factory=dict)

    def of(self, layer: str) -> str:
        return self.layers.get(layer, self.run)

    @property
    def live(self) -> bool:
        return bool(self.layers)


@dataclass(frozen=True)
class Layer:
    """Entities logged together, under a root. ``key`` is equal exactly when the
    layer would log the same entities (the live session then re-uses the root that
    holds them); None: logged anew with every run."""

    name: str
    key: Hashable | None
    log: Callable[[rr.RecordingStream, str], None]  # logs the layer under a root (live: into a RunStream)


def layer(name: str, key: Hashable | None, log: Callable, *args) -> Layer:
    """A layer logged by ``log(rec, *args, root)``."""
    return Layer(name, key, lambda rec, root: log(rec, *args, root))


#: Where a view's blueprint items go (``layout.py``): ``scene`` items are entity
#: expressions added to the one 2D view; the others are views, in registry order.
Slot = Literal["scene", "pairing", "lanes", "trees", "results"]

#: When the live session logs a view: ``clip`` once per recording at its top (no
#: parameter changes it), ``top`` at the top whenever its key changes (the sweep),
#: ``run`` under each run's root before its layout is sent, ``after`` likewise but
#: after the layout (no view shows it); None: exports only.
Live = Literal["clip", "top", "run", "after"] | None


def no_layers(content: Content) -> list[Layer]:
    return []


def no_parts(content: Content, roots: Roots) -> list[tuple[Slot, object]]:
    return []


@dataclass(frozen=True)
class View:
    """One thing a recording shows: its layers, and its blueprint items by slot.
    ``compact``: also in the compact layout of the run before (one tab away).
    ``embeds_input``: its layers carry an input file's bytes (the video's asset), so
    they are built each time and never copied into a cache (``chunk_cache``).
    ``fixed``: every view of it reads its entities latest-at (no plot or timeline
    over a range), so the live session logs each run's over the last at one root
    (``session.FIXED_ROOT``, the run before's compact views at ``BEFORE_ROOT``) and the
    layout's views of it never move: only a layer whose key changed is logged."""

    name: str
    layers: Callable[[Content], list[Layer]] = no_layers
    parts: Callable[[Content, Roots], list[tuple[Slot, object]]] = no_parts
    live: Live = "run"
    compact: bool = False
    embeds_input: bool = False
    fixed: bool = False   # latest-at only (documents, trees, bars): live, at fixed roots, each run over the last


def digest(*parts) -> bytes:
    """A layer's key: a digest of exactly the arrays (and values) its log function reads."""
    h = hashlib.sha1(usedforsecurity=False)  # the fastest digest here (2x blake2b)
    for part in parts:
        if isinstance(part, np.ndarray):
            h.update(repr((part.shape, part.dtype.str)).encode())
            h.update(np.ascontiguousarray(_narrow(part)).tobytes())
        else:
            h.update(repr(part).encode())
    return h.digest()


def _narrow(a: np.ndarray) -> np.ndarray:
    """Slot indices (-1 .. a few dozen) as int16: a quarter of the bytes to hash."""
    if a.dtype.kind == "i" and a.itemsize > 2 and a.size and -32768 <= a.min() and a.max() <= 32767:
        return a.astype(np.int16)
    return a
