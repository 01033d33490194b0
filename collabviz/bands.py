"""The tuning panel's per-slider bands, and the sweep in the recording.

Under each slider, its whole range with the other parameters at their
current values: green where the clip on screen is correct, red where not,
and one thin blue line per current sentence where that sentence is
generated; with "all sample clips" on, how many of the clips are correct
along the range. ``sweep.clip_bands``/``sweep.set_bands`` compute them.

They are computed in a child process (``BandWorker``), niced, so the
panel's own re-run never waits for them (nor for the GIL); every change
sends a request, and the newest request cancels the sweep in progress.

In the recording (``views/sweep.py``): the session gets each clip's sweep as
it arrives (``TuningSession.log_sweep``), logs it into its live recording of
the clip and passes it to the exports of that clip and parameters. The app
(``app.py``) starts and stops the bands with the panel and the session.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from pipeline import Params, ParamsError, markup
from pipeline import params as params_mod

from .compat.viser import container_of
from .sweep import Band, Cancelled, ClipEvaluator, band_range, clip_bands, format_value, set_bands

GREEN, RED, BLUE, GREY = "#2e7d32", "#e57373", "#1565c0", "#e3e3e3"


# --- the worker process ------------------------------------------------------

@dataclass(frozen=True)
class Request:
    generation: int
    clip: str                      # path of the clip on screen
    params: dict
    clip_set: tuple[str, ...] = ()  # paths, for "all sample clips"


@dataclass(frozen=True)
class Ready:
    generation: int
    kind: str                      # "clip" (one clip's bands) or "set" (clips correct)
    clip: str
    params: dict
    bands: dict[str, Band]
    seconds: float
    error: str | None = None
    done: bool = True              # "set" bands arrive one parameter at a time
    clip_name: str = ""            # the detections' clip name (what exports look the bands up by)


def _evaluator(cache: dict, path: str, model) -> ClipEvaluator:
    from .clip import open_clip
    p = Path(path)
    det_file = p / "detections.json" if p.is_dir() else p
    stamp = det_file.stat().st_mtime_ns
    hit = cache.get(path)
    if hit is None or hit[0] != stamp:
        clip = open_clip(p)
        cache[path] = hit = (stamp, ClipEvaluator(p.name if p.is_dir() else p.stem, clip.detections,
                                                  clip.truth, model))
    return hit[1]


def _serve(requests, results) -> None:
    """The child process: take the newest request, sweep, send. A request
    waiting in the pipe means a newer change: it cancels the sweep in progress."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the panel's to handle; EOF ends us
    import pipeline
    model = pipeline.ActionModel.default()
    cache: dict = {}
    cancelled = requests.poll
    while True:
        try:
            req = requests.recv()
            while req is not None and requests.poll():
                req = requests.recv()
        except (EOFError, OSError):
            return
        if req is None:
            return
        gen = req.generation
        started = time.perf_counter()
        try:
            params = Params.from_dict(req.params)
            names = [f.name for f in params_mod.fields()]
            ev = _evaluator(cache, req.clip, model)
            partial: dict[str, Band] = {}
            for i, name in enumerate(names):  # one slider at a time: bands appear as they are ready
                partial.update(clip_bands(ev, params, [name], cancelled=cancelled))
                results.send(Ready(gen, "clip", req.clip, req.params, dict(partial),
                                   time.perf_counter() - started, done=i == len(names) - 1,
                                   clip_name=ev.detections.clip.name))
            if req.clip_set:
                evs = [_evaluator(cache, p, model) for p in req.clip_set]
                evs = [ev for ev in evs if ev.truth is not None]
                partial = {}
                for i, name in enumerate(names):
                    partial.update(set_bands(evs, params, [name], cancelled=cancelled))
                    results.send(Ready(gen, "set", req.clip, req.params, dict(partial),
                                       time.perf_counter() - started, done=i == len(names) - 1))
        except Cancelled:
            continue
        except (EOFError, OSError, BrokenPipeError):
            return
        except Exception as exc:  # noqa: BLE001 - reported in the panel; the worker lives on
            results.send(Ready(gen, "clip", req.clip, req.params, {}, time.perf_counter() - started,
                               error=f"{type(exc).__name__}: {exc}"))


