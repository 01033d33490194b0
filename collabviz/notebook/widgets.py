"""``s.panel()``: the tuning panel's controls as ipywidgets, beside the session.

The controls are ``collabviz.controls.controls()``, the same list, ranges and
steps as ``collabviz tune``'s viser panel. A change queues a run
(``Session.request``: debounced, the newest wins) and asks the panel's band
worker (``bands.BandWorker``, a niced child process) for the bands under each
slider, drawn by ``bands.band_html`` as in the viser panel. Outcomes arrive on
the session's worker thread; ipywidgets sends the new values from there.
"""

from __future__ import annotations

import threading

import ipywidgets as w

from pipeline import Params, ParamsError, markup
from pipeline import params as params_mod

from ..bands import BandWorker, Ready, band_html
from ..controls import Control, changes, controls
from ..samples import bundled_clips
from . import html

LABEL_WIDTH = "190px"


def control_widget(c: Control) -> w.ValueWidget:
    """One knob's ipywidget: a dropdown for choices, an int or float slider
    otherwise; sends its value when released (a drag is one change)."""
    common = dict(description=c.name, tooltip=c.hint, style={"description_width": LABEL_WIDTH},
                  layout=w.Layout(width="560px"))
    if c.is_choice:
        return w.Dropdown(options=list(c.choices), value=c.default, **common)
    if c.is_int:
        return w.IntSlider(value=c.default, min=c.min, max=c.max, step=c.step, continuous_update=False, **common)
    return w.FloatSlider(value=c.default, min=c.min, max=c.max, step=c.step, continuous_update=False,
                         readout_format=f".{c.decimals}f", **common)


class Panel:
    def __init__(self, session):
        self.session = session
        self.controls = {c.name: c for c in controls()}
        self.fields = {f.name: f for f in params_mod.fields()}
        self.inputs = {name: control_widget(c) for name, c in self.controls.items()}
        self.bands = {name: w.HTML(band_html(self.fields[name], None, {}, note="…")) for name in self.inputs}
        self.preset = w.Dropdown(options=list(params_mod.PRESETS), value=None, description="preset",
                                 tooltip="a named rule set; sets every knob (docs/pipeline.md)",
                                 style={"description_width": LABEL_WIDTH})
        self.all_clips = w.Checkbox(value=False, description="bands over all sample clips", indent=False)
        self.status = w.HTML("")
        self.legend = w.HTML("")
        self.results = w.HTML(html.run_html(session.name, session.latest, []))
        self._quiet = threading.Lock()   # held while controls are set from code: no run per control
        self._numbers: dict[str, int] = {}
        self._clip_bands: dict = {}      # the newest request's bands so far, per knob
        self._set_bands: dict = {}       # and, with "all sample clips", the clips correct
        self.worker = BandWorker(self._bands_ready)
        self.show_params(session.params)   # and the first bands
        rows = [w.VBox([self.inputs[n], self.bands[n]], layout=w.Layout(margin="0 0 2px 0")) for n in self.inputs]
        self.widget = w.HBox([
            w.VBox([self.preset, self.all_clips, self.legend, *rows, self.status],
                   layout=w.Layout(width="600px")),
            w.VBox([self.results], layout=w.Layout(flex="1", margin="0 0 0 16px"))])
        self.widget.add_class("collabviz-panel")
        self.preset.observe(self._preset_chosen, names="value")
        self.all_clips.observe(lambda _change: self._request_bands(self.params()), names="value")
        for widget in self.inputs.values():
            widget.observe(self._changed, names="value")

    # --- from the user ------------------------------------------------------------
    def params(self) -> Params | None:
        values = {name: self.controls[name].value(widget.value) for name, widget in self.inputs.items()}
        try:
            return Params.from_dict(values, source="panel")
        except ParamsError as exc:  # refused, with the reason; the last good run stays shown
            self.status.value = html.error_html(exc)
            return None

    def _changed(self, _change=None) -> None:
        if self._quiet.locked():
            return
        params = self.params()
        if params is None:
            return
        self.status.value = ""
        self.session.request(params)
        self._request_bands(params)

    def _preset_chosen(self, change) -> None:
        if change["new"] is None:
            return
        self.show_params(params_mod.preset(change["new"]), keep_preset=True)
        self._changed()

    def _request_bands(self, params: Params | None) -> None:
        if params is None:
            return
        clip_set, self._set_bands = (), {}
        if self.all_clips.value:
            clip_set = tuple(p for p in bundled_clips().values() if (p / "truth.json").exists())
        self.worker.request(self.session.path, params, clip_set)

    # --- to the user -----------------------------------------------------------------
    def show_params(self, params: Params, keep_preset: bool = False) -> None:
        """Set every control from ``params`` (``s.set``, a preset) without a run per control."""
        with self._quiet:
            for name, widget in self.inputs.items():
                widget.value = getattr(params, name)
            if not keep_preset:
                self.preset.value = next((n for n in params_mod.PRESETS if params_mod.preset(n) == params), None)
        if not keep_preset:
            self._request_bands(params)

    def show(self, outcome) -> None:
        if isinstance(outcome, BaseException):
            self.status.value = html.error_html(f"the run failed: {outcome}")
            return
        self.results.value = html.run_html(self.session.name, outcome, changes(Params(), outcome.params))

    def _bands_ready(self, msg: Ready) -> None:
        if msg.error:
            self.legend.value = html.error_html(f"bands failed: {msg.error}")
            return
        if msg.kind == "clip":
            sentences = next((list(b.sentences) for b in msg.bands.values()), [])
            self._numbers = {s: n for n, s in enumerate(sentences, 1)}
            self._clip_bands = msg.bands
            self.legend.value = legend_html(sentences, msg)
        else:
            self._set_bands = msg.bands
        for name, band in self._clip_bands.items():
            self.bands[name].value = band_html(self.fields[name], band, self._numbers, self._set_bands.get(name))

    def close(self) -> None:
        self.worker.close()


def legend_html(sentences: list[str], ready: Ready | None) -> str:
    """What the bands' colours mean, and the numbers of the current sentences."""
    items = "".join(f"<br>[{n}] {markup.html_code(s)}" for n, s in enumerate(sentences, 1))
    took = f"<br><i>computed in {ready.seconds:.2f} s</i>" if ready is not None and ready.done else ""
    return (f'<div style="font-size:11px;color:#555"><b>bands</b>: along each slider, the others fixed: '
            f'green = this clip correct, red = wrong; blue = the sentence is generated{items}{took}</div>')
