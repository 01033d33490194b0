"""``collabviz tune CLIP`` / ``collabviz demo``: tune parameters live.

A viser panel (127.0.0.1) with one control per ``pipeline.Params`` field,
generated from the dataclass, and the Rerun web viewer beside it (a child
process, also on 127.0.0.1). Every change re-runs the pipeline from cached
detections and sends a *new* recording to the viewer.

``TuningSession`` holds the state (cached clips, the latest request, the
latest outcome) and a single worker thread: requests are debounced, the
worker always takes the newest, and an outcome that a newer request has
overtaken is dropped, never shown. ``Panel`` is the GUI: a few declarative
lines and thin callbacks.
"""

from __future__ import annotations

import dataclasses
import threading
import time
import webbrowser
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import pipeline
from pipeline import Params, ParamsError
from pipeline import params as params_mod

from .clip import ClipInput, open_clip, verdict

if TYPE_CHECKING:  # rerun loads only when a run is recorded
    from .recording import Truth

SAMPLE_CLIPS = Path(__file__).resolve().parent.parent / "sample_clips"
DEMO_CLIP = "l-not-touching-the-bowl"


@dataclass(frozen=True)
class Outcome:
    generation: int
    clip: str
    params: Params
    result: pipeline.Result
    truth: Truth | None
    latency_s: float          # request → recording sent


class TuningSession:
    def __init__(self, clips: dict[str, Path], grpc_url: str | None = None,
                 export_dir: Path = Path("collabviz-exports"), debounce_s: float = 0.03,
                 on_outcome: Callable[[Outcome, Outcome | None], None] | None = None):
        self.clip_paths = clips
        self.grpc_url = grpc_url
        self.export_dir = Path(export_dir)
        self.debounce_s = debounce_s
        self.on_outcome = on_outcome
        self.model = pipeline.ActionModel.default()
        self._clips: dict[str, ClipInput] = {}
        self._lock = threading.Condition()
        self._pending: tuple[int, str, Params, float] | None = None
        self._generation = 0
        self._busy = False
        self._closed = False
        self.latest: Outcome | None = None
        self.runs = 0
        self._worker = threading.Thread(target=self._loop, name="collabviz-tune", daemon=True)
        self._worker.start()

    def clip(self, name: str) -> ClipInput:
        if name not in self._clips:  # detections load once per clip, then every re-run is cached
            self._clips[name] = open_clip(self.clip_paths[name])
        return self._clips[name]

    def request(self, clip: str, params: Params) -> int:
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
        from .recording import blueprint, log_result, new_recording
        clip = self.clip(clip_name)
        result = pipeline.run(clip.detections, params, self.model)
        truth = verdict(clip, result)
        with self._lock:
            overtaken = self._pending is not None  # a newer change waits: its run will send instead
        if self.grpc_url is not None and not overtaken:
            rec = new_recording(f"{clip_name} #{generation}")
            rec.connect_grpc(self.grpc_url, default_blueprint=blueprint(result, truth))
            log_result(rec, result, clip.video, truth)
            rec.flush(timeout_sec=10)
            rec.disconnect()
        self.runs += not overtaken
        return Outcome(generation, clip_name, params, result, truth, time.perf_counter() - asked)

    def export(self) -> Path:
        from .recording import write_rrd
        outcome = self.latest
        if outcome is None:
            raise RuntimeError("nothing has run yet")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.export_dir / f"{outcome.clip}-{stamp}-{outcome.generation}.rrd"
        return write_rrd(outcome.result, path, self.clip(outcome.clip).video, outcome.truth)

    def save_params(self) -> Path:
        outcome = self.latest
        params = outcome.params if outcome else Params()
        path = self.export_dir / "params.toml"
        params.save_toml(path)
        return path