def _child_main(read_fd: int, write_fd: int) -> None:
    from multiprocessing.connection import Connection
    _serve(Connection(read_fd, writable=False), Connection(write_fd, readable=False))


class BandWorker:
    """One child process computing bands; ``request`` never blocks, and only
    the newest request's results reach ``on_ready`` (on a reader thread).

    A plain ``python -c`` child with two pipes, not multiprocessing's spawn:
    spawn re-imports the parent's main script, and fork is unsafe in a process
    running threads (viser's, the session's)."""

    def __init__(self, on_ready: Callable[[Ready], None]):
        import subprocess
        import sys
        from multiprocessing.connection import Connection
        self.on_ready = on_ready
        req_r, req_w = os.pipe()
        res_r, res_w = os.pipe()
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p or os.getcwd() for p in sys.path)
        code = ("import os, sys; os.nice(10); from collabviz.bands import _child_main; "  # niced before its imports
                "_child_main(int(sys.argv[1]), int(sys.argv[2]))")
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", code, str(req_r), str(res_w)],
                                          pass_fds=(req_r, res_w), env=env, stdin=subprocess.DEVNULL)
        finally:
            os.close(req_r)
            os.close(res_w)
        self._requests = Connection(req_w, readable=False)
        self._results = Connection(res_r, writable=False)
        self._send = threading.Lock()
        self.generation = 0
        self.errors: list[str] = []  # what showing results raised (tests read it)
        self._reader = threading.Thread(target=self._read, name="collabviz-bands-reader", daemon=True)
        self._reader.start()

    def request(self, clip: Path | str, params: Params, clip_set: tuple = ()) -> int:
        """Queue a sweep; its arrival in the pipe cancels the one in progress."""
        with self._send:
            self.generation += 1
            self._requests.send(Request(self.generation, str(clip), params.to_dict(),
                                        tuple(map(str, clip_set))))
            return self.generation

    def _read(self) -> None:
        while True:
            try:
                msg = self._results.recv()
            except (EOFError, OSError):
                return
            if msg.generation == self.generation:
                try:
                    self.on_ready(msg)
                except Exception as exc:  # noqa: BLE001 - a display error must not kill the reader
                    self.errors.append(f"{type(exc).__name__}: {exc}")
                    print(f"collabviz bands: {self.errors[-1]}")

    def close(self) -> None:
        with self._send:
            try:
                self._requests.send(None)
                self._requests.close()
            except (OSError, ValueError):
                pass
        try:
            self._proc.wait(timeout=5)
        except Exception:  # noqa: BLE001
            self._proc.kill()
            self._proc.wait(timeout=5)


# --- drawing a band ----------------------------------------------------------

def _edges(band: Band, f) -> list[float]:
    """Left edge of each value's segment, and the right end, in percent of the slider."""
    n = len(band.values)
    if f.metadata["choices"]:
        return [100.0 * i / n for i in range(n + 1)]
    lo, hi = f.metadata["min"], f.metadata["max"]
    span = (hi - lo) or 1.0
    v = [float(x) for x in band.values]
    mids = [lo] + [(a + b) / 2 for a, b in zip(v, v[1:])] + [hi]
    return [100.0 * (m - lo) / span for m in mids]


def _strip(edges: list[float], colours: list[str], titles: list[str], height: int) -> str:
    cells, i = [], 0
    while i < len(colours):
        j = i
        while j + 1 < len(colours) and colours[j + 1] == colours[i] and titles[j + 1] == titles[i]:
            j += 1
        width = edges[j + 1] - edges[i]
        cells.append(f'<div title="{markup.text(titles[i])}" style="width:{width:.3f}%;background:{colours[i]}"></div>')
        i = j + 1
    return f'<div style="display:flex;height:{height}px;margin-top:1px">{"".join(cells)}</div>'


