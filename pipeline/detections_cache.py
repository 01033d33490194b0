"""Validated detections kept as arrays (``.npz``), keyed by the file's bytes.

Reading and validating a long clip's JSON costs seconds (an 18,000-frame,
57 MB file: ~3 s of ``json.loads`` and ~5 s of validation on 2 busy cores);
loading the arrays it became costs a few tens of milliseconds. The key is a
hash of the file's bytes *and* of the loader's own source, so an edited file,
or a validator that learned a new rule, never meets a stale entry. Only files
that validated are cached, so a bad file reports its problems every time.

The cache lives in ``$COLLABVIZ_CACHE_DIR`` (default
``$XDG_CACHE_HOME/collabviz/detections``, i.e. ``~/.cache/...``) and keeps the
``KEEP`` most recently used entries; ``COLLABVIZ_CACHE=off`` (``--cache off``)
turns it off. Entries are verified on read and rebuilt when damaged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import bulk, cachedirs, inputfile
from . import detections as detections_mod
from .atomic import atomic_path
from .detections import Clip, Detections, detections_from_bytes, load_detections
from .types import Hand, Side

SCHEMA = 2  # 2: the key is stored inside each entry
KEEP = 16


def cache_dir() -> Path:
    if os.environ.get("COLLABVIZ_CACHE_DIR"):
        return Path(os.environ["COLLABVIZ_CACHE_DIR"])
    return cachedirs.user_cache_dir() / "detections"


@lru_cache(maxsize=1)
def _loader_fingerprint() -> bytes:
    """The loader's source: a change to validation invalidates every entry."""
    digest = hashlib.sha256(f"schema {SCHEMA}".encode())
    for module in (detections_mod, bulk, inputfile, __import__("pipeline.types", fromlist=["x"])):
        digest.update(Path(module.__file__).read_bytes())
    return digest.digest()


def key_of(data: bytes) -> str:
    return hashlib.sha256(_loader_fingerprint() + data).hexdigest()


def load_detections_cached(path: str | Path, directory: Path | None = None) -> Detections:
    """``load_detections(path)``, from the array cache when these bytes validated before.

    An entry is verified on read: the key stored inside it must be the one its
    name says (a file swapped in from another clip is refused), and every array
    must be there and intact (the zip's CRC). A damaged entry is removed, with a
    note on stderr, and rebuilt from the file; it is never trusted."""
    path = Path(path)
    try:
        data = inputfile.read_bytes(path)
    except inputfile.InputFileError:
        return load_detections(path)  # the loader reports the problem in its own words
    if cachedirs.mode() == "off":
        return detections_from_bytes(data, path)
    directory = directory or cache_dir()
    key = key_of(data)
    entry = directory / f"{key}.npz"
    if entry.exists():
        try:
            det = read_entry(entry, source=str(path), key=key)
        except Exception as exc:  # noqa: BLE001 - whatever a damaged zip raises: rebuild
            cachedirs.discard(entry)
            cachedirs.note(f"{entry}: damaged cache entry ({type(exc).__name__}: {str(exc)[:80]}); "
                           f"removed, validating {path} again")
        else:
            cachedirs.touch(entry)   # most recently used
            return det
    det = detections_from_bytes(data, path)  # the bytes already read: a long file is read once
    try:
        write_entry(det, entry, key)
        cachedirs.keep_newest(directory, "*.npz", KEEP)
    except OSError:
        pass  # a read-only or full cache only costs speed
    return det


def write_entry(det: Detections, entry: Path, key: str) -> None:
    arrays, meta = {}, {"key": key}
    for f in dataclasses.fields(det):
        value = getattr(det, f.name)
        if isinstance(value, np.ndarray):
            arrays[f.name] = value
        elif value is None:
            meta[f.name] = None
        elif f.name == "clip":
            meta["clip"] = dataclasses.asdict(value)
        elif f.name == "hands":
            meta["hands"] = [[h.person, h.side.value] for h in value]
        elif f.name != "source":
            meta[f.name] = list(value)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with atomic_path(entry) as tmp:  # makes the folder too
        with open(tmp, "wb") as out:
            np.savez(out, **arrays)


def read_entry(entry: Path, source: str, key: str) -> Detections:
    """The entry's detections; ValueError if it was written under another key or
    lacks a field (reading each array checks its CRC: BadZipFile on damage)."""
    with np.load(entry, allow_pickle=False) as npz:
        meta = json.loads(npz["meta"].tobytes())
        arrays = {name: npz[name] for name in npz.files if name != "meta"}
    if not isinstance(meta, dict) or meta.get("key") != key:
        raise ValueError("it holds another file's detections (its key does not match)")
    names = {f.name for f in dataclasses.fields(Detections)} - {"source"}
    if names - set(arrays) - set(meta):
        raise ValueError(f"missing {', '.join(sorted(names - set(arrays) - set(meta)))}")
    values = {}
    for f in dataclasses.fields(Detections):
        if f.name in arrays:
            values[f.name] = arrays[f.name]
        elif f.name == "clip":
            values["clip"] = Clip(**meta["clip"])
        elif f.name == "hands":
            values["hands"] = tuple(Hand(p, Side(s)) for p, s in meta["hands"])
        elif f.name == "source":
            values["source"] = source
        elif f.name in meta:
            values[f.name] = None if meta[f.name] is None else tuple(meta[f.name])
    return Detections(**values)

