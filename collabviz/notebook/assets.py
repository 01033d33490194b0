"""Where the notebook's Rerun viewer loads its code from: this machine, never a CDN.

rerun-notebook's widget is a JavaScript module plus a 67 MB WebAssembly viewer.
By default its ``RERUN_NOTEBOOK_ASSET`` points at ``app.rerun.io``, so opening a
notebook would fetch both from the internet. Here it defaults to
``serve-local``: rerun-notebook's own asset server, started in the kernel on
``localhost`` and an ephemeral port, serving the files of the installed wheel
(the browser then fetches ``http://localhost:PORT/widget.js`` and the .wasm beside
it). A user who set the variable keeps their choice (``inline`` embeds the wasm
in the notebook's widget state instead: for a browser that cannot reach the
kernel's machine on another port, e.g. a remote JupyterHub).

The choice is read when ``rerun_notebook`` is first imported, so it is made
before that import, and a later import cannot change it.
"""

from __future__ import annotations

import os
import sys

VARIABLE = "RERUN_NOTEBOOK_ASSET"
LOCAL = "serve-local"


def viewer_widget_module():
    """``rerun.notebook``, its assets served from this machine unless the user chose otherwise."""
    if "rerun_notebook" not in sys.modules:
        os.environ.setdefault(VARIABLE, LOCAL)
    import rerun_notebook
    import rerun.notebook
    chosen = os.environ.get(VARIABLE)
    if str(rerun_notebook.ESM_MOD).startswith("https://") and chosen is None:
        from ..errors import warn
        warn(f"rerun_notebook was imported before collabviz.notebook: its viewer loads from "
             f"{rerun_notebook.ESM_MOD}; set {VARIABLE}={LOCAL} before importing it to serve it locally")
    return rerun.notebook
