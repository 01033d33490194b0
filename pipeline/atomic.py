"""Write files so that a reader never sees half of one, and a user's file stays theirs.

The content goes to a hidden temporary file beside the destination, which is
renamed over it only once complete. Around that:

* a symlink is written through: its target gets the new content, the link stays;
* an overwritten file keeps its permission bits (and, where allowed, its owner);
  a new file gets the usual ``0666 & ~umask``;
* errors name the user's path, never the temporary file;
* nothing is left behind: the temporary file goes on any exception, at
  interpreter exit, and on SIGTERM while the main thread writes (the default
  action then still ends the process, with the usual status).
"""

from __future__ import annotations

import atexit
import os
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

_live: set[str] = set()   # temporary files being written, removed on SIGTERM and at exit


def _remove_live() -> None:
    for tmp in list(_live):
        _discard(tmp)


atexit.register(_remove_live)


def _on_sigterm(signum, frame) -> None:
    _remove_live()
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)  # die of the signal, as without this handler


@contextmanager
def _sigterm_removes_temporaries() -> Iterator[None]:
    """While the main thread writes under the default SIGTERM action, the signal
    first removes the temporary files. A handler of the program's own (one that
    raises, say) is left alone: the exception cleans up on its way out."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGTERM) is _on_sigterm:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def destination(path: str | Path) -> Path:
    """Where writing ``path`` really goes: a symlink's target (even a dangling one)."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


#: what the temporary name adds to the destination's: "." + name + "." + 8 random characters + ".tmp"
TEMP_NAME_EXTRA = 14


def name_problem(path: str | Path) -> str | None:
    """Why ``path`` cannot be written through a temporary file beside it (its name is
    longer than the folder's file system takes), or None: checked before the work."""
    path = destination(path)
    folder = next((p for p in (path.parent, *path.parent.parents) if p.exists()), Path("."))
    try:
        limit = os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    size = len(os.fsencode(path.name))
    if size + TEMP_NAME_EXTRA > limit:
        return f"file name too long ({size} bytes; at most {limit - TEMP_NAME_EXTRA} here)"
    return None


def _renamed(exc: OSError, tmp: str | None, path: Path) -> OSError:
    """``exc`` as the user should read it: about ``path``, not the temporary file."""
    names = {tmp, os.fspath(path.parent)} - {None}
    if exc.filename is None or os.fspath(exc.filename) in names:
        return type(exc)(exc.errno, exc.strerror or str(exc), os.fspath(path))
    return exc


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename over it only on success."""
    user_path = Path(path)
    path = destination(user_path)
    tmp = None
    try:
        with _sigterm_removes_temporaries():
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            _live.add(tmp)
            os.close(fd)
            yield Path(tmp)
            _copy_mode(tmp, path)  # after writing: a read-only mode must not stop the writer
            os.replace(tmp, path)
            _live.discard(tmp)
    except OSError as exc:
        _discard(tmp)
        raise _renamed(exc, tmp, user_path) from None
    except BaseException:
        _discard(tmp)
        raise


def _copy_mode(tmp: str, path: Path) -> None:
    """The mode (and owner) ``path`` has now, else what a plain ``open`` would give."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would otherwise survive the rename
        return
    if (st.st_uid, st.st_gid) != (os.geteuid(), os.getegid()):
        try:
            os.chown(tmp, st.st_uid, st.st_gid)
        except OSError:
            pass  # not ours to give away: the file becomes the writer's
    os.chmod(tmp, st.st_mode & 0o7777)


def _discard(tmp: str | None) -> None:
    if tmp is not None:
        _live.discard(tmp)
        try:
            os.unlink(tmp)
        except OSError:
            pass


def write_text_atomic(path: Path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_bytes_atomic(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
