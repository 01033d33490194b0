"""A clip's video in a recording, as the Rerun web viewer can show it.

The viewer decodes an ``AssetVideo`` with the browser's WebCodecs decoder and
asks it for one frame at a time, flushing only at the end of the video.
Measured in headless Chromium (software decoding): an H.264 stream with
B-frames (frames stored in another order than shown: MP4 composition offsets)
gives back N - 2 frames for N samples until a flush, so a paused or seeked
viewer waits on the last two and, on a busy machine, shows the boxes on a white
background for a minute or more (``street-people.mp4``: High profile, B-frames,
keyframes 150 frames apart). A stream without reordering gives back one frame
per sample. So a video the browser plays frame by frame is logged as it is;
anything else is re-encoded once per file version (Constrained Baseline
H.264, no B-frames, a keyframe every second so a seek decodes at most one
second) into ``.collabviz-cache/`` beside it, or the user's cache directory
when that folder does not take it (``pipeline.cachedirs``, which also honours
``--cache user|off``), or into memory when neither can hold it (a full disk).
The user's file is never touched. Without PyAV (the ``scenes`` or ``test``
extra) such a video goes out as JPEG frames instead.
"""

from __future__ import annotations

import errno
import hashlib
import io
import mmap
import struct
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from pathlib import Path

import numpy as np
import rerun as rr

from pipeline import cachedirs
from pipeline.atomic import atomic_path

TIMELINE = "frame"
RECIPE = "web1"  # part of every transcode's name: a new recipe never reuses an old file
PLAYABLE_PROFILES = {66: "Baseline", 77: "Main", 100: "High"}  # 8-bit 4:2:0, what browsers decode


def frame_index(n: int) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(TIMELINE, sequence=np.arange(n))]


def log_video(rec: rr.RecordingStream, num_frames: int, video: Path | None) -> None:
    if video is None or not video.exists():
        return
    stat = video.stat()
    payload = video_payload(str(video.resolve()), stat.st_mtime_ns, stat.st_size, num_frames)
    if payload.asset is not None:
        rec.log("scene/video", payload.asset, static=True)
        rec.send_columns("scene/video", indexes=frame_index(len(payload.stamps)),
                         columns=rr.VideoFrameReference.columns_nanos(payload.stamps))
    elif payload.jpegs:
        rec.send_columns("scene/video", indexes=frame_index(len(payload.jpegs)),
                         columns=rr.EncodedImage.columns(blob=payload.jpegs,
                                                         media_type=["image/jpeg"] * len(payload.jpegs)))


@dataclass(frozen=True)
class VideoPayload:
    """What a clip's video becomes in a recording, prepared once."""

    asset: rr.AssetVideo | None = None   # H.264 the browser plays frame by frame ...
    stamps: np.ndarray | None = None     # ... and its frame timestamps
    jpegs: tuple[bytes, ...] = ()        # without PyAV, anything else: frames as JPEG
    source: Path | None = None           # the file the asset holds (the input, or its transcode)


@lru_cache(maxsize=4)
def video_payload(path: str, mtime_ns: int, size: int, num_frames: int) -> VideoPayload:
    """Cached per file version: every tuning re-run logs the same video.
    ``mtime_ns`` and ``size`` are only part of the key."""
    playable = web_playable(Path(path))
    if playable is None:
        try:
            playable = transcoded(Path(path), num_frames)
        except (ImportError, ValueError):  # no PyAV, or a file it cannot read (InvalidDataError)
            return VideoPayload(jpegs=_jpeg_frames(path, num_frames))
    in_memory = isinstance(playable, bytes)
    asset = rr.AssetVideo(contents=playable if in_memory else playable.read_bytes(), media_type="video/mp4")
    return VideoPayload(asset=asset, stamps=asset.read_frame_timestamps_nanos()[:num_frames],
                        source=None if in_memory else playable)


def web_playable(video: Path) -> Path | None:
    """``video`` itself if the web viewer can show any of its frames on request, else None."""
    facts = mp4_facts(video)
    ok = (facts is not None and facts.codec in ("avc1", "avc3") and facts.profile in PLAYABLE_PROFILES
          and not facts.reordered and not facts.fragmented)
    return video if ok else None


# --- what an MP4 file holds (its boxes, without decoding) -------------------

@dataclass(frozen=True)
class Mp4Facts:
    codec: str            # the video sample entry: avc1, avc3, hvc1, av01, ...
    profile: int | None   # H.264 profile_idc from avcC (66 Baseline, 77 Main, 100 High)
    samples: int          # frames in the track
    reordered: bool       # composition offsets differ: stored in another order than shown (B-frames)
    fragmented: bool      # samples in movie fragments (moof), which the table walk does not see


def mp4_facts(path: Path) -> Mp4Facts | None:
    """The first video track's facts, or None if ``path`` is not an MP4 with one."""
    try:
        with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            top = dict((kind, (start, end)) for kind, start, end in _boxes(data, 0, len(data)))
            if "ftyp" not in top or "moov" not in top:
                return None
            fragmented = "moof" in top or _child(data, *top["moov"], "mvex") is not None
            for kind, start, end in _boxes(data, *top["moov"]):
                if kind != "trak":
                    continue
                mdia = _child(data, start, end, "mdia")
                hdlr = mdia and _child(data, *mdia, "hdlr")
                if not hdlr or data[hdlr[0] + 8:hdlr[0] + 12] != b"vide":
                    continue
                stbl = _child(data, *_child(data, *mdia, "minf"), "stbl")
                return _track_facts(data, stbl, fragmented)
    except (OSError, ValueError, TypeError, struct.error):
        return None
    return None


