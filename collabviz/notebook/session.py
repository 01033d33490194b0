"""``cv.open(clip)``: one clip in the tool's live ``TuningSession``, as a notebook object.

Every re-run (``s.set``, a slider of ``s.panel()``) is a ``TuningSession.request``:
the same debounced worker, the same incremental pipeline, and with ``s.viewer()``
shown the same live recording (its layers sent only when a run changed them) as
``collabviz tune``. So a change in a notebook costs what it costs in the panel
(``collabviz bench``, case ``notebook``).

The session records nothing until a viewer is asked for: ``s.viewer()`` points
the session's ``connect`` at the notebook widget, and the next run opens the
clip's recording in it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

import pipeline
from pipeline import Params, ParamsError
from pipeline import params as params_mod

from ..controls import changes
from ..session import Outcome, TuningSession
from . import html, tables

#: how long ``open``/``set`` wait for a run (the first run of an 18,000-frame clip takes seconds)
RUN_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class Run:
    """One run's result, its verdict and its tables (``s.result``)."""

    result: pipeline.Result
    truth: Any = None            # collabviz.truth.Verdict, or None without truth.json
    params: Params | None = None

    @property
    def sentences(self):
        return self.result.sentences

    def sentences_df(self) -> pd.DataFrame:
        return tables.sentences_df(self.result, self.truth)

    def links_df(self) -> pd.DataFrame:
        return tables.links_df(self.result)

    def ownership_df(self) -> pd.DataFrame:
        return tables.ownership_df(self.result)


class ExplainView:
    """``s.explain(i)``: the evidence chain of sentence ``i`` (1-based; None: every
    sentence and every missing one), as HTML in a notebook and as a dict."""

    def __init__(self, explanation, index: int | None):
        self.explanation, self.index = explanation, index

    def _sentences(self):
        return [e for e in self.explanation.sentences if self.index is None or e.index == self.index]

    def to_dict(self) -> dict:
        doc = self.explanation.to_dict()
        if self.index is not None:
            return {"sentences": [s.to_dict() for s in self._sentences()], "missing": doc["missing"]}
        return doc

    def _repr_html_(self) -> str:
        parts = [html.sentence_html(e) for e in self._sentences()]
        if self.index is None:
            parts.append(html.missing_html(self.explanation))
        return "".join(parts)

    def __repr__(self) -> str:
        from pipeline.explain import text
        return text(self.explanation, self.index)


