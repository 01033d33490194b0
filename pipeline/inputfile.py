"""Reading a file a person hands us: one line for whatever is wrong with it.

Detections, truth files, action tables, TOML and class lists all come from
outside; a file in
another encoding, binary data, nesting deeper than the decoder follows or an
integer too long to convert must each be named in one line, never surface as
a traceback from the decoder.
"""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any


class InputFileError(ValueError):
    """``str(exc)`` is one line: the file, then what is wrong with it."""

    def __init__(self, path: str | Path, problem: str):
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


def read_json(path: str | Path) -> Any:
    return decode_json(read_bytes(path), path)


def read_bytes(path: str | Path) -> bytes:
    path = Path(path)
    try:
        problem = not_a_regular_file(path)
        if problem:
            raise InputFileError(path, problem)
        return path.read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from None


def not_a_regular_file(path: Path) -> str | None:
    """Why ``path`` (after symlinks) is a FIFO, device or socket, which a read would
    wait on forever or never finish (``/dev/zero``), or None; a missing file is the
    reader's to report (``OSError``)."""
    mode = path.stat().st_mode
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) \
        else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
    return f"{kind}, not a regular file; give a file"


def decode_json(data: bytes, path: str | Path = "<bytes>") -> Any:
    problem = text_problem(data)
    if problem is None:
        try:
            return json.loads(data.decode("utf-8"))
        except json.JSONDecodeError as exc:
            problem = f"not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        except RecursionError:
            problem = "not JSON this tool reads: nested too deeply"
        except ValueError as exc:  # an integer of more than 4300 digits
            problem = "not JSON this tool reads: " + str(exc).split(";")[0]
    raise InputFileError(path, problem)


def text_problem(data: bytes) -> str | None:
    """Why ``data`` is not UTF-8 text, or None."""
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if data.startswith(bom):
            return f"encoded as {name}; save it as UTF-8"
    if b"\x00" in data:
        return "binary data (NUL bytes), not a text file"
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); save it as UTF-8"
    return None


def read_text(path: str | Path) -> str:
    """A UTF-8 text file (TOML, class names), or InputFileError naming why not."""
    data = read_bytes(path)
    problem = text_problem(data)
    if problem is not None:
        raise InputFileError(path, problem)
    return data.decode("utf-8")
