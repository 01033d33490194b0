"""collabviz in Jupyter: the live session, the viewer, the sliders, the evidence,
the sweeps and tidy tables, inline in a notebook.

    import collabviz.notebook as cv
    s = cv.open("l-not-touching-the-bowl")   # a bundled clip, a clip folder, a detections file, a video
    s                                        # verdict, sentences (wrong ones red), missing ones
    s.viewer()                               # the Rerun viewer inline, fed by the session's live recording
    s.panel()                                # sliders generated from pipeline.Params, presets, bands
    s.set(tool_object_threshold=0)           # an incremental re-run, as a panel change in `collabviz tune`
    s.explain(2)                             # the evidence chain (HTML; .to_dict())
    s.sweep("tool_object_threshold", over="sample_clips").plot()
    s.result.sentences_df()                  # tidy tables of one run (docs/notebook.md)
    cv.eval("sample_clips", preset="contact")

The session is the tool's own ``TuningSession`` (``collabviz/session.py``), not a
second engine. Needs the ``notebook`` extra (``pip install 'collabviz[notebook]'``);
the command line never imports this package.
"""

from __future__ import annotations

from importlib.util import find_spec

#: what the extra brings, by import name → its distribution name
NEEDS = {"pandas": "pandas", "ipywidgets": "ipywidgets", "anywidget": "anywidget",
         "rerun_notebook": "rerun-notebook", "matplotlib": "matplotlib"}



def _installed(module: str) -> bool:
    try:
        return find_spec(module) is not None
    except ValueError:   # sys.modules holds None for it: its import is blocked
        return False


_missing = [dist for module, dist in NEEDS.items() if not _installed(module)]
if _missing:
    raise ImportError(f"collabviz.notebook needs the notebook extra ({', '.join(_missing)} missing): "
                      f"pip install 'collabviz[notebook]'")

from .session import Session, eval, open  # noqa: E402  (after the check: they import pandas)
from .tables import eval_df, links_df, ownership_df, sentences_df, sweep_df  # noqa: E402

__all__ = ["Session", "eval", "eval_df", "links_df", "open", "ownership_df", "sentences_df", "sweep_df"]
