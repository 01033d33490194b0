"""What an importer is: a format's name, its options and a reader of v1 frames.

Each module of ``collabviz/importers/`` that ``MODULES`` names declares
``IMPORTER``: an ``Importer``. Its ``read`` turns the user's files into
``Imported`` clips (a v1 clip header, labels and frames, plus any other file
the clip folder holds, such as a contact truth); the registry (``__init__``)
writes each through ``pipeline.detections.document`` and ``output.py``, where
the v1 loader checks it before anything lands. An importer never writes.

Shared here, because every format that carries no frame size or rate needs
them: ``--video`` / ``--size`` / ``--fps`` resolved once (``clip_header``),
the relative link to the video, and reading many small files.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from pipeline.detections import MAX_SIDE
from pipeline.detections import show_value

#: the most input files one import reads (a folder of a million files is a mistake, said in one line)
MAX_FILES = 1_000_000
#: the largest frame number a file name may carry (the v1 loader bounds the rest)
MAX_FRAME = 10_000_000


class BadInput(ValueError):
    """Bad input: one line naming the file, frame and field (exit 2)."""


@dataclass(frozen=True)
class Imported:
    """One clip an importer read: everything its folder will hold."""

    clip: dict[str, Any]          # the v1 ``clip`` header (name, fps, width, height, num_frames[, video])
    labels: list[str]
    #: v1 frames (``index``, ``hands``, ``objects``[, ``persons``]); None: ``columns`` are the frames
    frames: list[dict[str, Any]] | None
    source: str                   # what it was read from, kept in the file (``source``)
    #: other files of the clip folder: name → text (checked by ``CHECKS`` of the registry)
    extra: dict[str, str] = field(default_factory=dict)
    #: the frames as ``pipeline.bulk.Bulk`` columns, when the importer made them so: the file is
    #: written from them (``v1_text``; ``frames`` None) and checked in memory by the loader's bulk
    #: checks (``detections_from_columns``), not by re-reading the file
    columns: Any = None


#: ``progress(done, total)``: files or frames read so far
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class Importer:
    name: str                                   # the FORMAT word of ``collabviz import FORMAT``
    summary: str                                # one line for ``collabviz import --help``
    add_arguments: Callable[[argparse.ArgumentParser], None]
    read: Callable[[argparse.Namespace, Progress, Path], list[Imported]]  # args, progress, out folder
    #: True: ``--out`` is the clip folder itself; False: a folder of clip folders (one per video)
    one_clip: bool = True
    description: str = ""


# ---- clip size and rate: --video, --size, --fps, or what the data says ----

def add_clip_arguments(p: argparse.ArgumentParser, size_hint: str = "", name_default: str = "") -> None:
    """``--video``, ``--fps``, ``--size`` for a format that does not carry them, and ``--name``."""
    p.add_argument("--video", metavar="V", help="the video the detections belong to: linked from the clip "
                   "(so `run` and `tune` show it), and its size and frame rate are the clip's")
    p.add_argument("--fps", metavar="F", type=_positive_float, help="frame rate (overrides the video's)")
    p.add_argument("--size", metavar="WxH", type=_size, help=f"frame size in pixels{size_hint}")
    p.add_argument("--name", help=f"the clip's name (default: {name_default})")


def unit_interval(text: str) -> float:
    """An argparse type: a number from 0 to 1 (a score, a confidence)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1, got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d{1,7})\s*[xX×]\s*(\d{1,7})\s*", text)
    if not m or not all(0 < int(v) <= MAX_SIDE for v in m.groups()):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (e.g. 1280x720), got {text!r}")
    return int(m[1]), int(m[2])


@dataclass(frozen=True)
class Geometry:
    width: int
    height: int
    fps: float
    video: Path | None


def geometry(args: argparse.Namespace, data_size: tuple[int, int] | None = None,
             data_says: str = "") -> Geometry:
    """Frame size and rate: flags over the video over what the data says; a clear
    error naming every way to give them when none does."""
    video = Path(args.video) if getattr(args, "video", None) else None
    v_size, v_fps = None, None
    if video is not None:
        from pipeline.perception.detect import InputError, open_source
        try:
            src = open_source(video)
        except InputError as exc:
            raise BadInput(f"--video {exc}") from None
        if src.kind != "video":
            raise BadInput(f"--video {video}: not a video file")
        v_size, v_fps = (src.width, src.height), src.fps
    size = getattr(args, "size", None) or v_size or data_size
    fps = getattr(args, "fps", None) or v_fps
    ways = {"frame size": ["--video V", "--size WxH", *([data_says] if data_says else [])],
            "frame rate": ["--video V", "--fps F"]}
    missing = [what for what, value in (("frame size", size), ("frame rate", fps)) if value is None]
    if missing:
        raise BadInput(f"the {' and '.join(missing)} of the clip: not in the input; give "
                       + "; ".join(f"{', '.join(ways[w][:-1])} or {ways[w][-1]}" if len(missing) == 1 else
                                   f"{w}: {' or '.join(ways[w])}" for w in missing))
    return Geometry(int(size[0]), int(size[1]), float(fps), video)


def clip_header(name: str, g: Geometry, num_frames: int, out: Path) -> dict[str, Any]:
    """The v1 clip header; the video linked by its path relative to the clip folder ``out``."""
    clip = {"name": name, "fps": g.fps, "width": g.width, "height": g.height, "num_frames": max(1, num_frames)}
    if g.video is not None:
        clip["video"] = Path(os.path.relpath(g.video.resolve(), Path(out).resolve())).as_posix()
    return clip


