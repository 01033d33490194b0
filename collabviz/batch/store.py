"""The output folder of a batch: whose it is, which results in it are finished,
and writing them.

A batch writes only into a folder it can call its own: a new or empty one, one
holding its marker file (``.collabviz-batch``, written first), or one holding
none of the names a batch writes (``--out .`` beside plain videos). Anything
else is refused before any work starts, so a ``summary.md`` or a
``<name>/result.json`` from elsewhere is never overwritten.

Each input's folder holds ``result.json`` (``result.rrd`` with ``--rrd``) and
``batch.json``, written last, which names the input's key and the SHA-1 of each
result file. A result counts as finished only when ``batch.json`` is whole and
every file it names has those bytes: a truncated or damaged one is redone, not
trusted. Before a result is replaced, or when its input now fails,
``batch.json`` is first rewritten without a key, so no crash in between leaves a
complete-looking old result.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pipeline.atomic import write_bytes_atomic, write_text_atomic

from ..errors import UserError
from .work import sha1_file

MARKER = ".collabviz-batch"
RESULT, RECORDING, META = "result.json", "result.rrd", "batch.json"
AGGREGATES = ("sentences.parquet", "summary.md", "summary.json", "failures.json")
META_FORMAT = "collabviz.batch.input"
META_VERSION = 2
# what an input's folder may not be called: the batch's own files, and names a
# reader would take for them (``summary``, ``failures``)
RESERVED = frozenset({MARKER, *AGGREGATES, *(a.split(".")[0] for a in AGGREGATES)})


def check_out(out: Path, inputs: list[str], names: list[str]) -> None:
    """Refuse an output folder whose writing would land in or on an input: a clip
    folder that is also DIR/<name>/, say, however it is reached (symlinks resolved;
    ``--out .`` beside plain videos is fine)."""
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: --out must be a folder, and this is a file")
    root = Path(os.path.realpath(out))
    written = [Path(os.path.realpath(root / n)) for n in (*names, *AGGREGATES, MARKER)]
    for item in inputs:
        path = Path(os.path.realpath(item))
        inside = path.is_dir() and path in root.parents  # --out somewhere in an input folder
        for target in written:
            if path == target or target in path.parents or path == root or inside:
                raise UserError(f"{item}: --out {out} would write into this input ({target.name}); "
                                f"give another output folder")


def claim(out: Path, names: list[str]) -> None:
    """Refuse ``out`` in one line, before any work, when it holds files a batch did
    not write (``mark`` then makes it the batch's when the first file is written)."""
    if out.is_dir():
        ours = (out / MARKER).is_file()
        if not ours:
            clash = next((n for n in (*AGGREGATES, *names) if os.path.lexists(out / n)), None)
            if clash is not None:
                raise UserError(f"{out}: not a collabviz batch folder (no {MARKER}) and it already holds "
                                f"{clash}; give a new or empty --out folder")
        for name in names:
            folder = out / name
            if folder.is_symlink() or (folder.exists() and not folder.is_dir()):
                raise UserError(f"{folder}: in the way of this input's results (not a folder of its own); "
                                f"move it or give another --out")
            if folder.is_dir() and any(folder.iterdir()) and not owned(folder):
                raise UserError(f"{folder}: not written by collabviz batch (no {META} of its own); "
                                f"move it or give another --out")


def mark(out: Path) -> None:
    """``out`` made this batch's folder: its marker, written before anything else."""
    out.mkdir(parents=True, exist_ok=True)
    if not (out / MARKER).is_file():
        write_text_atomic(out / MARKER, json.dumps({"format": "collabviz.batch.folder", "version": 1}) + "\n")


def _meta(folder: Path) -> dict[str, Any] | None:
    try:
        meta = json.loads((folder / META).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return meta if isinstance(meta, dict) and meta.get("format") == META_FORMAT else None


def owned(folder: Path) -> bool:
    """Whether an input's folder is a batch's (its ``batch.json``, whole or not:
    a crash may have cut it). A cut one still names the format near its start."""
    try:
        with open(folder / META, "rb") as fh:
            return META_FORMAT.encode() in fh.read(4096)
    except OSError:
        return False


def finished(folder: Path, rrd: bool) -> dict[str, Any] | None:
    """``batch.json`` of a finished, intact result in ``folder`` (None: redo it):
    every file it lists has the bytes it names, and the recording is there if asked for."""
    meta = _meta(folder)
    if meta is None or not isinstance(meta.get("key"), str) or not isinstance(meta.get("files"), dict):
        return None
    files = meta["files"]
    if RESULT not in files or (rrd and RECORDING not in files):
        return None
    for name, digest in files.items():
        if name not in (RESULT, RECORDING):
            return None
        try:
            if (folder / name).is_symlink() or sha1_file(folder / name) != digest:
                return None
        except OSError:
            return None
    return meta


def read_result(folder: Path) -> dict[str, Any]:
    return json.loads((folder / RESULT).read_text(encoding="utf-8"))


def retire(folder: Path, meta: dict[str, Any]) -> None:
    """Unmark the result in ``folder`` (``batch.json`` rewritten without a key, as
    ``meta`` says why), then remove its files: nothing stale looks finished."""
    if not folder.is_dir():
        return
    write_text_atomic(folder / META, json.dumps({"format": META_FORMAT, "version": META_VERSION, **meta},
                                                indent=1))
    for name in (RESULT, RECORDING):
        try:
            (folder / name).unlink()
        except FileNotFoundError:
            pass


def write_result(folder: Path, result_json: str, rrd: bytes | None, meta: dict[str, Any]) -> None:
    """An input's result files, then its ``batch.json`` naming their digests."""
    folder.mkdir(exist_ok=True)
    retire(folder, {"status": "writing", "input": meta.get("input"), "name": meta.get("name")})
    write_text_atomic(folder / RESULT, result_json)
    files = {RESULT: sha1_file(folder / RESULT)}
    if rrd is not None:
        write_bytes_atomic(folder / RECORDING, rrd)
        files[RECORDING] = sha1_file(folder / RECORDING)
    write_text_atomic(folder / META, json.dumps(
        {"format": META_FORMAT, "version": META_VERSION, **meta, "files": files}, indent=1))
