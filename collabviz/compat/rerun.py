"""rerun-sdk 0.41 internals collabviz relies on, in one place.

* ``line_strip_type``: the Arrow type of a batch of 2D line strips, so that
  hand–object links are built as one Arrow array (the SDK's own conversion
  walks the strips in Python: 76 ms for 40,000 links, this 2 ms).
* ``BlueprintSender``: ``RecordingStream.send_blueprint`` makes a new
  blueprint stream on every call, and in 0.41 each one leaves two threads and
  ~1 MB behind for good (a thousand tuning changes: 2,000 threads). One stream,
  drained by every send, keeps both flat; it makes the same calls as
  ``send_blueprint`` (``rerun_bindings``).

``tests/test_compat.py`` exercises both; an upgrade that removes what they
reach for fails there, and ``check_version`` names the release line.
"""

from __future__ import annotations

from . import CompatError

#: the rerun-sdk release line this module was written against (pyproject pins it)
RERUN_LINE = "0.41."


def check_version() -> None:
    import rerun as rr
    if not rr.__version__.startswith(RERUN_LINE):
        raise CompatError(f"collabviz/compat/rerun.py was written for rerun-sdk {RERUN_LINE}x, found "
                          f"{rr.__version__}: install the pinned version (pip install 'rerun-sdk=={RERUN_LINE}*')")


def line_strip_type():
    """The Arrow type of ``LineStrip2D`` components (a list of 2-float points)."""
    import rerun as rr
    check_version()
    return rr.components.LineStrip2DBatch._ARROW_DATATYPE


class BlueprintSender:
    """Sends one recording's successive blueprints through a single blueprint stream,
    the layouts at increasing ``blueprint`` times (the newest wins)."""

    def __init__(self, rec, application_id: str):
        import rerun_bindings
        from rerun.recording_stream import RecordingStream
        check_version()
        self.rec, self._bindings = rec, rerun_bindings
        self.stream = RecordingStream._from_native(rerun_bindings.new_blueprint(
            application_id=application_id, make_default=False, make_thread_default=False, default_enabled=True))
        self.storage = self.stream.memory_recording()
        self.sent = 0

    def send(self, layout) -> None:
        self.stream.set_time("blueprint", sequence=self.sent)
        layout.to_blueprint()._log_to_stream(self.stream)
        self._bindings.send_blueprint(self.storage.storage, True, True, recording=self.rec.to_native())
        self.sent += 1
