"""Frames decoded ahead, in a reader thread, while the models work on the frame before.

``detect`` used to decode a frame, then run the models on it, then decode the
next: on 2 cores the decoder (FFmpeg through OpenCV, which releases the GIL)
and the models (onnxruntime, which releases it too) took turns. Decoding in a
thread of its own overlaps the two, so a frame costs about the slower of them,
not their sum. The queue is bounded (``depth`` frames), so a slow detector
never holds more than that many decoded frames in memory.

The reader stops when the consumer does: closing the iterator (``detect``
stopping at ``max_frames``, or a model's error) tells the thread to stop, and
the source is closed in the thread that iterates it (a generator cannot be
closed from another thread while it runs). An error raised by the source (an
image of a folder that cannot be decoded) reaches the consumer in its place,
after the frames before it.
"""

from __future__ import annotations

import queue
import threading
from typing import Iterable, Iterator, TypeVar

T = TypeVar("T")

#: frames decoded ahead of the one being detected: one to overlap, one to spare for a slow frame
DEPTH = 2
_ITEM, _END, _ERROR = range(3)


def read_ahead(items: Iterable[T], depth: int = DEPTH) -> Iterator[T]:
    """``items`` in order, produced by a reader thread up to ``depth`` ahead of the caller."""
    handoff: queue.Queue = queue.Queue(max(1, depth))
    stop = threading.Event()

    def reader() -> None:
        source = None
        try:
            source = iter(items)
            for item in source:
                handoff.put((_ITEM, item))
                if stop.is_set():
                    return
            handoff.put((_END, None))
        except BaseException as exc:  # handed to the consumer, raised there in the item's place
            handoff.put((_ERROR, exc))
        finally:
            close = getattr(source, "close", None)
            if close is not None:
                close()

    thread = threading.Thread(target=reader, name="read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            kind, value = handoff.get()
            if kind == _END:
                return
            if kind == _ERROR:
                raise value
            yield value
    finally:
        stop.set()
        while thread.is_alive():  # make room, so a reader blocked on a full queue sees the stop
            try:
                handoff.get(timeout=0.05)
            except queue.Empty:
                pass
        thread.join()