def _marker(band: Band, f) -> str:
    if f.metadata["choices"]:
        n = len(band.values)
        i = band.values.index(band.current) if band.current in band.values else 0
        x = 100.0 * (i + 0.5) / n
    else:
        lo, hi = f.metadata["min"], f.metadata["max"]
        x = 100.0 * (float(band.current) - lo) / ((hi - lo) or 1.0)
    return (f'<div style="position:absolute;left:calc({x:.3f}% - 1px);top:-2px;bottom:-2px;width:2px;'
            f'background:#000"></div>')


def band_html(f, band: Band | None, numbers: dict[str, int], set_band: Band | None = None,
              note: str = "", stale: bool = False) -> str:
    """One slider's band: verdict strip, a strip per current sentence, the
    ranges as text (``data-*`` attributes carry them too)."""
    if band is None:
        return f'<div data-band="{f.name}" style="font-size:11px;color:#888;margin:-6px 0 6px 0">{note}</div>'
    edges = _edges(band, f)
    rows, text, attrs = [], [], {}
    vals = [format_value(v) for v in band.values]
    if band.correct:
        rows.append(_strip(edges, [GREEN if c else RED for c in band.correct],
                           [f"{f.name} = {v}: {'correct' if c else 'wrong'}" for v, c in zip(vals, band.correct)], 7))
        attrs["correct"] = band_range(band, band.correct)
        text.append(f"✓ {attrs['correct']}")
    for s, present in band.sentences.items():
        n = numbers.get(s, 0)
        rows.append(_strip(edges, [BLUE if p else GREY for p in present],
                           [f"[{n}] {s} at {f.name} = {v}: {'yes' if p else 'no'}" for v, p in zip(vals, present)], 3))
        attrs[f"s{n}"] = band_range(band, present)
        text.append(f"[{n}] {attrs[f's{n}']}")
    if set_band is not None and set_band.clips_correct:
        total = max(set_band.clips_total, 1)
        colours = [f"hsl({120 * c / total:.0f},55%,45%)" for c in set_band.clips_correct]
        rows.append(_strip(edges, colours, [f"{f.name} = {v}: {c}/{set_band.clips_total} clips correct"
                                            for v, c in zip(vals, set_band.clips_correct)], 7))
        best = max(set_band.clips_correct)
        where = band_range(set_band, [c == best for c in set_band.clips_correct])
        attrs["clips"] = f"{best}/{set_band.clips_total} at {where}"
        text.append(f"clips: best {attrs['clips']}")
    data = " ".join(f'data-{k}="{markup.text(v)}"' for k, v in attrs.items())
    fade = "opacity:0.4;" if stale else ""
    return (f'<div data-band="{f.name}" data-stale="{int(stale)}" {data} '
            f'style="font-size:11px;line-height:1.25;margin:-6px 0 8px 0;{fade}">'
            f'<div style="position:relative">{"".join(rows)}{_marker(band, f)}</div>'
            f'<div style="display:flex;color:#555;gap:4px"><span style="color:#999">{_end(f, 0)}</span>'
            f'<span style="flex-grow:1;text-align:center">{markup.text(" · ".join(text))}</span>'
            f'<span style="color:#999">{_end(f, 1)}</span></div></div>')


def _end(f, side: int) -> str:
    """The slider's min or max, so the band reads as its own little axis."""
    meta = f.metadata
    if meta["choices"]:
        return ""
    return format_value(meta["max"] if side else meta["min"])


def legend_markdown(sentences: list[str], ready: Ready | None, set_note: str = "") -> str:
    lines = ["**bands** — along each slider, others fixed: green = this clip correct, red = wrong; "
             "blue = the sentence is generated"]
    lines += [f"- [{n}] {markup.code(s)}" for n, s in enumerate(sentences, 1)]
    if ready is not None:
        lines.append(f"\n_computed in {ready.seconds:.2f} s{set_note}_")
    return "\n".join(lines)


# --- in the panel ------------------------------------------------------------

