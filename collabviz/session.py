"""The state behind the tuning panel: cached clips, the newest request, the
newest outcome, and one worker thread.

Requests are debounced, the worker always takes the newest, and an outcome
that a newer request has overtaken is dropped, never shown. The GUI
(``panel.py``) only calls ``request`` and shows what ``on_outcome`` hands it.

What a change costs is what it changes. Runs are incremental
(``pipeline.incremental``: a q1 change re-uses the pairing, a grammar change
the interactions, every unchanged sentence its parse). The viewer gets *one
recording per clip* (``LiveRecording``), built from the same views as an
export (``views.registry.VIEWS``, each logged as its ``View.live`` says): the
video and boxes once, then each run's layers under ``runs/<n>/``, and only
those whose key an earlier run has not sent already (a q1 change sends no
links, a K1 change no cue values of unchanged links, an unchanged row of
sentences nothing); the views read latest-at (documents, trees, bars:
``View.fixed``) instead log each run over the last at ``FIXED_ROOT``, where only
a changed key is logged again. A blueprint points at them and, one tab away, at
the run before; ``compat.rerun.BlueprintSender`` sends only the blueprint
entities a layout changes (the views whose layers moved, the tabs' names), and
a sentence's markdown is built once per parse (``views.base.ViewMemo``). A run's
layers go out through a ``RunStream`` (``run_stream.py``: temporal, so the
viewer's server may drop them, and counted); once a recording's runs have been sent ``recording_budget`` bytes (half
the server's memory limit: ``viewer.memory_limit_for``, which also makes room
for two copies of the clip's own layers, its video among them) the next run starts a
fresh one, so the server only ever drops older recordings' data, never the
current one's, and neither it nor this process holds more than about its limit.

The panel's sweeps (``bands.py``) arrive through ``log_sweep``; the session
keeps the newest few by clip and parameters and passes them, as ``Content``,
to the exports and fresh recordings they belong to: nothing is read from
module state. ``app.py`` starts and stops the session with the other parts.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import pipeline
from pipeline import Params
from pipeline.grammar import preload
from pipeline.incremental import Incremental

from .clip import ClipInput, open_clip, verdict
from .run_stream import RunStream
from .views.base import Content, Roots, ViewMemo

if TYPE_CHECKING:
    import rerun as rr

    from .compat.rerun import BlueprintSender
    from .truth import Verdict
    from .views.sweep import SweepBands

DEFAULT_RECORDING_BUDGET = 64 << 20   # bytes a live recording is sent before the next run starts a new one
SENTENCE_TABS = 6         # per-sentence tree/command tabs in the live layout (every tree: the window)
OPEN_CLIPS = 3            # clips whose detections and caches stay in memory
MAX_WRITES = 200          # exports, and parameter saves, per session (the panel's file-writing buttons)
KEPT_SWEEPS = 16          # the panel's sweeps kept for exports and fresh recordings (newest)
FIXED_ROOT = "live/"          # where the newest run's ``fixed`` views' layers are (each run logs over the last)
BEFORE_ROOT = "live/before/"  # and those of the run before's compact tab


@dataclass(frozen=True)
class Outcome:
    generation: int
    clip: str
    params: Params
    result: pipeline.Result
    truth: Verdict | None
    latency_s: float          # request → this run's views sent to the viewer (flushed)
    roots: Roots | None = None  # where its layers are in the live recording


@dataclass
class OpenClip:
    """A clip loaded once: its input files and its memoised pipeline."""

    input: ClipInput
    runs: Incremental
    layers: list | None = None  # the clip layers as Rerun chunks, built on the first send
    memo: ViewMemo = field(default_factory=ViewMemo)  # what the views built for its earlier runs


@dataclass
class LiveRecording:
    """One clip's recording in the viewer, and which layers it already holds."""

    clip: str
    rec: rr.RecordingStream
    blueprints: BlueprintSender
    stream: RunStream               # what the runs' layers log into (counted, temporal)
    runs: int = 0
    sent: dict[tuple[str, object], str] = field(default_factory=dict)  # (layer, key) → its root
    fixed: dict[tuple[str, str], object] = field(default_factory=dict)  # (fixed root, layer) → the key it shows
    top: dict[str, object] = field(default_factory=dict)   # layer → the key of what its top entities show
    previous: tuple[Content, Roots] | None = None  # the newest run sent, and where its layers are
    before: tuple[Content, Roots] | None = None    # the run before it (a tab of the layout)
    sweep: SweepBands | None = None                # the panel's sweep its top entities show

    @property
    def runs_bytes(self) -> int:
        """What its runs have been sent (the budget's measure: the clip's layers, a
        video's bytes among them, are sent once per recording whatever the budget)."""
        return self.stream.bytes


