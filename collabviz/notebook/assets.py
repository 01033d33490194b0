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

The viewer itself (rerun 0.41's wasm, in a notebook) also asks
``api.github.com`` for Rerun's latest release each time it starts, an option
rerun-notebook does not expose. ``UpdateCheckOff``, an invisible anywidget shown
before the viewer, refuses that one URL in the page (a wrapper around the page's
``fetch`` that passes every other request through), so nothing the viewer does
leaves the machine.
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


#: the one request the viewer would make to another host: Rerun's "is there a newer release?"
UPDATE_CHECK = "https://api.github.com/repos/rerun-io/rerun/releases/latest"

_GUARD_ESM = """
const REFUSED = %s;
function install() {
  if (globalThis.__collabvizUpdateCheckOff) return;
  const pageFetch = globalThis.fetch.bind(globalThis);
  globalThis.fetch = (input, init) => {
    const url = typeof input === "string" ? input : (input && input.url) || String(input);
    if (url.startsWith(REFUSED)) {
      return Promise.reject(new TypeError("collabviz: the Rerun viewer's update check is off (nothing leaves this machine)"));
    }
    return pageFetch(input, init);
  };
  globalThis.__collabvizUpdateCheckOff = true;
}
export default { initialize() { install(); }, render({ el }) { install(); el.style.display = "none"; } };
"""


def update_check_off():
    """The invisible widget that turns the viewer's update check off (shown before it)."""
    import json
    import anywidget

    class UpdateCheckOff(anywidget.AnyWidget):
        _esm = _GUARD_ESM % json.dumps(UPDATE_CHECK)
    return UpdateCheckOff()


class InlineViewer:
    """What ``s.viewer()`` shows: the update-check guard, then rerun's notebook viewer."""

    def __init__(self, viewer):
        self.viewer, self.guard = viewer, update_check_off()

    def _ipython_display_(self) -> None:
        from IPython.display import display
        display(self.guard)
        self.viewer.display()

    def __getattr__(self, name):   # the rerun viewer's own methods (set_time_ctrl, update_panels, ...)
        return getattr(self.viewer, name)