def results_markdown(outcome: Outcome, previous: Outcome | None) -> str:
    r = outcome.result
    lines = []
    if outcome.truth is not None:
        mark = "correct" if outcome.truth.correct else "INCORRECT"
        lines += [f"**{mark}** against truth.json", ""]
    lines.append(f"run #{outcome.generation}: {len(r.sentences)} sentence(s), "
                 f"{outcome.latency_s * 1e3:.0f} ms from change to recording")
    for n, s in enumerate(r.sentences, 1):
        lines += ["", f"**[{n}]** `{' '.join(s.tokens)}`  (frames {s.start}–{s.end})"]
        if s.parse is not None:
            lines += [f"- `{c}`" for c in s.parse.commands]
    if outcome.truth is not None and not outcome.truth.correct:
        if outcome.truth.missing:
            lines += ["", "missing: " + "; ".join(f"`{' '.join(t)}`" for t in outcome.truth.missing)]
        if outcome.truth.extra:
            lines += ["", "not in the truth: " + "; ".join(f"`{' '.join(t)}`" for t in outcome.truth.extra)]
    if previous is not None and previous.clip == outcome.clip:
        before = {" ".join(s.tokens) for s in previous.result.sentences}
        after = {" ".join(s.tokens) for s in r.sentences}
        changed = [f"{k}: {a} → {b}" for k, a, b in _param_changes(previous.params, outcome.params)]
        lines += ["", "**since the previous run**" + (f" ({', '.join(changed)})" if changed else "")]
        lines += [f"- added `{t}`" for t in sorted(after - before)]
        lines += [f"- removed `{t}`" for t in sorted(before - after)]
        if before == after:
            lines.append("- same sentences")
    return "\n".join(lines)


def _param_changes(a: Params, b: Params):
    for f in params_mod.fields():
        x, y = getattr(a, f.name), getattr(b, f.name)
        if x != y:
            yield f.name, x, y


class Panel:
    """The viser GUI; every control is generated from the Params fields."""

    def __init__(self, server, session: TuningSession, clip: str, viewer_url: str | None):
        self.server, self.session = server, session
        gui = server.gui
        gui.configure_theme(control_width="large", show_share_button=False, show_logo=False)
        gui.add_markdown("## collabviz — tune the pipeline\nEvery change re-runs from cached detections "
                         "and sends a new recording to the Rerun viewer.")
        self.clip = gui.add_dropdown("clip", sorted(session.clip_paths), initial_value=clip)
        self.controls: dict[str, object] = {}
        with gui.add_folder("parameters"):
            for f in params_mod.fields():
                self.controls[f.name] = self._control(gui, f)
        with gui.add_folder("actions"):
            export = gui.add_button("export .rrd", icon="download")
            save = gui.add_button("save parameters (TOML)", icon="device-floppy")
            reset = gui.add_button("reset to defaults", icon="restore")
        self.status = gui.add_markdown("")
        with gui.add_folder("results"):
            self.results = gui.add_markdown("_running…_")
        if viewer_url is not None:
            with gui.add_folder("Rerun viewer"):
                gui.add_markdown(f"[open the viewer in its own tab]({viewer_url})")
                gui.add_html(f'<iframe src="{viewer_url}" style="width:100%;height:70vh;border:0"></iframe>')

        for handle in [self.clip, *self.controls.values()]:
            handle.on_update(lambda _event: self.changed())
        export.on_click(lambda _e: self._report(lambda: f"exported `{session.export()}`"))
        save.on_click(lambda _e: self._report(lambda: f"saved `{session.save_params()}`"))
        reset.on_click(lambda _e: self.reset())

    @staticmethod
    def _control(gui, f: dataclasses.Field):
        meta, label = f.metadata, f.name
        hint = f"{meta['help']}" + (f" [{meta['unit']}]" if meta["unit"] else "")
        if meta["choices"]:
            return gui.add_dropdown(label, list(meta["choices"]), initial_value=f.default, hint=hint)
        return gui.add_slider(label, min=meta["min"], max=meta["max"], step=meta["step"],
                              initial_value=f.default, hint=hint)

    def params(self) -> Params:
        return Params.from_dict({name: h.value for name, h in self.controls.items()}, source="panel")

    def changed(self) -> None:
        try:
            params = self.params()
        except ParamsError as exc:  # refused, with the reason; the last good run stays shown
            self.status.content = f"**refused:** {exc}"
            return
        self.status.content = ""
        self.session.request(self.clip.value, params)

    def reset(self) -> None:
        for f in params_mod.fields():
            self.controls[f.name].value = f.default
        self.changed()

    def _report(self, action: Callable[[], str]) -> None:
        try:
            self.status.content = action()
        except Exception as exc:  # noqa: BLE001
            self.status.content = f"**refused:** {exc}"

    def show(self, outcome, previous) -> None:
        if isinstance(outcome, Exception):
            self.status.content = f"**run failed:** {outcome}"
            return
        self.results.content = results_markdown(outcome, previous)