def _boxes(data, start: int, end: int):
    """(kind, payload start, payload end) of the boxes in ``data[start:end]``."""
    i = start
    while i + 8 <= end:
        size, kind = struct.unpack_from(">I4s", data, i)
        header = 8
        if size == 1:
            size, header = struct.unpack_from(">Q", data, i + 8)[0], 16
        elif size == 0:
            size = end - i
        if size < header:
            return
        yield kind.decode("latin-1"), i + header, min(i + size, end)
        i += size


def _child(data, start: int, end: int, name: str) -> tuple[int, int] | None:
    return next(((s, e) for kind, s, e in _boxes(data, start, end) if kind == name), None)


def _track_facts(data, stbl: tuple[int, int], fragmented: bool) -> Mp4Facts:
    stsd = _child(data, *stbl, "stsd")
    entry = stsd[0] + 8                        # version/flags, entry count, then the first entry
    codec = bytes(data[entry + 4:entry + 8]).decode("latin-1")
    profile = None
    if codec in ("avc1", "avc3"):              # visual sample entry: 78 bytes, then its boxes
        entry_end = entry + struct.unpack_from(">I", data, entry)[0]
        avcc = _child(data, entry + 8 + 78, entry_end, "avcC")
        profile = data[avcc[0] + 1] if avcc else None
    stsz = _child(data, *stbl, "stsz")
    samples = struct.unpack_from(">I", data, stsz[0] + 8)[0] if stsz else 0
    offsets: set[int] = set()
    ctts = _child(data, *stbl, "ctts")
    if ctts:
        version = data[ctts[0]]
        count = struct.unpack_from(">I", data, ctts[0] + 4)[0]
        pairs = struct.unpack_from(f">{2 * count}{'i' if version else 'I'}", data, ctts[0] + 8)
        offsets = set(pairs[1::2])
    return Mp4Facts(codec, profile, samples, reordered=len(offsets) > 1, fragmented=fragmented)


# --- the transcode, once per file version -----------------------------------

def transcoded(video: Path, num_frames: int) -> Path | bytes:
    """The cached web-playable copy of ``video``'s first ``num_frames`` frames
    (made now if missing), or, when no cache directory can hold it (read-only,
    full disk), the copy's bytes, made in memory: a cache only saves time.
    Raises ImportError without PyAV."""
    import av  # noqa: F401  (fail before anything is written)
    with open(video, "rb") as fh:
        digest = hashlib.file_digest(fh, "sha1").hexdigest()[:16]
    name = f"{cachedirs.entry_stem(video.stem)}-{digest}-{num_frames}f-{RECIPE}.mp4"
    for directory in web_copy_folders(video.parent):
        target = directory / name
        if target.exists():
            return target
        try:
            with atomic_path(target) as tmp:
                encode_web_h264(video, tmp, num_frames)
            return target
        except OSError as e:  # read-only, not ours, full: the next place, then memory
            if e.errno not in _NO_ROOM:  # anything else (a video PyAV cannot read) is the caller's
                raise
    memory = io.BytesIO()
    encode_web_h264(video, memory, num_frames)
    return memory.getvalue()


#: why a cache directory cannot hold the web copy: read-only, not ours, full, over a size limit
_NO_ROOM = {errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


def web_copy_folders(folder: Path) -> list[Path]:
    """Where a web copy of a video in ``folder`` is looked for and made, in order: the
    folder's ``.collabviz-cache`` when it takes writes (``cachedirs``), then the user
    cache, as ``--cache`` allows; where none is left, the copy is made in memory."""
    mode = cachedirs.mode()
    beside = [folder / cachedirs.BESIDE] if mode in ("auto", "beside") and \
        cachedirs.beside_takes_writes(folder) else []
    return {"off": [], "beside": beside, "user": [cachedirs.user_cache_dir()],
            "auto": beside + [cachedirs.user_cache_dir()]}[mode]


def encode_web_h264(src: Path, dst: Path | io.BytesIO, num_frames: int) -> None:
    """Re-encode the first ``num_frames`` frames: Constrained Baseline H.264
    (no B-frames by definition), yuv420p, a keyframe every second, frame ``n``
    at ``n / fps``. One encoder thread, as in ``scenes/render.py``: the same
    input gives the same bytes."""
    import av
    with av.open(str(src)) as inp, av.open(dst if isinstance(dst, io.BytesIO) else str(dst), "w",
                                           format="mp4") as out:
        stream = inp.streams.video[0]
        stream.thread_type = "AUTO"
        rate = Fraction(stream.average_rate or stream.guessed_rate or 30).limit_denominator(1001)
        width, height = stream.codec_context.width & ~1, stream.codec_context.height & ~1
        enc = out.add_stream("libx264", rate=rate)
        enc.width, enc.height, enc.pix_fmt = width, height, "yuv420p"
        enc.options = {"profile": "baseline", "preset": "veryfast", "crf": "20", "threads": "1",
                       "g": str(max(1, round(rate)))}
        for n, frame in enumerate(inp.decode(stream)):
            if n >= num_frames:
                break
            frame = frame.reformat(width=width, height=height, format="yuv420p")
            frame.pts, frame.time_base = n, 1 / rate
            out.mux(enc.encode(frame))
        out.mux(enc.encode())


def _jpeg_frames(path: str, num_frames: int) -> tuple[bytes, ...]:
    import cv2
    cap = cv2.VideoCapture(path)
    blobs = []
    while len(blobs) < num_frames:
        ok, frame = cap.read()
        if not ok:
            break
        blobs.append(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes())
    cap.release()
    if not blobs:
        from .errors import warn
        warn(f"{path}: clip.video: not a video OpenCV can decode; the recording has no video")
    return tuple(blobs)
