"""Where a command writes: never over one of its own inputs, never twice to one file.

Every command that writes files (``run --json/--rrd``, ``lm build --out``,
``detect --out``, ``eval --out``, the tuning panel's exports) names its
outputs and inputs here before writing. An output that *is* an input (the
same file, however spelled: ``os.path.samefile`` sees through symlinks, hard
links and ``./``) is refused, as are two outputs naming one file. ``-`` is
standard output.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Iterable, Mapping

from .errors import UserError

STDOUT = "-"

PathLike = str | os.PathLike


def is_stdout(path: PathLike | None) -> bool:
    return path is not None and os.fspath(path) == STDOUT


def refuse_clashes(outputs: Mapping[str, PathLike | None],
                   inputs: Mapping[str, PathLike | Iterable[PathLike] | None]) -> None:
    """Raise UserError when an output would overwrite an input or another output.

    ``outputs``: what names the output (a flag, "export") → its path (None: not
    asked for). ``inputs``: what the input is ("detections", "video", "corpus") →
    a path or several; missing files cannot be overwritten and are skipped."""
    given = {name: os.fspath(p) for name, p in outputs.items() if p is not None}
    seen: dict[str, str] = {}
    for name, path in given.items():
        key = STDOUT if path == STDOUT else os.path.realpath(path)
        if key in seen:
            where = "standard output" if key == STDOUT else path
            raise UserError(f"{where}: both {seen[key]} and {name} would write it; give them different paths")
        seen[key] = name
    files = [(role, os.fspath(p)) for role, value in inputs.items() for p in _paths(value)]
    for name, path in given.items():
        if path == STDOUT or not os.path.exists(path):
            continue
        for role, source in files:
            if _same(path, source):
                raise UserError(f"{path}: {name} would overwrite the {role} this command reads "
                                f"({source}); write somewhere else")


def _paths(value) -> list[PathLike]:
    if value is None:
        return []
    if isinstance(value, (str, os.PathLike)):
        return [value]
    return [p for p in value if p is not None]


def _same(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def write_output(path: PathLike, data: str | bytes) -> None:
    """``data`` to ``path`` atomically, or to standard output for ``-``."""
    from pipeline.atomic import write_bytes_atomic, write_text_atomic
    if is_stdout(path):
        if isinstance(data, bytes):
            sys.stdout.flush()
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
        else:
            sys.stdout.write(data)
            sys.stdout.flush()
    elif isinstance(data, bytes):
        write_bytes_atomic(Path(path), data)
    else:
        write_text_atomic(Path(path), data)


def describe(path: PathLike) -> str:
    """How to report what was written: ``wrote out.json`` (nothing for standard output)."""
    return "" if is_stdout(path) else f"wrote {os.fspath(path)}"
