"""Canaries for collabviz/compat/: each private API of a library that collabviz relies on,
exercised for real, so an upgrade that removes it fails here and not in a user's panel."""

import http.client

from collabviz.compat import viser as compat
from collabviz.viewer import free_port


def test_viser_guard_sees_every_request_before_viser():
    seen = []

    def gate(target, headers, websocket):
        seen.append((target, headers.get("host"), websocket))
        return (418, "no") if "refuse" in target else None
    server = compat.guarded_server("127.0.0.1", free_port(), gate)
    try:
        port = server.get_port()
        for path, status in (("/refuse", 418), ("/", 200)):
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            conn.request("GET", path)
            assert conn.getresponse().status == status
            conn.close()
        assert [(t, w) for t, _, w in seen] == [("/refuse", False), ("/", False)]
        assert seen[0][1] == f"127.0.0.1:{port}"
    finally:
        server.stop()


def test_viser_container_of_finds_the_folder_a_control_is_in():
    server = compat.guarded_server("127.0.0.1", free_port(), lambda *a: None)
    try:
        gui = server.gui
        with gui.add_folder("f") as folder:
            slider = gui.add_slider("s", min=0, max=1, step=0.1, initial_value=0.5)
        assert compat.container_of(gui, slider) is folder
        top = gui.add_slider("t", min=0, max=1, step=0.1, initial_value=0.5)
        assert compat.container_of(gui, top) is None or hasattr(compat.container_of(gui, top), "__enter__")
    finally:
        server.stop()