def clip_choices(clip: Path | None) -> dict[str, Path]:
    clips = {p.name: p for p in sorted(SAMPLE_CLIPS.iterdir()) if (p / "detections.json").exists()} \
        if SAMPLE_CLIPS.is_dir() else {}
    if clip is not None:
        clips[clip_name(clip)] = clip
    return clips


def clip_name(clip: Path) -> str:
    return clip.name if clip.is_dir() else clip.stem


def serve(clip: Path | None, host: str = "127.0.0.1", port: int = 8080, open_browser: bool = True,
          with_viewer: bool = True, ready: Callable[[str], None] | None = None, detector_args=None):
    """Start viewer, session and panel; returns (server, panel, session, viewer). Caller stops them."""
    import viser
    from .viewer import RerunWebViewer
    clips = clip_choices(clip)
    if not clips:
        from .cli import UserError
        raise UserError("no clips to tune: give a clip directory or detections file")
    start = clip_name(clip) if clip is not None else DEMO_CLIP
    if start not in clips:
        start = sorted(clips)[0]
    open_clip(clips[start], detector_args)  # fail fast (or detect a video once) before any server starts
    viewer = RerunWebViewer(host=host).start() if with_viewer else None
    try:
        session = TuningSession(clips, viewer.grpc_url if viewer else None)
        server = viser.ViserServer(host=host, port=port, verbose=False)
        panel = Panel(server, session, start, viewer.web_url if viewer else None)
        session.on_outcome = panel.show
        panel.changed()
    except BaseException:
        if viewer:
            viewer.stop()
        raise
    url = f"http://{host}:{server.get_port()}"
    if ready:
        ready(url)
    if open_browser:
        webbrowser.open(url)
    return server, panel, session, viewer


def add_commands(sub) -> None:
    for name, help_text in (("tune", "a live tuning panel (viser) with the Rerun viewer beside it"),
                            ("demo", "the tuning panel on sample clip (l), the bowl that only looks held")):
        p = sub.add_parser(name, help=help_text)
        if name == "tune":
            p.add_argument("clip", help="a clip directory, detections file, or video (its cached detections)")
        p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
        p.add_argument("--port", type=int, default=8080, help="panel port (default 8080)")
        p.add_argument("--no-browser", action="store_true", help="do not open a browser")
        if name == "tune":
            from .detect_cli import add_detector_arguments
            add_detector_arguments(p)
        p.set_defaults(handler=cmd_tune)


def _stop_on_sigterm() -> None:
    import signal

    def interrupt(*_):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)


def cmd_tune(args) -> int:
    _stop_on_sigterm()
    clip = Path(args.clip) if getattr(args, "clip", None) else SAMPLE_CLIPS / DEMO_CLIP
    server, panel, session, viewer = serve(
        clip, host=args.host, port=args.port, open_browser=not args.no_browser,
        ready=lambda url: print(f"collabviz panel: {url}", flush=True),
        detector_args=args if getattr(args, "clip", None) else None)
    if viewer is not None:
        print(f"Rerun viewer:    {viewer.web_url}", flush=True)
    print("Ctrl-C stops the panel and the viewer.", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
        server.stop()
        if viewer is not None:
            viewer.stop()
    return 0
