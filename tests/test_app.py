"""``collabviz tune``'s parts as one app: a start that fails part-way stops what had started."""

import os
import socket
import threading
from pathlib import Path

import pytest

from collabviz import app as app_mod

from conftest import ROOT

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"


def children() -> set[int]:
    """This process's live child processes (a zombie is reaped, not alive)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == os.getpid() and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def threads() -> set[threading.Thread]:
    return set(threading.enumerate())


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads child processes from /proc")
def test_a_start_that_fails_at_the_page_stops_the_viewer_the_bands_and_every_thread(monkeypatch):
    """The window's port is taken: by then the viewer child, the viser server, the session's
    threads, the panel and the bands' worker process have started; all of them are stopped."""
    started = []
    real_add_bands = __import__("collabviz.bands", fromlist=["add_bands"]).add_bands

    def add_bands(*args):
        started.append(real_add_bands(*args))
        return started[-1]
    monkeypatch.setattr("collabviz.bands.add_bands", add_bands)
    before_children, before_threads = children(), threads()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        with pytest.raises(OSError):
            app_mod.start(CLIP_L, port=taken.getsockname()[1])
    (bands,) = started                                     # the start got as far as the bands
    assert bands.worker._proc.poll() is not None
    assert children() - before_children == set()           # no viewer, no band worker left running
    assert threads() - before_threads == set()             # the session's, viser's, the bands' reader: joined


def test_close_stops_everything_and_twice_is_harmless():
    before_children, before_threads = children(), threads()
    app = app_mod.start(CLIP_L, port=0, with_viewer=False)
    app.session.wait_idle(30)
    assert children() - before_children                   # the bands' worker process
    app.close()
    app.close()
    assert children() - before_children == set() and threads() - before_threads == set()
