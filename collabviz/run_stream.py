"""What a run logs into a live recording, as the viewer's gRPC server must keep it.

The server (rerun 0.41, ``re_grpc_server``) keeps every message it is sent until it
is over its memory limit (``viewer.memory_limit_for``), then drops temporal messages
oldest first, static ones only once no temporal message is left, and store infos,
blueprints and their activations never; a page that connects later (a reload) gets
what is left. Had each run's documents, trees and styles gone out static, a long
session would keep all of them and have the clip's boxes (temporal, the first thing
a recording holds) dropped instead: a reload would show the newest run without its
boxes. So the layers of a run go through a ``RunStream``:

* what a view logs static goes out at frame 0 of the frame timeline instead (every
  run has roots of its own, so there is nothing there for it to shadow, and the
  frame timeline starts at 0): the server may drop it like any temporal message;
* every message is counted (its Arrow bytes), so that the session starts a new
  recording before the current one outgrows its share of the server's limit
  (``TuningSession.recording_budget``), and the current recording is never what
  the server drops.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .compat.rerun import component_batches
from .video import TIMELINE

if TYPE_CHECKING:
    import rerun as rr


class RunStream:
    """A live recording as a run's layers log into it (``Layer.log`` takes it for
    the recording: it answers ``log`` and ``send_columns``)."""

    def __init__(self, rec: rr.RecordingStream):
        self.rec = rec
        self.bytes = 0

    def log(self, path: str, *entities, static: bool = False) -> None:
        self.bytes += sum(batch.as_arrow_array().nbytes for batch in component_batches(entities))
        if not static:
            self.rec.log(path, *entities)
            return
        self.rec.set_time(TIMELINE, sequence=0)
        try:
            self.rec.log(path, *entities)
        finally:
            self.rec.reset_time()

    def send_columns(self, path: str, indexes, columns, **kw) -> None:
        self.bytes += sum(c.as_arrow_array().nbytes for c in (*indexes, *columns))
        self.rec.send_columns(path, indexes=indexes, columns=columns, **kw)
