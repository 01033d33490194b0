"""Where a cache may be written: beside an input, in the user's cache, or nowhere.

Detections of a video and a video's web copy are kept in ``.collabviz-cache/``
beside the input (so they travel with the data) unless the folder should not
or cannot take them. That is decided *before* the work, by trying: a probe
file created and removed, because a folder's mode does not stop root and
``os.access`` says yes on a read-only mount as root. A folder whose mode lacks
the owner write bit (shared data, ``chmod a-w``) is the owner's "do not write
here" and is respected even by root. Then the user's cache
(``$XDG_CACHE_HOME/collabviz``, default ``~/.cache/collabviz``) takes it.

``COLLABVIZ_CACHE`` (the ``--cache`` flag of detect, run, tune and batch sets
it, so batch workers inherit it) chooses:

* ``auto`` (default): beside the input when the folder takes it, else the user cache;
* ``beside``: only beside the input (a folder that cannot take it is an error, before the work);
* ``user``: only the user cache: nothing is ever written into an input folder;
* ``off``: no cache anywhere; detections live in a private temporary folder for one process.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import stat
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

ENV = "COLLABVIZ_CACHE"
MODES = ("auto", "beside", "user", "off")
BESIDE = ".collabviz-cache"
#: a cache entry's name keeps this many bytes of its input's name (the rest is its key):
#: a 230-character input name must not give a name the file system refuses
STEM_BYTES = 64


class CachePlaceError(ValueError):
    """A cache that cannot go where the user asked (one line)."""


def mode() -> str:
    value = os.environ.get(ENV, "").strip() or "auto"
    if value not in MODES:
        raise CachePlaceError(f"{ENV}={value!r}: expected one of {', '.join(MODES)}")
    return value


def user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "collabviz"


def entry_stem(stem: str) -> str:
    """``stem`` cut to ``STEM_BYTES`` bytes of UTF-8 (whole characters)."""
    return stem.encode()[:STEM_BYTES].decode(errors="ignore")


def takes_writes(folder: Path) -> bool:
    """Whether ``folder`` may and can hold a new file: its owner write bit is set
    (the owner's intent, respected even as root) and a probe file can be made there."""
    try:
        if not stat.S_ISDIR(folder.stat().st_mode) or not folder.stat().st_mode & stat.S_IWUSR:
            return False
        fd, probe = tempfile.mkstemp(prefix=".collabviz-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
        return True
    except OSError:
        return False


def beside_takes_writes(input_folder: Path) -> bool:
    """Whether ``input_folder/.collabviz-cache`` can take a new entry (made if missing)."""
    if not takes_writes(input_folder):
        cache = input_folder / BESIDE
        return cache.is_dir() and takes_writes(cache)  # a cache folder given to us inside a closed one
    cache = input_folder / BESIDE
    return not cache.exists() or takes_writes(cache)


def user_folder(input_folder: Path) -> Path:
    """The user-cache twin of ``input_folder/.collabviz-cache``: one folder per input
    folder (by its resolved path), so two folders' ``street.mp4`` never share a name."""
    where = hashlib.sha1(os.fsencode(input_folder.resolve())).hexdigest()[:16]
    return user_cache_dir() / "inputs" / where


def read_folders(input_folder: Path) -> list[Path]:
    """Where this mode looks for an existing entry of an input in ``input_folder``."""
    chosen = mode()
    if chosen == "off":
        return [private_folder()]
    return {"auto": [input_folder / BESIDE, user_folder(input_folder)],
            "beside": [input_folder / BESIDE], "user": [user_folder(input_folder)]}[chosen]


def write_folder(input_folder: Path) -> Path:
    """Where a new entry of an input in ``input_folder`` goes, decided before the work."""
    chosen = mode()
    if chosen == "off":
        return private_folder()
    if chosen in ("auto", "beside") and beside_takes_writes(input_folder):
        return input_folder / BESIDE
    if chosen == "beside":
        raise CachePlaceError(f"{input_folder}: cannot write {BESIDE}/ here (read-only, or its mode "
                              f"lacks the owner write bit); "
                              f"use --cache user (or auto) to keep the cache in {user_cache_dir()}")
    return user_folder(input_folder)


def note(line: str) -> None:
    """A cache problem that was repaired on the way: one line on stderr."""
    print(f"note: {line}", file=sys.stderr, flush=True)


def touch(entry: Path) -> None:
    """Mark a cache entry most recently used; a cache this process cannot change only costs speed."""
    try:
        os.utime(entry)
    except OSError:
        pass


def discard(entry: Path) -> None:
    """Remove a cache entry if this process can."""
    try:
        entry.unlink(missing_ok=True)
    except OSError:
        pass


def keep_newest(directory: Path, pattern: str, keep: int) -> None:
    """Remove all but the ``keep`` most recently used entries matching ``pattern``."""
    def used(entry: Path) -> float:
        try:
            return entry.stat().st_mtime
        except OSError:
            return 0.0   # gone meanwhile: the first to go
    for stale in sorted(directory.glob(pattern), key=used, reverse=True)[keep:]:
        discard(stale)


@lru_cache(maxsize=1)
def private_folder() -> Path:
    """``off``: a folder of this process only, removed at exit."""
    folder = Path(tempfile.mkdtemp(prefix="collabviz-nocache-"))
    atexit.register(shutil.rmtree, folder, True)
    return folder
