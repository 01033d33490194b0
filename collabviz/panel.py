"""The viser GUI of ``collabviz tune``: a few declarative lines, thin callbacks.

Every control is generated from the ``pipeline.Params`` fields; the state
lives in ``TuningSession``.
"""

from __future__ import annotations

import time
from typing import Callable

from pipeline import Params, ParamsError, markup
from pipeline import params as params_mod

from .controls import Control, changes, controls
from .panel_fit import FitRunner
from .session import Outcome, TuningSession


#: The step buttons and the window's focus requests they send.
STEPS = {"◀ sentence": "previous-sentence", "sentence ▶": "next-sentence",
         "◀ change": "previous-change", "change ▶": "next-change"}

#: At most this many sentences are spelled out in the panel's summary; the window's
#: scrollable list (window.py) shows them all, each a button.
LISTED = 12


#: viser's own notifications are about its 3D canvas, which the window crops away (the panel
#: draws none): its "software WebGL rendering" toast never closes by itself and covered the
#: panel's title and first controls. Hidden by our own fixed CSS, through viser's markdown
#: (it renders HTML); nothing from a data file goes in here. The panel's own messages are
#: its status line, not notifications.
HIDE_VISER_NOTICES = "<style>.mantine-Notifications-root{display:none!important}</style>"


def _listed(items: list[str], prefix: str) -> list[str]:
    lines = [f"{prefix}{markup.code(t)}" for t in items[:LISTED]]
    if len(items) > LISTED:
        lines.append(f"{prefix}… and {len(items) - LISTED} more")
    return lines


def results_markdown(outcome: Outcome, previous: Outcome | None) -> str:
    """The run's summary: verdict, counts, what is wrong, what changed. Bounded in length
    whatever the number of sentences (the full list is the window's)."""
    r = outcome.result
    lines = []
    if outcome.truth is not None:
        mark = "correct" if outcome.truth.correct else "INCORRECT"
        lines += [f"**{mark}** against truth.json", ""]
    lines.append(f"run #{outcome.generation}: {len(r.sentences)} sentence(s), "
                 f"{outcome.latency_s * 1e3:.0f} ms from change to recording")
    lines += [""] + _listed([f"[{n}] {' '.join(s.tokens)}" for n, s in enumerate(r.sentences, 1)], "- ")
    if outcome.truth is not None and not outcome.truth.correct:
        if outcome.truth.missing:
            lines += ["", "missing:"] + _listed([" ".join(t) for t in outcome.truth.missing], "- ")
        if outcome.truth.extra:
            lines += ["", "not in the truth:"] + _listed([" ".join(t) for t in outcome.truth.extra], "- ")
    if previous is not None and previous.clip == outcome.clip:
        before = {" ".join(s.tokens) for s in previous.result.sentences}
        after = {" ".join(s.tokens) for s in r.sentences}
        changed = [f"{k}: {a} → {b}" for k, a, b in changes(previous.params, outcome.params)]
        lines += ["", "**since the previous run**" + (f" ({markup.text(', '.join(changed))})" if changed else "")]
        lines += _listed(sorted(after - before), "- added ")
        lines += _listed(sorted(before - after), "- removed ")
        if before == after:
            lines.append("- same sentences")
    return "\n".join(lines)


