"""The viewer's clip layers (the boxes and their placed labels) kept on disk between sessions.

A new tuning session on an 18,000-frame clip reads its detections from the
detections cache in milliseconds, but then spent seconds building the box
layers again (``recording.clip_chunks``: label placement, box columns):
more than a third of ``json.loads`` of the file. Those layers depend only on
the detections and on the code that draws them, so their Rerun chunks are kept
here as an ``.rrd`` file and read back (a tenth of a second) by the next
session that opens the same detections.

* **Key**: a digest of every field of the detections (what the layers are
  drawn from), the source of every ``collabviz`` and ``pipeline`` module (an
  edited or upgraded collabviz draws differently), and the rerun-sdk
  version (the chunk encoding). The key is also the entry's recording id, so
  an entry renamed or copied over another is recognised on read, removed and
  built again; so is one that does not read (truncated, damaged).
* **Where**: beside the detections cache (``$COLLABVIZ_CACHE_DIR/chunks``,
  default the user cache's ``collabviz/chunks``), never beside an input;
  ``COLLABVIZ_CACHE=off`` keeps nothing. The ``KEEP`` most recently used
  entries stay. A cache that cannot be written only costs speed.
* **Written atomically** (``pipeline.atomic``): a session killed mid-write
  leaves no entry a later one would read.
* Views that embed an input file (``View.embeds_input``: the video, whose
  bytes the asset carries) are built each time and never copied here.
"""

from __future__ import annotations

import dataclasses
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipeline import cachedirs
from pipeline.atomic import write_bytes_atomic

from .views.base import Content, digest

SCHEMA = 1
#: entries kept (an 18,000-frame clip's boxes are ~10 MB)
KEEP = 8


def chunk_dir() -> Path:
    """Beside the detections cache: ``$COLLABVIZ_CACHE_DIR/chunks`` if set, else the user cache."""
    if os.environ.get("COLLABVIZ_CACHE_DIR"):
        return Path(os.environ["COLLABVIZ_CACHE_DIR"]) / "chunks"
    return cachedirs.user_cache_dir() / "chunks"


@lru_cache(maxsize=1)
def code_fingerprint() -> bytes:
    """Every module the layers may be drawn by, and the chunk encoding's version."""
    import hashlib
    import pyarrow as pa
    import rerun as rr
    import pipeline
    from . import __version__
    h = hashlib.sha1(f"schema {SCHEMA} collabviz {__version__} rerun {rr.__version__} pyarrow {pa.__version__}"
                     .encode(),
                     usedforsecurity=False)
    for package in (Path(__file__).parent, Path(pipeline.__file__).parent):
        for source in sorted(package.rglob("*.py")):
            h.update(source.relative_to(package.parent).as_posix().encode() + b"\0")
            h.update(source.read_bytes())
    return h.digest()


def key_of(content: Content) -> str:
    """The entry's key: the detections the layers are drawn from, and the code that draws them."""
    det = content.result.detections
    fields = [(f.name, getattr(det, f.name)) for f in dataclasses.fields(det) if f.name != "source"]
    parts = [code_fingerprint()]
    for name, value in fields:
        parts += [name, value] if isinstance(value, np.ndarray) else [name, repr(value)]
    return digest(*parts).hex()


def cached_clip_chunks(content: Content) -> list:
    """``recording.clip_chunks(content)``: the views that embed an input built now, the
    others read from the entry these detections and this code made, or built and kept."""
    from .recording import clip_chunks
    embedded = clip_chunks(content, embeds_input=True)
    if cachedirs.mode() == "off":
        return embedded + clip_chunks(content, embeds_input=False)
    key = key_of(content)
    entry = chunk_dir() / f"{key}.rrd"
    if entry.exists():
        try:
            chunks = read_entry(entry, key)
        except Exception as exc:  # noqa: BLE001 - whatever a damaged file raises: build again
            cachedirs.discard(entry)
            cachedirs.note(f"{entry}: damaged viewer cache entry ({type(exc).__name__}: {str(exc)[:80]}); "
                           "removed, building the boxes again")
        else:
            cachedirs.touch(entry)
            return embedded + chunks
    chunks = clip_chunks(content, embeds_input=False)
    try:
        write_entry(chunks, entry, key)
        cachedirs.keep_newest(entry.parent, "*.rrd", KEEP)
    except OSError:
        pass  # a read-only or full cache only costs speed
    return embedded + chunks


def write_entry(chunks: list, entry: Path, key: str) -> None:
    """The chunks as one recording whose id is ``key``, encoded in memory and written atomically."""
    import rerun as rr
    from .layout import APP_ID
    rec = rr.RecordingStream(APP_ID, recording_id=key, send_properties=False)
    stream = rec.binary_stream()
    rec.send_chunks(chunks)
    data = stream.read(flush=True)
    rec.disconnect()
    write_bytes_atomic(entry, data or b"")


def read_entry(entry: Path, key: str) -> list:
    """The entry's chunks; ValueError if it was written under another key."""
    import warnings
    from rerun.chunk import RrdReader
    # rerun warns ("no footer") on a truncated file: that is a damaged entry, said once, by
    # the caller. Warnings are recorded, not turned into errors: the filters are the
    # process's, and another thread's warning in this window must stay a warning.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reader = RrdReader(str(entry))
        found = [r.recording_id for r in reader.recordings()]
        chunks = reader.store().stream().to_chunks() if found == [key] else None
    readers = [w for w in caught if w.category.__name__ == "RerunWarning" or "/rerun/" in (w.filename or "")]
    for w in caught:
        if w not in readers:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if readers:
        raise ValueError(str(readers[0].message))
    if chunks is None:
        raise ValueError(f"it holds other chunks (recording {found[:1]}, not {key[:12]}…)")
    return chunks

