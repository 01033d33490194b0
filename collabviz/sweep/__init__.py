"""Parameter sweeps: how the verdict of one clip, or of a whole set of clips,
changes along each parameter's range.

``collabviz sweep DIR|CLIP --param NAME [--values ...|--range LO:HI:N]`` runs
the pipeline over every clip with truth for every value (one parameter, or the
grid of two) and reports, per value, how many clips are correct and which,
sentence precision and recall, the best values, and what fixes and breaks
what; ``--out`` writes a PNG plot (drawn with OpenCV), JSON and Markdown.
The tuning panel's bands (``bands.py``) use ``clip_bands``/``set_bands``.

What it scores (the *objective*, ``choose_objective``): the clips' sentence truth
(``truth.json``) when any clip has it, and only the clips that have it (a clip
without sentence truth does not "expect no sentences"); else their contact truth
(``contact.json``, e.g. imported Something-Else clips), scored as ``eval``'s
contact block does, the best values being those of the highest balanced accuracy.

Names, types and valid ranges all come from ``pipeline.Params`` metadata: a
value is checked by building the Params it makes.

Why it is fast enough to be exhaustive (a 30-value sweep of 12 clips, or a
band for every slider of a clip, in well under a second):

* A verdict depends only on the sentences' tokens, never on their parse
  trees, so sweeps stop before nltk (about 1 ms a sentence).
* Each stage is memoised on what it actually *read* in that call, recorded
  by tracing proxies, not listed by hand: the Params fields, and (Alg. 2 and
  the scoring) the pairing's arrays, by content. A stage is a pure function,
  so equal values of everything it read mean the same path through it and
  the same output. Sweeping q1 runs Alg. 1 once, not per value; sweeping
  ``grammar`` runs nothing at all; the many K1 or threshold values that keep
  the same pairs (whatever the raw distances) share one Alg. 2 and scoring.
* Along one knob (a slider's range, a sweep's axis) the values fall into classes
  that give the same result, found from the run at the base values
  (``pipeline.breakpoints``: a threshold between two consecutive distances that
  matter admits the same links, a K between two run lengths keeps the same
  runs); each class is scored once (``ClipEvaluator.along``). A window knob's
  cue values are measured at every window in one pass (``Cue.along``).
* Clips are split across both cores (forked workers, when no other thread runs).

The package, one job per module: ``axes`` (which values), ``evaluator`` (one clip,
memoised), ``grid`` (many clips, both cores), ``bands`` (the panel's per-slider
bands), ``report`` (words), ``plot`` (PNG). Its public names are importable from
here, as before the split.
"""

from __future__ import annotations

from .axes import MAX_GRID_POINTS, Axis, axis, field, points, slider_values
from .bands import Band, band_range, clip_bands, describe, format_value, intervals, set_bands
from .evaluator import CONTACT, SENTENCES, Cancelled, ClipEvaluator, choose_objective, load_clips
from .grid import FORK_WORK, MAX_RUNS, ContactPoint, Point, Sweep, score_grid, sweep, workers
from .plot import plot_png, plot_series, y_axis
from .report import Change, changes, markdown, objective_line, report_lines

__all__ = ("CONTACT", "FORK_WORK", "MAX_GRID_POINTS", "MAX_RUNS", "SENTENCES", "Axis", "Band", "Cancelled",
           "Change", "ClipEvaluator", "ContactPoint", "Point", "Sweep", "axis", "band_range", "changes",
           "choose_objective", "clip_bands", "describe", "field", "format_value", "intervals", "load_clips",
           "markdown", "objective_line", "plot_png", "plot_series", "points", "report_lines", "score_grid",
           "set_bands", "slider_values", "sweep", "workers", "y_axis")