# ---- reading many small files ----

def listed(folder: Path, pattern: str, what: str) -> list[str]:
    """The files of ``folder`` whose names end with ``pattern``, sorted, as path strings (a
    ``Path`` per file costs more than reading a small file), bounded, or one line."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BadInput(f"{folder}: not a folder (expected {what})")
    names = []
    others = 0
    try:
        with os.scandir(folder) as it:
            for entry in it:
                if entry.name.endswith(pattern):
                    names.append(entry.name)
                    if len(names) > MAX_FILES:
                        raise BadInput(f"{folder}: more than {MAX_FILES:,} files of {what}; import a clip at a time")
                else:
                    others += 1
    except OSError as exc:
        raise BadInput(f"{folder}: cannot list: {exc.strerror or exc}") from None
    if not names:
        held = f"its {others:,} files and folders have other names" if others else "it is empty"
        raise BadInput(f"{folder}: no *{pattern} files in this folder ({held}; expected {what})")
    root = os.fspath(folder)
    return [os.path.join(root, n) for n in sorted(names)]


def arrow_rows(data: bytes, schema):
    """JSON objects, one after another, as an Arrow table of the fields ``schema`` names
    (the others skipped, unread), or None when the bytes are not UTF-8 text or Arrow's
    reader refuses them: the caller's careful path then says why, in its own words."""
    import pyarrow as pa
    import pyarrow.json as pj
    from pipeline.inputfile import text_problem
    if text_problem(data) is not None:
        return None
    options = pj.ParseOptions(explicit_schema=schema, unexpected_field_behavior="ignore", newlines_in_values=True)
    try:
        return pj.read_json(pa.BufferReader(data), parse_options=options,
                            read_options=pj.ReadOptions(block_size=len(data) + 1, use_threads=False))
    except (pa.ArrowException, ValueError, OverflowError):
        return None


def finite(value: Any, where: str, field_name: str, low: float = -1e9, high: float = 1e9) -> float:
    """``value`` as a finite float within [low, high], or one line naming where."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInput(f"{where}: {field_name}: expected a number, got {show(value)}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v) or not low <= v <= high:
        raise BadInput(f"{where}: {field_name}: expected a finite number in [{low:g}, {high:g}], got {show(value)}")
    return v


show = show_value   # a value in a message: the v1 loader's rule (one short line, never a dump)


def rounded(values, digits: int) -> np.ndarray:
    """``round(v, digits)`` of every value, as Python rounds (correctly, half to even on the
    exact value), at numpy's speed. Scaling by ``10 ** digits`` errs by at most half a unit
    in the last place of the product (about ``|scaled| * 1.1e-16``), so numpy's
    scale-and-round can only disagree where the scaled value lies that close to a half;
    the few within ``1e-12 * |scaled|`` of one go through Python's ``round``. (The
    division back is correctly rounded, as Python's decimal-to-float is.)"""
    a = np.asarray(values, dtype=float)
    scale = 10.0 ** digits
    scaled = a * scale
    out = np.rint(scaled) / scale
    near_half = np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) <= 1e-12 * np.maximum(1.0, np.abs(scaled))
    near_half |= ~np.isfinite(scaled) | (np.abs(scaled) >= 2.0 ** 52)
    for i in zip(*np.nonzero(near_half)):
        out[i] = round(float(a[i]), digits)
    return out


def read_input(path: Path) -> bytes:
    """An input file's bytes, or BadInput in one line: a FIFO or a device (``/dev/zero``)
    is refused before a read that would hang or never end (``inputfile.read_bytes``)."""
    from pipeline.inputfile import InputFileError, read_bytes
    try:
        return read_bytes(path)
    except InputFileError as exc:
        raise BadInput(str(exc)) from None


def read_inputs(paths: list, progress: "Progress", done_before: int = 0, total: int | None = None) -> list[bytes]:
    """Every file's bytes, in order, with progress; as ``read_input`` refuses a FIFO or device,
    but with one open and one ``fstat`` per file (a folder of 18,000 small files is read
    in a fraction of a second: ``Path.read_bytes`` costs three times that)."""
    out: list[bytes] = []
    total = total or len(paths)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    for done, path in enumerate(paths, start=done_before + 1):
        try:
            fd = os.open(path, flags)
        except OSError as exc:
            raise BadInput(f"{path}: cannot read: {exc.strerror or exc}") from None
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                read_input(path)   # its words for a FIFO, a device or a folder
                raise BadInput(f"{path}: not a regular file; give a file")
            chunks = [os.read(fd, st.st_size + 1)]
            while chunks[-1]:      # a file that grew since fstat is read to its end
                chunks.append(os.read(fd, 1 << 20))
        except OSError as exc:
            raise BadInput(f"{path}: cannot read: {exc.strerror or exc}") from None
        finally:
            os.close(fd)
        out.append(chunks[0] if len(chunks) == 2 else b"".join(chunks))
        if done % 512 == 0 or done == total:
            progress(done, total)
    return out


def refuse_special(path: Path) -> None:
    """BadInput for a FIFO or device, before anything opens it."""
    from pipeline.inputfile import not_a_regular_file
    try:
        problem = not_a_regular_file(Path(path))
    except OSError:
        return   # missing: the reader says so
    if problem:
        raise BadInput(f"{path}: {problem}")
