"""A clip's video in a recording: the H.264 file itself as an asset with frame
references, or, for anything Rerun cannot play, frames re-encoded as JPEG.

Prepared once per file version (``video_payload`` is cached): every tuning
re-run logs the same video.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import rerun as rr

TIMELINE = "frame"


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

    asset: rr.AssetVideo | None = None   # H.264: the file itself ...
    stamps: np.ndarray | None = None     # ... and its frame timestamps
    jpegs: tuple[bytes, ...] = ()        # anything else: frames re-encoded as JPEG


@lru_cache(maxsize=4)
def video_payload(path: str, mtime_ns: int, size: int, num_frames: int) -> VideoPayload:
    """Cached per file version: every tuning re-run logs the same video, and
    re-reading it cost 7 ms (H.264, 205 frames) to 585 ms (JPEG fallback, 1280×720)
    per run. ``mtime_ns`` and ``size`` are only part of the key."""
    if _is_h264(Path(path)):
        asset = rr.AssetVideo(contents=Path(path).read_bytes(), media_type="video/mp4")
        return VideoPayload(asset=asset, stamps=asset.read_frame_timestamps_nanos()[:num_frames])
    import cv2  # Rerun plays only H.264 assets: send the frames as JPEG images instead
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
    return VideoPayload(jpegs=tuple(blobs))


def _is_h264(video: Path) -> bool:
    import cv2
    from pipeline.perception.detect import quiet_ffmpeg
    quiet_ffmpeg()
    cap = cv2.VideoCapture(str(video))
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC))
    cap.release()
    code = "".join(chr((fourcc >> (8 * i)) & 0xFF) for i in range(4)).lower()
    return code in ("avc1", "h264", "x264")