class Session:
    """A clip in a live ``TuningSession``; made by ``open``."""

    def __init__(self, name: str, path: Path, params: Params, export_dir: Path | None = None):
        self.name, self.path = name, path
        self._export_dir = export_dir
        self._panel = None
        self._listeners: list = []       # the panels: .show(each outcome), .show_params(s.set's), .close()
        self._failure: BaseException | None = None
        self._viewer = None
        self._explained: tuple[int, Any] | None = None
        self.tuning = TuningSession({name: path}, on_outcome=self._outcome)
        try:
            self.tuning.clip(name)          # a bad clip fails here, in one line, before any run
            self._run(params)
        except BaseException:
            self.tuning.close()
            raise

    # --- running ---------------------------------------------------------------
    def _outcome(self, outcome, previous) -> None:
        """The session's worker thread: every run's outcome, or what a run raised."""
        if isinstance(outcome, BaseException):
            self._failure = outcome
        for listener in list(self._listeners):
            listener.show(outcome)

    def request(self, params: Params) -> int:
        """Queue a run with ``params`` and return at once (the panel's sliders)."""
        return self.tuning.request(self.name, params)

    def _run(self, params: Params) -> Outcome:
        self._failure = None
        generation = self.request(params)
        outcome = self.tuning.wait_idle(RUN_TIMEOUT_S)
        if outcome is None or outcome.generation < generation:
            failure = self._failure
            raise RuntimeError(f"{self.name}: the run failed: {failure}") from failure
        return outcome

    def set(self, **knobs) -> "Session":
        """Re-run with these knobs changed (names and values as ``pipeline.Params``;
        ``preset="contact"`` starts from a preset). The viewer and the panels follow."""
        preset = knobs.pop("preset", None)
        base = params_mod.preset(preset) if preset is not None else self.params
        params = Params.from_dict({**base.to_dict(), **knobs}, source="s.set")
        self._run(params)
        for listener in list(self._listeners):
            listener.show_params(params)
        return self

    def reset(self) -> "Session":
        return self.set(**Params().to_dict())

    @property
    def latest(self) -> Outcome:
        return self.tuning.latest

    @property
    def params(self) -> Params:
        return self.latest.params

    @property
    def result(self) -> Run:
        o = self.latest
        return Run(o.result, o.truth, o.params)

    @property
    def verdict(self):
        return self.latest.truth

    # --- showing -----------------------------------------------------------------
    def _repr_html_(self) -> str:
        return html.run_html(self.name, self.latest, changes(Params(), self.params))

    def __repr__(self) -> str:
        o = self.latest
        mark = "" if o.truth is None else (" correct" if o.truth.correct else " INCORRECT")
        lines = [f"<collabviz session {self.name}: run #{o.generation}{mark}>"]
        lines += [f"  [{n}] {' '.join(s.tokens)}" for n, s in enumerate(o.result.sentences, 1)]
        return "\n".join(lines)

    def viewer(self, height: int = 640):
        """The Rerun viewer inline (rerun-notebook), fed by this session's live
        recording: each later run sends what it changed. One widget per session
        (shown again if asked again); its code is served from this machine and its
        update check is off (``assets.py``)."""
        if self._viewer is None:
            from .assets import InlineViewer, viewer_widget_module
            notebook = viewer_widget_module()
            self._viewer = InlineViewer(notebook.Viewer(width="auto", height=height, use_global_recording=False))
            self.tuning.connect = lambda rec: self._viewer.viewer.add_recording(rec)
            self._run(self.params)   # a fresh run: it opens the clip's recording in the widget
        return self._viewer

    def panel(self):
        """ipywidgets: a slider or dropdown per ``pipeline.Params`` knob (the tuning
        panel's controls, ``collabviz/controls.py``), a preset dropdown, per-slider
        bands, and the newest run's sentences. One panel per session (shown again if
        asked again)."""
        if self._panel is None:   # one per session, as the viewer: its band worker is a process
            from .widgets import Panel
            self._panel = Panel(self)
            self._listeners.append(self._panel)
        return self._panel.widget

    # --- evidence, sweeps, exports -------------------------------------------------
    def explain(self, sentence: int | None = None) -> ExplainView:
        """Why sentence ``sentence`` (1-based, as listed) exists; None: every sentence,
        and why each sentence the truth expects is missing."""
        from pipeline.explain import explain
        o = self.latest
        if self._explained is None or self._explained[0] != o.generation:
            truth = o.truth
            self._explained = (o.generation, explain(o.result, truth.missing if truth else (),
                                                     truth.extra if truth else ()))
        expl = self._explained[1]
        if sentence is not None and not 1 <= sentence <= len(expl.sentences):
            raise ParamsError(f"{self.name}: sentence {sentence}: the run has {len(expl.sentences)} sentence(s)")
        return ExplainView(expl, sentence)

    def sweep(self, knob: str, values=None, over: str | Path | None = None, objective: str | None = None) -> pd.DataFrame:
        """``collabviz sweep`` of one knob (``values``, default its slider's whole
        range) with the others at this session's values, over this clip or over
        ``over`` (a clip folder or a folder of clips, e.g. ``"sample_clips"``)."""
        from ..samples import resolve
        from ..sweep import ClipEvaluator, axis, field, load_clips, sweep
        field(knob)
        if over is None:
            clip = self.tuning.clip(self.name)
            evaluators = [ClipEvaluator(self.name, clip.detections, clip.truth, self.tuning.model)]
        else:
            evaluators = load_clips(resolve(over), self.tuning.model)
        frames = max(ev.frames for ev in evaluators)
        spelled = None if values is None else ",".join(str(v) for v in values)
        done = sweep(evaluators, [axis(knob, spelled, None, frames)], self.params, objective=objective)
        return tables.sweep_df(done)

    def export(self, folder: str | Path | None = None) -> Path:
        """The newest run as a self-contained ``.rrd`` (the panel's export button),
        in ``folder`` (default: the ``export_dir`` given to ``open``, else the
        system's temporary folder); never beside the clip's own files."""
        if folder is not None:
            self._export_dir = Path(folder)
        elif self._export_dir is None:
            self._export_dir = Path(tempfile.mkdtemp(prefix="collabviz-exports-"))
        self.tuning.export_dir = self._export_dir
        return self.tuning.export()

    def close(self) -> None:
        for listener in self._listeners:
            listener.close()
        self._listeners.clear()
        self._panel = None
        self.tuning.close()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _params(preset: str | None, params: str | Path | None, knobs: dict) -> Params:
    base = params_mod.preset(preset or "paper")
    if params is not None:
        base = Params.load_toml(params, base=base)
    return Params.from_dict({**base.to_dict(), **knobs}, source="open") if knobs else base


def open(clip: str | Path, preset: str | None = None, params: str | Path | None = None,
         export_dir: str | Path | None = None, **knobs) -> Session:
    """A clip as the command line names it (``collabviz run CLIP``): a bundled clip's
    name, a clip folder, a detections file, or a video with cached detections
    (``collabviz detect`` makes them). ``preset``, a ``params`` TOML file and knobs
    set the first run's parameters (in that order)."""
    from ..samples import resolve
    from ..app import clip_name
    path = resolve(clip)
    return Session(clip_name(path), path, _params(preset, params, knobs),
                   Path(export_dir) if export_dir is not None else None)


def eval(folder: str | Path = "sample_clips", preset: str | None = None, params: str | Path | None = None,
         **knobs) -> pd.DataFrame:
    """``collabviz eval FOLDER`` as a per-clip table (``tables.eval_df``): every clip
    folder with truth.json below ``folder``; its totals in ``.attrs``."""
    from ..errors import UserError
    from ..evaluate import clip_dirs, evaluate
    from ..samples import resolve
    root = resolve(folder)
    if not root.is_dir() or not clip_dirs(root):
        raise UserError(f"{root}: no clip directories (detections.json + truth.json) below it")
    return tables.eval_df(evaluate(root, _params(preset, params, knobs)))
