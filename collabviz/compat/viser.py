"""viser 1.1 internals collabviz relies on, in one place.

viser has no hook to refuse a WebSocket: its server is
``websockets.asyncio.server.serve(handler, ..., process_request=...)``, called
from the thread ``ViserServer.__init__`` starts (viser/infra/_infra.py). To make
the panel answer only its user (``collabviz.access``), ``guarded_server`` wraps
that one ``serve`` call while the server starts, so a ``gate`` sees every
request (HTTP and WebSocket handshake) before viser does. Fail closed: if the
wrapper was not reached (viser changed how it starts), the server is stopped
and an error raised, never a panel without the check.
"""

from __future__ import annotations

from . import CompatError

import contextlib
import io
import threading
from typing import Callable

#: the viser release line this module was written against (pyproject pins it)
VISER_LINE = "1.1."

_starting = threading.Lock()   # one guarded start at a time: the wrapper is process-wide while it lasts


def guarded_server(host: str, port: int, gate: Callable[[str, dict[str, str], bool], tuple[int, str] | None]):
    """A started ``viser.ViserServer`` on ``host:port`` whose every request first goes to
    ``gate(target, headers, is_websocket)``: None lets it through, ``(status, text)`` answers it."""
    import viser
    import websockets.asyncio.server as ws_server
    if not viser.__version__.startswith(VISER_LINE):
        raise CompatError(f"collabviz's panel guard was written for viser {VISER_LINE}x, found "
                          f"{viser.__version__}: install the pinned version (pip install 'viser>=1.1,<1.2')")
    original = ws_server.serve
    installed = threading.Event()

    def serve(handler, *args, process_request=None, **kwargs):
        if getattr(handler, "__qualname__", "").split(".")[-1] != "ws_handler":  # not viser's: as it was
            return original(handler, *args, process_request=process_request, **kwargs)

        def checked(connection, request):
            headers = {k.lower(): v for k, v in request.headers.raw_items()}
            upgrade = headers.get("upgrade", "").lower() == "websocket"
            refusal = gate(request.path, headers, upgrade)
            if refusal is not None:
                status, text = refusal
                return connection.respond(status, text + "\n")
            return process_request(connection, request) if process_request is not None else None

        installed.set()
        return original(handler, *args, process_request=checked, **kwargs)

    with _starting, contextlib.redirect_stdout(io.StringIO()):  # viser prints its own address box always:
        ws_server.serve = serve                                  # the user opens collabviz's one address
        try:
            server = viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            ws_server.serve = original
    if not installed.is_set():
        server.stop()
        raise CompatError("viser started its server another way than collabviz/compat/viser.py expects: "
                          "refusing to serve a panel any web page could drive")
    return server


def container_of(gui, handle):
    """The container that holds GUI ``handle`` (so something can be added right under it)."""
    parent = gui._container_handle_from_uuid.get(handle._impl.parent_container_id)
    return parent if hasattr(parent, "__enter__") else None