class Panel:
    """The viser GUI; every control is generated from the Params fields."""

    def __init__(self, server, session: TuningSession, clip: str, viewer_url: str | None):
        self.server, self.session = server, session
        gui = server.gui
        gui.configure_theme(control_width="large", show_share_button=False, show_logo=False)
        # The controls fill the page: viser keeps its (here unused) 3D canvas at its minimum width,
        # which the window's iframe crops (static/window.html, #panel-box).
        gui.main_panel.dock_right()
        gui.main_panel.set_width(8000)
        gui.add_markdown(HIDE_VISER_NOTICES)
        gui.add_markdown("## collabviz — tune the pipeline\nEvery change re-runs from cached detections "
                         "and sends a new recording to the Rerun viewer.")
        self.clip = gui.add_dropdown("clip", sorted(session.clip_paths), initial_value=clip)
        self.controls: dict[str, object] = {}
        self.presets = {name: params_mod.preset(name) for name in params_mod.PRESETS}  # and the fits, once made
        self.preset = gui.add_dropdown("preset", list(self.presets), initial_value="paper",
                                       hint="a named rule set; sets every parameter below (docs/pipeline.md)")
        self.preset.on_update(lambda _event: self.apply(self.presets[self.preset.value]))
        self.knobs = {c.name: c for c in controls()}
        with gui.add_folder("parameters"):
            for c in self.knobs.values():
                self.controls[c.name] = self._control(gui, c)
        with gui.add_folder("actions"):
            export = gui.add_button("export .rrd", icon="download")
            save = gui.add_button("save parameters (TOML)", icon="device-floppy")
            reset = gui.add_button("reset to defaults", icon="restore")
            fit = gui.add_button("fit to the clips with truth", icon="wand",
                                 hint="collabviz fit on the picker's clips that have a truth.json (a minute "
                                      "or two); the result becomes a new preset")
        self.status = gui.add_markdown("")
        with gui.add_folder("results"):
            self.results = gui.add_markdown("_running…_")
        with gui.add_folder("explanation"):
            self.steps = gui.add_button_group("step to", list(STEPS))
            self.explanation = gui.add_markdown("_choose a sentence in the window's list_")
        if viewer_url is not None:
            gui.add_markdown(f"[the Rerun viewer in its own tab]({viewer_url})")
        self.window = None

        self.steps.on_click(lambda event: self.step(STEPS[event.target.value]))
        for handle in [self.clip, *self.controls.values()]:
            handle.on_update(lambda _event: self.changed())
        export.on_click(lambda _e: self._report(self.export))
        save.on_click(lambda _e: self._report(self.save))
        reset.on_click(lambda _e: self.reset())
        self.fitter = FitRunner(self._fit_progress, self._fitted, self._fit_failed)
        fit.on_click(lambda _e: self._report(self.fit))

    @staticmethod
    def _control(gui, c: Control):
        if c.is_choice:
            return gui.add_dropdown(c.name, list(c.choices), initial_value=c.default, hint=c.hint)
        return gui.add_slider(c.name, min=c.min, max=c.max, step=c.step, initial_value=c.default, hint=c.hint)

    def params(self) -> Params:
        return Params.from_dict({name: self.knobs[name].value(h.value) for name, h in self.controls.items()},
                                source="panel")

    def changed(self) -> None:
        try:
            params = self.params()
            self.session.request(self.clip.value, params)
        except (ParamsError, ValueError) as exc:  # refused, with the reason; the last good run stays shown
            self.status.content = f"**refused:** {markup.text(exc)}"
            return
        self.status.content = ""

    def reset(self) -> None:
        if self.preset.value != "paper":
            self.preset.value = "paper"  # its on_update applies the defaults
        else:
            self.apply(Params())

    def apply(self, params: Params) -> None:
        """Set every control from ``params`` (a preset, the defaults) and re-run."""
        for f in params_mod.fields():
            self.controls[f.name].value = getattr(params, f.name)
        self.changed()

    def _report(self, action: Callable[[], str]) -> None:
        try:
            self.status.content = action()
        except Exception as exc:  # noqa: BLE001
            self.status.content = f"**refused:** {markup.text(exc)}"

    def export(self) -> str:
        return f"exported {markup.code(self.session.export())}"

    def save(self) -> str:
        return f"saved {markup.code(self.session.save_params())}"

    # --- the fit button: collabviz fit in a child process (panel_fit.py) ---------------------
    def fit(self) -> str:
        clips = [p for p in self.session.clip_paths.values() if p.is_dir() and (p / "truth.json").is_file()]
        self.session.spend("fit")
        out = self.session.export_dir / f"fit-{time.strftime('%Y%m%d-%H%M%S')}"
        self.fitter.start(clips, out)
        return f"fitting to {len(clips)} clips with truth…"

    def _fit_progress(self, line: str) -> None:
        self.status.content = f"fit: {markup.text(line)}"

    def _fitted(self, fitted) -> None:
        name = f"fit #{sum(n.startswith('fit #') for n in self.presets) + 1}"
        self.presets[name] = fitted.params
        self.preset.options = list(self.presets)
        self.status.content = (f"**{name}** added to the presets: {markup.text(fitted.summary)} "
                               f"({markup.code(fitted.folder)})")

    def _fit_failed(self, line: str) -> None:
        self.status.content = f"**fit failed:** {markup.text(line)}"

    def close(self) -> None:
        self.fitter.stop()

    def progress(self, message: str) -> None:
        """The session's progress while a clip opens (a long file takes seconds)."""
        self.results.content = f"_{markup.text(message)}_"

    def show(self, outcome, previous) -> None:
        if isinstance(outcome, Exception):
            self.status.content = f"**run failed:** {markup.text(outcome)}"
            return
        self.results.content = results_markdown(outcome, previous)
        if self.window is not None:
            self.window.show(outcome)

    def attach(self, window) -> None:
        """Show the window's focus here too; hand it every outcome (``window.Window``)."""
        self.window = window
        window.on_focus.append(self.show_focus)
        if self.session.latest is not None:
            window.show(self.session.latest)

    def show_focus(self, focus) -> None:
        self.explanation.content = focus.markdown

    def step(self, step: str) -> None:
        if self.window is not None:
            self._report(lambda: "" if self.window.focus({"step": step}) else "nothing to step to")