class BandsPanel:
    """The bands under each slider of a ``Panel``: requests on every change,
    shows the newest results, sends them into the run's recording."""

    def __init__(self, gui, controls: dict, clip_handle, session):
        self.gui, self.controls, self.clip_handle, self.session = gui, controls, clip_handle, session
        self.fields = {f.name: f for f in params_mod.fields()}
        self.latest: Ready | None = None
        self.latest_set: Ready | None = None
        self.numbers: dict[str, int] = {}
        self.html: dict[str, Any] = {}
        self.shown: dict[str, Band] = {}
        first = min(controls.values(), key=lambda h: h.order)
        with container_of(gui, first) or nullcontext():
            self.legend = gui.add_markdown("_bands: computing…_", order=first.order - 0.6)
            self.all_clips = gui.add_checkbox(
                "all sample clips", False, order=first.order - 0.5,
                hint="also show, along each slider, how many of the sample clips are correct")
        for name, h in controls.items():
            with container_of(gui, h) or nullcontext():
                self.html[name] = gui.add_html(band_html(self.fields[name], None, {}, note="…"),
                                               order=h.order + 0.5)
        self.worker = BandWorker(self._ready)
        for h in [clip_handle, self.all_clips, *controls.values()]:
            h.on_update(lambda _event: self.changed())
        self.changed()

    def params(self) -> Params | None:
        try:
            return Params.from_dict({n: h.value for n, h in self.controls.items()}, source="panel")
        except ParamsError:
            return None

    def changed(self) -> None:
        params = self.params()
        paths = self.session.clip_paths
        if params is None or self.clip_handle.value not in paths:  # the panel says why (Panel.changed)
            return
        clip_set = tuple(p for p in paths.values() if _has_truth(p)) if self.all_clips.value else ()
        self.latest_set = None
        self.worker.request(paths[self.clip_handle.value], params, clip_set)

    def _ready(self, msg: Ready) -> None:
        if msg.error:
            self.legend.content = f"_bands failed: {markup.text(msg.error)}_"
            return
        left = len(self.fields) - len(msg.bands)
        if msg.kind == "clip":
            self.latest = msg
            sentences = next((list(b.sentences) for b in msg.bands.values()), [])
            self.numbers = {s: n for n, s in enumerate(sentences, 1)}
            note = "" if msg.done else f" so far, {left} slider(s) to go"
            self.legend.content = legend_markdown(sentences, msg, note + (
                "; all clips: next" if self.all_clips.value else ""))
            if msg.done:
                _send_to_viewer(self.session, msg)
        else:
            self.latest_set = msg
            if msg.done and self.latest is not None and self.latest.generation == msg.generation:
                _send_to_viewer(self.session, self.latest, msg)
            note = f"; all {next(iter(msg.bands.values())).clips_total} clips: " + (
                f"{msg.seconds:.2f} s" if msg.done else f"computing… ({left} slider(s) to go)")
            self.legend.content = legend_markdown(list(self.numbers), self.latest, note)
        clip_bands_ = self.latest.bands if self.latest is not None else {}
        set_ = self.latest_set.bands if self.latest_set is not None else {}
        for name, handle in self.html.items():
            band, stale = clip_bands_.get(name), False
            if band is None and self.shown.get(name) is not None:  # not recomputed yet: the old band, dimmed
                band, stale = dataclasses.replace(self.shown[name], sentences={}), True  # old numbering
            if band is not None:
                self.shown[name] = band
            handle.content = band_html(self.fields[name], band, self.numbers, set_.get(name), stale=stale)

    def close(self) -> None:
        self.worker.close()


def _has_truth(path: Path) -> bool:
    p = Path(path)
    return ((p if p.is_dir() else p.parent) / "truth.json").exists()


def add_bands(gui, controls: dict, clip_handle, session) -> BandsPanel:
    """Everything ``Panel`` needs: one call after its controls exist."""
    return BandsPanel(gui, controls, clip_handle, session)


def _send_to_viewer(session, msg: Ready, set_msg: Ready | None = None) -> None:
    """Hand ``msg``'s bands to the session as a ``SweepBands``: it keeps them (for exports and
    fresh recordings) and logs them into its live recording of that clip, where they
    replace the previous sweep (static). This runs on the bands' reader thread."""
    from .views.sweep import SweepBands
    name = next((n for n, p in session.clip_paths.items() if str(p) == msg.clip), None)
    if name is None:
        return
    session.log_sweep(name, SweepBands(msg.clip_name, Params.from_dict(msg.params), msg.bands,
                                  set_msg.bands if set_msg is not None else None))
