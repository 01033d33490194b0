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


def test_rerun_line_strip_type_is_a_list_of_two_float_points():
    import pyarrow as pa
    from collabviz.compat.rerun import line_strip_type
    t = line_strip_type()
    assert pa.types.is_list(t) and pa.types.is_fixed_size_list(t.value_type)
    assert t.value_type.list_size == 2 and t.value_type.value_type == pa.float32()


def test_rerun_blueprint_sender_keeps_threads_flat_over_many_layouts():
    """``send_blueprint`` leaves two native threads a call in rerun-sdk 0.41 (the reason for the
    workaround: if an upgrade fixes it, this says so); one stream does not."""
    import os
    import rerun as rr
    import rerun.blueprint as rrb
    from collabviz.compat.rerun import BlueprintSender

    def threads() -> int:
        return len(os.listdir("/proc/self/task"))

    def layout(n):
        return rrb.Blueprint(rrb.TextDocumentView(origin=f"v{n}"))
    plain = rr.RecordingStream("collabviz-canary-plain", send_properties=False)
    plain.memory_recording()
    plain.send_blueprint(layout(0))
    before = threads()
    for n in range(10):
        plain.send_blueprint(layout(n))
    assert threads() >= before + 10
    rec = rr.RecordingStream("collabviz-canary", send_properties=False)
    rec.memory_recording()
    sender = BlueprintSender(rec, "collabviz-canary")
    sender.send(layout(0))
    before = threads()
    for n in range(1, 21):              # each layout new (an unchanged one is not sent at all)
        sender.send(layout(n))
    assert sender.sent == 21 and threads() <= before + 1


def test_rerun_compat_names_the_release_line_it_was_written_for(monkeypatch):
    import rerun as rr
    import pytest
    from collabviz.compat import rerun as compat
    monkeypatch.setattr(rr, "__version__", "0.99.0")
    with pytest.raises(compat.CompatError, match="0.41"):
        compat.line_strip_type()


def test_rerun_blueprint_sender_sends_only_what_a_layout_changes():
    """Views get ids from their place in the layout, and only blueprint entities whose
    components differ from the last layout's go out: an unchanged layout sends nothing,
    a moved origin one entity (the gRPC server keeps every blueprint message for good)."""
    import rerun as rr
    import rerun.blueprint as rrb
    from collabviz.compat.rerun import BlueprintSender

    def layout(a, b):
        return rrb.Blueprint(rrb.Horizontal(rrb.TextDocumentView(origin=a, name="a"),
                                            rrb.TextDocumentView(origin=b, name="b")))
    rec = rr.RecordingStream("collabviz-canary-diff", send_properties=False)
    out = rec.binary_stream()
    sender = BlueprintSender(rec, "collabviz-canary-diff")
    assert sender.send(layout("x", "y"))
    first, size = sender.entities_sent, len(out.read(flush=True) or b"")
    assert not sender.send(layout("x", "y")) and sender.sent == 1 and sender.entities_sent == first
    assert not out.read(flush=True)
    assert sender.send(layout("x", "z")) and sender.sent == 2 and sender.entities_sent == first + 1
    assert 0 < len(out.read(flush=True) or b"") < size / 2
