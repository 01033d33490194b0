"""``sweep/<param>`` (a bar chart over the parameter's values, 1 where the clip is
correct), ``sweep_all/<param>`` (clips correct, for "all sample clips") and
``sweep/summary``: the panel's sweep of a clip (``bands.py`` computes it).

A sweep is logged at the top of the recording and replaces the one before it
(static): the live session logs it when it arrives, an export when the session
passes the sweep it holds for that clip and those parameters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline import Params, markup
from pipeline import params as params_mod

from ..sweep import Band, band_range, format_value
from .base import Content, Layer, Roots, View, digest, layer


@dataclass(frozen=True, eq=False)
class SweepBands:
    """The bands of one clip (the detections' clip name) at one parameter set;
    ``clip_set``: clips correct along each parameter, for "all sample clips"."""

    clip: str
    params: Params
    bands: dict[str, Band]
    clip_set: dict[str, Band] | None = None

    @property
    def key(self) -> bytes:
        return digest(self.clip, self.params, self.bands, self.clip_set)


def log_bands(rec: rr.RecordingStream, bands: dict[str, Band], set_bands: dict[str, Band] | None = None,
              root: str = "") -> None:
    """The clip's sweep: per parameter a bar chart over its values (x = the
    value; choices by index), 1 where the clip is correct; clips correct for a set."""
    lines = ["### sweep of each parameter (others fixed)", ""]
    sentences = next((list(b.sentences) for b in bands.values()), [])
    lines += [f"- [{n}] {markup.code(s)}" for n, s in enumerate(sentences, 1)] + [""]
    for name, band in bands.items():
        x = np.arange(len(band.values), dtype=np.float64) if isinstance(band.values[0], str) \
            else np.asarray(band.values, dtype=np.float64)
        if band.correct:
            rec.log(f"{root}sweep/{name}", rr.BarChart(np.asarray(band.correct, dtype=np.float32), abscissa=x,
                                                       color=(46, 125, 50)), static=True)
            lines.append(f"- **{name}** (now {format_value(band.current)}): correct at "
                         f"{band_range(band, band.correct)}")
        for n, (s, present) in enumerate(band.sentences.items(), 1):
            lines.append(f"  - [{n}] at {band_range(band, present)}")
        if set_bands and name in set_bands:
            sb = set_bands[name]
            rec.log(f"{root}sweep_all/{name}", rr.BarChart(np.asarray(sb.clips_correct, dtype=np.float32),
                                                           abscissa=x, color=(21, 101, 192)), static=True)
    rec.log(f"{root}sweep/summary", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)


def sweep_layer(sweep: SweepBands) -> Layer:
    return layer("sweep", sweep.key, log_bands, sweep.bands, sweep.clip_set)


def _layers(content: Content):
    return [sweep_layer(content.sweep)] if content.sweep is not None else []


def _parts(content: Content, roots: Roots):
    """One bar chart per numeric parameter, and the summary: only when there is a sweep to show."""
    if content.sweep is None:
        return []
    return [("results", rrb.BarChartView(origin=f"sweep/{f.name}", name=f"sweep: {f.name}"))
            for f in params_mod.fields() if not f.metadata["choices"]] + \
        [("results", rrb.TextDocumentView(origin="sweep/summary", name="sweep"))]


VIEW = View("sweep", _layers, _parts, live="top")