class TuningSession:
    def __init__(self, clips: dict[str, Path], grpc_url: str | None = None,
                 export_dir: Path = Path("collabviz-exports"), debounce_s: float = 0.01,
                 on_outcome: Callable[[Outcome, Outcome | None], None] | None = None,
                 on_progress: Callable[[str], None] | None = None,
                 connect: Callable[[rr.RecordingStream], None] | None = None,
                 recording_budget: int = DEFAULT_RECORDING_BUDGET):
        self.clip_paths = clips
        self.grpc_url = grpc_url
        self.export_dir = Path(export_dir)
        self.debounce_s = debounce_s
        self.on_outcome = on_outcome
        self.on_progress = on_progress
        self.recording_budget = recording_budget   # half the viewer server's memory limit (viewer.py)
        # how a live recording reaches the viewer: gRPC to ``grpc_url``, or (tests) any sink
        self.connect = connect or (None if grpc_url is None else (lambda rec: rec.connect_grpc(grpc_url)))  # "opening …" messages while a clip loads (first open of a long file)
        self.model = pipeline.ActionModel.default()
        self._clips: OrderedDict[str, OpenClip] = OrderedDict()
        self._live: LiveRecording | None = None
        self._sweeps: OrderedDict[tuple[str, Params], SweepBands] = OrderedDict()  # (picker's clip, params) → its sweep
        self._lock = threading.Condition()
        self._layout_lock = threading.Lock()  # the worker and the sweep's thread both send layouts
        self._pending: tuple[int, str, Params, float] | None = None
        self._generation = 0
        self._busy = False
        self._closed = False
        self.latest: Outcome | None = None
        self.runs = 0
        self.writes: dict[str, int] = {}   # files written through the panel's buttons, by button
        self._worker = threading.Thread(target=self._loop, name="collabviz-tune", daemon=True)
        self._worker.start()
        # the parser's import overlaps the first clip's read (Arrow's JSON reader releases the GIL)
        self._preload = threading.Thread(target=preload, name="collabviz-preload", daemon=True)
        self._preload.start()

    def clip(self, name: str) -> ClipInput:
        return self._open(name).input

    def _open(self, name: str) -> OpenClip:
        if name in self._clips:  # detections load once per clip, then every re-run is incremental
            self._clips.move_to_end(name)
            return self._clips[name]
        self._progress(f"opening {name}: reading and validating its detections…")
        clip = open_clip(self.clip_paths[name])
        self._clips[name] = OpenClip(clip, Incremental(clip.detections, self.model))
        while len(self._clips) > OPEN_CLIPS:
            self._clips.popitem(last=False)
        return self._clips[name]

    def _progress(self, message: str) -> None:
        if self.on_progress is not None:
            self.on_progress(message)

    def request(self, clip: str, params: Params) -> int:
        """Run ``clip`` (one of ``clip_paths``: a name from the picker, never a path) with ``params``."""
        if clip not in self.clip_paths:
            raise ValueError(f"no clip named {clip!r} in this panel")
        with self._lock:
            self._generation += 1
            self._pending = (self._generation, clip, params, time.perf_counter())
            self._lock.notify_all()
            return self._generation

    def wait_idle(self, timeout: float = 10.0) -> Outcome | None:
        """Block until every request so far has been run (tests, scripts)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("the tuning session did not settle")
                self._lock.wait(left)
            return self.latest

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        self._worker.join(timeout=5)
        self._preload.join(timeout=30)   # an import: it cannot be cancelled, only waited for
        if self._live is not None:
            self._live.rec.flush(timeout_sec=5)
            self._live.rec.disconnect()
            self._live = None

    def _loop(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                # debounce: let a burst of changes settle, then take the newest
                while True:
                    seen = self._pending[0]
                    self._lock.wait(self.debounce_s)
                    if self._closed:
                        return
                    if self._pending[0] == seen:
                        break
                generation, clip, params, asked = self._pending
                self._pending = None
                self._busy = True
            try:
                outcome = self._run(generation, clip, params, asked)
            except Exception as exc:  # noqa: BLE001 - a failed run is reported, the server lives on
                outcome = exc
            with self._lock:
                self._busy = False
                stale = self._pending is not None  # a newer change is waiting: it wins
                previous = self.latest
                if isinstance(outcome, Outcome) and not stale:
                    self.latest = outcome
                self._lock.notify_all()
            if self.on_outcome is not None and not stale:
                self.on_outcome(outcome, previous)

    def _run(self, generation: int, clip_name: str, params: Params, asked: float) -> Outcome:
        opened = self._open(clip_name)
        if opened.runs.pairings.misses == 0:
            self._progress(f"opening {clip_name}: running the pipeline…")
        result = opened.runs.run(params)
        truth = verdict(opened.input, result)
        overtaken, live, roots = self._overtaken(), None, None
        content = Content(result, truth, opened.input.video, self.sweep_for(clip_name, result), live=True,
                          sentence_tabs=SENTENCE_TABS, memo=opened.memo)
        if self.connect is not None and not overtaken:  # rerun loads only when a run is recorded
            live, roots = self._send(generation, clip_name, opened, content)
        shown = time.perf_counter()  # the viewer has this run's views
        if live is not None and not self._overtaken():  # no view shows them (the cue values): they follow
            self._send_views(live, content, ("after",), roots.run, dict(roots.layers))
        self.runs += not overtaken
        return Outcome(generation, clip_name, params, result, truth, shown - asked, roots)

    def _send(self, generation: int, clip_name: str, opened: OpenClip,
              content: Content) -> tuple[LiveRecording, Roots]:
        """Send what this run changed to the clip's live recording; return it and
        where this run's layers are."""
        live, root, at = self._live_for(clip_name, opened, content, generation), f"runs/{generation}/", {}
        with self._layout_lock:   # the top (the sweep) is also the bands' thread's to send
            self._send_views(live, content, ("top",), "", {})
            if content.sweep is not None:
                live.sweep = content.sweep
        self._send_views(live, content, ("run",), root, at)
        roots = Roots(f"run #{generation}", root, at)
        before = self._move_to_before(live) if live.previous is not None else None
        with self._layout_lock:
            live.before, live.previous = before, (content, roots)
            self._send_layout(live)
        live.rec.flush(timeout_sec=10)
        return live, roots

    def _move_to_before(self, live: LiveRecording) -> tuple[Content, Roots]:
        """The run before, its compact tab's ``fixed`` layers logged at ``BEFORE_ROOT``
        (the newest run has logged over them at ``FIXED_ROOT``)."""
        from .views.registry import VIEWS
        content, roots = live.previous
        moved: dict[str, str] = {}
        for view in VIEWS:
            if view.live == "run" and view.fixed and view.compact:
                self._send_fixed(live, view.layers(content), BEFORE_ROOT, moved)
        return content, dataclasses.replace(roots, layers={**roots.layers, **moved})

    def _send_layout(self, live: LiveRecording) -> None:
        from .layout import blueprint
        content, roots = live.previous
        if live.sweep is not None:   # the layout shows the sweep the recording holds
            content = dataclasses.replace(content, sweep=live.sweep)
        live.blueprints.send(blueprint(content, roots, live.before))

    def sweep_for(self, clip: str, result: pipeline.Result) -> SweepBands | None:
        """The panel's sweep of the picker's ``clip`` at ``result``'s parameters, if one
        has arrived (keyed by the picker's name: two clips may share a detections name)."""
        with self._lock:
            return self._sweeps.get((clip, result.params))

    def log_sweep(self, clip: str, sweep: SweepBands) -> None:
        """Keep ``sweep`` (the panel's, ``bands.py``) for exports and fresh recordings
        of its clip and parameters, and log it into ``clip``'s live recording (the
        picker's name); the first time, send the layout again with the sweep's views
        in it (a layout holds them only once there is a sweep to show)."""
        with self._lock:
            self._sweeps[clip, sweep.params] = sweep
            while len(self._sweeps) > KEPT_SWEEPS:
                self._sweeps.popitem(last=False)
        with self._layout_lock:
            live = self._live
            if live is None or live.clip != clip:
                return
            from .views.sweep import sweep_layer
            self._send_top(live, [sweep_layer(sweep)])
            shown, live.sweep = live.sweep, sweep
            if shown is None and live.previous is not None:
                self._send_layout(live)

    def _overtaken(self) -> bool:
        with self._lock:
            return self._pending is not None  # a newer change waits: its run will send instead

    def _live_for(self, clip_name: str, opened: OpenClip, content: Content, generation: int) -> LiveRecording:
        live = self._live
        if live is None or live.clip != clip_name or live.runs_bytes >= self.recording_budget:
            live = self._start_recording(clip_name, opened, content, generation)
        live.runs += 1
        return live

    def _send_views(self, live: LiveRecording, content: Content, when: tuple[str, ...], root: str,
                    at: dict[str, str]) -> None:
        """Log the layers of the views the live recording sends ``when`` (``View.live``)."""
        from .views.registry import VIEWS
        for view in VIEWS:
            if view.live == "top" and view.live in when:
                self._send_top(live, view.layers(content))
            elif view.live in when and view.fixed:
                self._send_fixed(live, view.layers(content), FIXED_ROOT, at)
            elif view.live in when:
                self._send_layers(live, view.layers(content), root, at)

    @staticmethod
    def _send_top(live: LiveRecording, layers) -> None:
        """Log each layer at the top of ``live`` unless its entities there show that key
        already: they are static, so the newest logged replaces the one before, and a
        key sent once may have been replaced since."""
        for layer in layers:
            if live.top.get(layer.name) != layer.key:
                layer.log(live.rec, "")
                live.top[layer.name] = layer.key

    @staticmethod
    def _send_fixed(live: LiveRecording, layers, root: str, at: dict[str, str]) -> None:
        """Log each layer at ``root`` unless that root shows its key already (a view
        that reads latest-at shows the newest logged); note where each one is."""
        for layer in layers:
            if layer.key is None or live.fixed.get((root, layer.name)) != layer.key:
                layer.log(live.stream, root)
                live.fixed[root, layer.name] = layer.key
            at[layer.name] = root

    @staticmethod
    def _send_layers(live: LiveRecording, layers, root: str, at: dict[str, str]) -> None:
        """Log each layer the recording lacks under ``root``; note where each one is.
        A layer without a key is logged anew under ``root`` every time."""
        for layer in layers:
            if layer.key is None:
                layer.log(live.stream, root)
                continue
            if (layer.name, layer.key) not in live.sent:
                layer.log(live.stream, root)
                live.sent[layer.name, layer.key] = root
            at[layer.name] = live.sent[layer.name, layer.key]

    def _start_recording(self, clip_name: str, opened: OpenClip, content: Content,
                         generation: int) -> LiveRecording:
        """A new recording for the clip, holding the views no parameter changes."""
        from .layout import blueprint_sender
        from .chunk_cache import cached_clip_chunks
        from .recording import new_recording
        if self._live is not None:
            self._live.rec.disconnect()
        self._progress(f"opening {clip_name}: sending the video and boxes to the viewer…")
        if opened.layers is None:
            opened.layers = cached_clip_chunks(content)   # built once per detections and code, then read from disk
        rec = new_recording(f"{clip_name} (runs from #{generation})")
        self.connect(rec)
        rec.send_chunks(opened.layers)
        self._live = LiveRecording(clip_name, rec, blueprint_sender(rec), RunStream(rec))
        return self._live

    def spend(self, what: str) -> None:
        """Buttons that write files are bounded per session: a runaway client (or page) cannot fill the disk."""
        with self._lock:   # viser runs button callbacks on a thread pool
            self.writes[what] = self.writes.get(what, 0) + 1
            spent = self.writes[what]
        if spent > MAX_WRITES:
            raise RuntimeError(f"{what}: {MAX_WRITES} already this session; restart the panel for more")

    def export(self) -> Path:
        """The newest run as a one-run ``.rrd`` (with the panel's sweep of it, when one has arrived)."""
        from .recording import write_rrd
        self.spend("export")
        outcome = self.latest
        if outcome is None:
            raise RuntimeError("nothing has run yet")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.export_dir / f"{outcome.clip}-{stamp}-{outcome.generation}.rrd"
        self._refuse_clash(path, outcome.clip)
        return write_rrd(outcome.result, path, self.clip(outcome.clip).video, outcome.truth,
                         self.sweep_for(outcome.clip, outcome.result))

    def save_params(self) -> Path:
        self.spend("save parameters")
        outcome = self.latest
        params = outcome.params if outcome else Params()
        path = self.export_dir / "params.toml"
        if outcome is not None:
            self._refuse_clash(path, outcome.clip)
        params.save_toml(path)
        return path

    def _refuse_clash(self, path: Path, clip: str) -> None:
        """An export never overwrites the files of the clip it came from."""
        from .clip import input_files
        from .outputs import refuse_clashes
        refuse_clashes({"export": path}, input_files(self.clip(clip)))
