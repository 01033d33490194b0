"""Frames decoded ahead in a reader thread (``pipeline.perception.read_ahead``)."""

import threading
from contextlib import closing

import pytest

from pipeline.perception.read_ahead import read_ahead

WAIT_S = 10.0  # a generous bound on a thread handoff, so a broken reader fails instead of hanging


def test_every_item_in_order():
    assert list(read_ahead(range(100), depth=3)) == list(range(100))
    assert list(read_ahead([])) == []


def test_the_next_item_is_made_while_the_caller_still_works_on_this_one():
    made = [threading.Event() for _ in range(3)]

    def source():
        for i, event in enumerate(made):
            event.set()
            yield i
    items = read_ahead(source(), depth=2)
    assert next(items) == 0
    # the caller has not asked for item 1 yet, but the reader has made it already
    assert made[1].wait(WAIT_S)
    assert list(items) == [1, 2]


def test_closing_stops_the_reader_and_closes_the_source_in_its_thread():
    made, closed_in = [], []

    def source():
        try:
            for i in range(10_000):
                made.append(i)
                yield i
        finally:
            closed_in.append(threading.current_thread().name)
    with closing(read_ahead(source(), depth=2)) as items:
        assert [next(items) for _ in range(3)] == [0, 1, 2]
    assert closed_in == ["read-ahead"]
    assert len(made) <= 3 + 2 + 1  # at most the queue's depth and the one in hand beyond what was taken
    assert not [t for t in threading.enumerate() if t.name == "read-ahead"]


def test_a_source_error_reaches_the_caller_after_the_items_before_it():
    def source():
        yield "a"
        yield "b"
        raise ValueError("frame 2: cannot decode this image")
    items = read_ahead(source())
    assert next(items) == "a" and next(items) == "b"
    with pytest.raises(ValueError, match="frame 2"):
        next(items)


def test_a_source_that_cannot_even_start_is_an_error_not_a_hang():
    class Broken:
        def __iter__(self):
            raise OSError("cannot open the video")
    raised = []

    def take():
        try:
            next(read_ahead(Broken()))
        except OSError as exc:
            raised.append(str(exc))
    caller = threading.Thread(target=take, daemon=True)  # a broken reader would leave it waiting: fail, not hang
    caller.start()
    caller.join(WAIT_S)
    assert raised == ["cannot open the video"]


def test_detect_s_frame_limit_lets_the_reader_close_the_decoder_on_its_own_thread():
    """``detect`` reads the first ``max_frames`` frames: the limit must pass ``close``
    on (an ``islice`` has none), so the decoder closes where it is read, when the
    caller stops, not whenever the generator happens to be collected."""
    from pipeline.perception.detect import _first
    closed = []

    def frames():
        try:
            yield from range(100)
        finally:
            closed.append(threading.current_thread().name)
    decoded = _first(frames(), 5)   # held by the caller, as detect holds it
    with closing(read_ahead(decoded)) as items:
        assert next(items) == 0     # then the models fail: the caller stops before the limit
    assert closed == ["read-ahead"]
    del decoded


def test_the_frame_limit_takes_frames_that_cannot_be_closed():
    """An image or image folder's frames are a list's iterator, which has no ``close``:
    the limit reads them all the same (every ``collabviz detect`` of an image went through here)."""
    from pipeline.perception.detect import _first
    assert list(_first(iter([1, 2, 3]), 2)) == [1, 2]
    assert list(_first(iter([1, 2, 3]), None)) == [1, 2, 3]
    limited = _first(iter([1, 2, 3]), 2)
    assert next(limited) == 1
    limited.close()                 # closed early, as read-ahead closes it
