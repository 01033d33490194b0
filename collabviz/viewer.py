"""The Rerun web viewer as a child process, on loopback only.

The SDK's ``serve_grpc``/``serve_web_viewer`` bind every interface, so the
viewer is the real ``rerun`` binary from the wheel, started with
``--serve-web --bind 127.0.0.1`` in its own process group (the ``rerun``
wrapper script would leave its child running when killed). It runs with a
private config directory in which analytics are disabled, so nothing it does
leaves the machine. The web viewer itself is served offline from the wheel.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from urllib.parse import quote


class ViewerError(RuntimeError):
    pass


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def rerun_binary() -> Path:
    import rerun_cli
    path = Path(rerun_cli.__file__).parent / "rerun"
    if not path.exists():
        raise ViewerError(f"the rerun viewer binary is missing from the rerun-sdk wheel ({path})")
    return path


def wait_for_port(host: str, port: int, timeout: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise ViewerError(f"the rerun viewer exited with status {proc.returncode}")
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex((host, port)) == 0:
                return
        time.sleep(0.05)
    raise ViewerError(f"nothing listens on {host}:{port} after {timeout:.0f} s")


PR_SET_PDEATHSIG = 1


def _prctl():
    """libc's ``prctl`` (None off Linux)."""
    import ctypes
    import sys
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


def set_death_signal(signum: int, parent: int, prctl=None) -> None:
    """Have the kernel send this process ``signum`` when ``parent`` dies, however it
    dies (SIGKILL included); exit now if it already has. Off Linux, nothing."""
    prctl = prctl or _prctl()
    if prctl is not None:
        prctl(PR_SET_PDEATHSIG, signum, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(128 + signum)


def die_with_parent():
    """A ``preexec_fn`` that makes the child get SIGKILL when its parent dies,
    however it dies (SIGKILL included): Linux's ``PR_SET_PDEATHSIG``. The viewer
    runs in its own session so that stopping it reaches its whole group, and so
    it would otherwise outlive a killed ``collabviz tune``, still listening.

    The death signal follows the *thread* that started the child: start the
    viewer from a thread that lives as long as the program (the main one).
    libc is looked up here, before the fork; the child only calls it. None off Linux."""
    prctl = _prctl()
    if prctl is None:
        return None
    parent = os.getpid()

    def preexec() -> None:
        set_death_signal(signal.SIGKILL, parent, prctl)
    return preexec


#: the viewer's gRPC server keeps what a live session sends up to a memory limit sized
#: from the clip: a run's per-frame layers cost ~0.1 KB a frame each and the clip's
#: ~0.8 KB, so 8 KiB a frame holds the clip and a few dozen runs; at least 128 MiB
MEMORY_PER_FRAME, MEMORY_FLOOR = 8 << 10, 128 << 20


def memory_limit_for(frames: int, video_bytes: int = 0) -> int:
    """The server's memory limit (bytes) for a session on a clip of ``frames`` frames
    whose video file has ``video_bytes``. Over it the server drops the oldest messages
    (``run_stream.py``), so the viewer stays about this size however many changes are
    made. A video is a static asset the server drops last, and a fresh recording sends
    it again while the one before still holds it: room for two copies comes on top."""
    return max(MEMORY_FLOOR, MEMORY_PER_FRAME * frames) + 2 * video_bytes


class RerunWebViewer:
    """``with RerunWebViewer() as v: ...`` — v.grpc_url for the SDK, v.web_url for a browser.
    ``memory_limit``: the server's, in bytes or as rerun writes it ("1GiB")."""

    def __init__(self, host: str = "127.0.0.1", grpc_port: int | None = None,
                 web_port: int | None = None, memory_limit: int | str = "1GiB", files: tuple[Path, ...] = ()):
        self.host = host
        self.files = tuple(str(f) for f in files)  # .rrd files the server loads and serves
        self.grpc_port = grpc_port or free_port(host)
        self.web_port = web_port or free_port(host)
        self.memory_limit = memory_limit
        self.proc: subprocess.Popen | None = None
        self._home: str | None = None

    @classmethod
    def for_clip(cls, frames: int, video_bytes: int = 0, **kw) -> "RerunWebViewer":
        """The viewer of a tuning session on a clip of ``frames`` frames (``memory_limit_for``)."""
        return cls(memory_limit=memory_limit_for(frames, video_bytes), **kw)

    @property
    def recording_budget(self) -> int:
        """Bytes a live recording is sent before the session starts a fresh one
        (``TuningSession.recording_budget``): half the server's limit, the other half
        for what is left of the recording before and the blueprints and store infos
        the server never drops, so the current recording always fits whole."""
        return self.memory_limit_bytes // 2

    @property
    def memory_limit_bytes(self) -> int:
        """``memory_limit`` in bytes ("512MiB", "1GiB", "2GB" or a number as rerun reads them)."""
        limit = self.memory_limit
        if isinstance(limit, int):
            return limit
        import re
        m = re.fullmatch(r"\s*([0-9.]+)\s*([KMGT]?)(i?)B?\s*", limit, re.IGNORECASE)
        if m is None:
            raise ValueError(f"memory limit {limit!r}: expected bytes, or a number with KiB/MiB/GiB/TiB or KB/MB/GB/TB")
        power = " KMGT".index(m.group(2).upper() or " ")
        return int(float(m.group(1)) * (1024 if m.group(3) else 1000) ** power)

    @property
    def memory_limit_arg(self) -> str:
        """``memory_limit`` as the ``rerun`` command takes it (bytes: whole MiB)."""
        limit = self.memory_limit
        return limit if isinstance(limit, str) else f"{max(1, limit >> 20)}MiB"

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{self.host}:{self.grpc_port}/proxy"

    @property
    def web_url(self) -> str:
        return f"http://{self.host}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def start(self, timeout: float = 20.0) -> "RerunWebViewer":
        binary = rerun_binary()
        self._home = tempfile.mkdtemp(prefix="collabviz-rerun-")
        env = dict(os.environ, XDG_CONFIG_HOME=f"{self._home}/config", XDG_DATA_HOME=f"{self._home}/data",
                   XDG_CACHE_HOME=f"{self._home}/cache", RERUN_ANALYTICS="0")
        subprocess.run([str(binary), "analytics", "disable"], env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30)
        self.proc = subprocess.Popen(
            [str(binary), "--serve-web", "--bind", self.host, "--port", str(self.grpc_port),
             "--web-viewer-port", str(self.web_port), "--hide-welcome-screen",
             "--server-memory-limit", self.memory_limit_arg, "--newest-first", *self.files],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True, preexec_fn=die_with_parent())
        try:
            wait_for_port(self.host, self.grpc_port, timeout, self.proc)
            wait_for_port(self.host, self.web_port, timeout, self.proc)
        except ViewerError:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=5)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout=5)
        self.proc = None
        if self._home:
            shutil.rmtree(self._home, ignore_errors=True)
            self._home = None

    def __enter__(self) -> "RerunWebViewer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
