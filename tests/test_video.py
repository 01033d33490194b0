"""A clip's video as the Rerun web viewer can show it: B-frame H.264 (the street
video, most files) goes out as a cached Constrained Baseline copy with
one frame per sample in display order; the timeline plays at the clip's fps."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from collabviz import video as video_mod
from collabviz.clip import open_clip
from collabviz.layout import blueprint
from collabviz.video import mp4_facts, video_payload, web_playable
from collabviz.viewer import RerunWebViewer

from conftest import ROOT, shared, shared_copy

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"


def probe(path: Path) -> dict:
    """ffprobe-like facts through PyAV: profile, picture types, packet timestamps."""
    av = pytest.importorskip("av")
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        packets = [(p.pts, p.dts, p.is_keyframe) for p in c.demux(s) if p.size]
        profile, rate = s.codec_context.profile, s.average_rate
    with av.open(str(path)) as c:
        types = [str(f.pict_type) for f in c.decode(video=0)]
    return {"profile": profile, "rate": rate, "packets": packets, "types": types}


def b_frame_video(path: Path, frames: int = 40) -> Path:
    """A small H.264 MP4 with x264's defaults: B-frames (what cameras and most files have)."""
    av = pytest.importorskip("av")
    with av.open(str(path), "w", format="mp4") as c:
        s = c.add_stream("libx264", rate=30)
        s.width, s.height, s.pix_fmt = 160, 96, "yuv420p"
        s.options = {"threads": "1"}
        for i in range(frames):
            img = np.zeros((96, 160, 3), np.uint8)
            img[:, (3 * i) % 160:(3 * i) % 160 + 20] = (200, 120, 40)
            c.mux(s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        c.mux(s.encode())
    return path


def test_a_b_frame_video_is_detected_and_a_playable_one_passes(tmp_path):
    video = b_frame_video(tmp_path / "b.mp4")
    facts = mp4_facts(video)
    assert facts.codec == "avc1" and facts.reordered         # x264 defaults: B-frames
    assert web_playable(video) is None
    assert web_playable(CLIP_L / "video.mp4") == CLIP_L / "video.mp4"  # rendered without B-frames
    assert mp4_facts(ROOT / "README.md") is None
    copy = video_mod.transcoded(video, 30)   # beside it, in .collabviz-cache/
    assert copy.parent.name == ".collabviz-cache" and web_playable(copy) == copy


def test_the_street_video_is_prepared_once_without_b_frames(tmp_path, monkeypatch):
    street = shared_copy(tmp_path / "in", "videos", "street-people.mp4")
    before = street.stat().st_mtime_ns, street.read_bytes()[:4096]
    original = probe(street)
    assert "B" in original["types"] or "3" in original["types"]  # what the viewer could not show
    n = 40
    stat = street.stat()
    video_payload.cache_clear()
    payload = video_payload(str(street), stat.st_mtime_ns, stat.st_size, n)
    made = payload.source
    assert made != street and made.exists()
    p = probe(made)
    assert p["profile"] in ("Baseline", "Constrained Baseline")
    assert all(t not in ("B", "3") for t in p["types"]) and len(p["types"]) == n
    pts = [a for a, _, _ in p["packets"]]
    assert pts == [d for _, d, _ in p["packets"]] == sorted(pts)   # decode order is display order
    assert p["rate"] == original["rate"] == 50
    assert sum(k for _, _, k in p["packets"]) == 1 + (n - 1) // 50  # a keyframe every second
    step = 1e9 / 50
    assert list(payload.stamps) == [round(i * step) for i in range(n)]
    assert (street.stat().st_mtime_ns, street.read_bytes()[:4096]) == before  # the input is untouched
    mtime = made.stat().st_mtime_ns
    video_payload.cache_clear()
    assert video_payload(str(street), stat.st_mtime_ns, stat.st_size, n).source == made
    assert made.stat().st_mtime_ns == mtime                           # reused, not re-encoded


def test_timeline_plays_at_the_clips_fps():
    import pipeline
    from pipeline.params import Params
    clip = open_clip(str(CLIP_L), None)
    result = pipeline.run(clip.detections, Params())
    panel = blueprint(result).time_panel
    assert panel.fps == clip.detections.clip.fps == 30
    assert panel.timeline is not None


ARTIFACTS = ROOT / "test-artifacts"
# The default blueprint's scene view ("detections and pairs"), as fractions of a
# 1400×900 window: left of the left column, top of the video area.
SCENE = (0.16, 0.10, 0.51, 0.40)


def scene_pixels(png: bytes) -> tuple[float, float]:
    """Spread of grey levels, and the share of near-white pixels, in the scene
    view: boxes on the white background alone give ~10-18 and > 0.85; a frame
    of the street video ~40-50 and ~0 (a dimmed stale frame: spread ~14)."""
    import cv2
    grey = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE).astype(float)
    h, w = grey.shape
    x0, y0, x1, y1 = SCENE
    region = grey[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w)]
    return float(region.std()), float((region > 245).mean())


@pytest.mark.slow
def test_the_street_video_shows_its_pixels_in_the_browser(tmp_path, chromium):
    """End to end: detect, run --rrd, the viewer serving that file, a screenshot.
    It lands on the last frame, where the viewer flushes its decoder, so the
    original B-frame file shows there too given time (measured: 68-131 s on a
    loaded machine); the decoder test below is the one that tells them apart.
    Ten frames: the viewer decodes from the keyframe to the last frame, so each
    frame more is time (50 frames: 162 s, 10: 90 s at a load of 12)."""
    street = shared_copy(tmp_path / "in", "videos", "street-people.mp4")
    objects, poses = shared("models", "yolox_nano.onnx"), shared("models", "movenet-multipose.onnx")
    det, rrd = tmp_path / "detections.json", tmp_path / "street.rrd"
    cli = [sys.executable, "-m", "collabviz"]
    subprocess.run(cli + ["detect", str(street), "--objects", str(objects), "--poses", str(poses),
                          "--max-frames", "10", "--out", str(det), "--quiet"], cwd=ROOT, check=True)
    subprocess.run(cli + ["run", str(det), "--rrd", str(rrd), "--quiet"], cwd=ROOT, check=True)
    shown = []
    with RerunWebViewer(files=(rrd,)) as viewer:
        page = chromium.new_page(viewport={"width": 1400, "height": 900})
        page.goto(viewer.web_url)
        deadline = time.monotonic() + 240  # software rendering and decoding on 2 busy cores
        while time.monotonic() < deadline:
            png = page.screenshot(timeout=120_000)
            shown.append(scene_pixels(png))
            if shown[-1][0] > 25 and shown[-1][1] < 0.3:
                break
            time.sleep(2)
        page.close()
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "street-video.png").write_bytes(png)
    spread, white = shown[-1]
    assert spread > 25 and white < 0.3, f"no video pixels in the scene view: {shown}"


# What the viewer meets in the browser: its decoder is configured as Rerun 0.41's
# web player does (avcC description, optimizeForLatency) and flushed only at the
# end of a video, so a frame must come out for every sample fed. A sample's frame
# comes out within milliseconds of the decoder taking the sample (its ``dequeue``
# event: measured 0-16 ms on a loaded machine), so after that event it is given
# ``settle`` ms more; a frame later than that counts as held. (Waiting a fixed 3 s
# per sample made the B-frame file, whose frames are held for good, cost 35 s.)
DECODE = """async ([codec, desc, w, h, chunks, settle]) => {
  const b64 = s => Uint8Array.from(atob(s), c => c.charCodeAt(0));
  const out = []; let err = null, taken = 0;
  const dec = new VideoDecoder({output: f => { out.push(f.timestamp); f.close(); }, error: e => { err = String(e); }});
  dec.ondequeue = () => { taken += 1; };
  dec.configure({codec, description: b64(desc), codedWidth: w, codedHeight: h, optimizeForLatency: true});
  const held = [];
  const pause = () => new Promise(r => setTimeout(r, 5));
  for (const c of chunks) {
    const fed = held.length + 1, before = taken, t0 = performance.now();
    dec.decode(new EncodedVideoChunk({type: c.key ? "key" : "delta", timestamp: c.ts, data: b64(c.data)}));
    while (out.length < fed && taken === before && dec.decodeQueueSize > 0 && err === null
           && performance.now() - t0 < 60000) await pause();
    const t1 = performance.now();
    while (out.length < fed && err === null && performance.now() - t1 < settle) await pause();
    held.push(fed - out.length);
  }
  await dec.flush();
  return {held, total: out.length, err};
}"""
#: ms a sample's frame may come after the decoder took the sample (60 times the slowest seen)
SETTLE_MS = 1000


def _chunks(path: Path, n: int):
    import base64
    av = pytest.importorskip("av")
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        extradata = bytes(s.codec_context.extradata)
        chunks = [{"key": bool(p.is_keyframe), "ts": int(p.pts * s.time_base * 1_000_000),
                   "data": base64.b64encode(bytes(p)).decode()} for p in c.demux(s) if p.size][:n]
        return ["avc1." + extradata[1:4].hex(), base64.b64encode(extradata).decode(), s.width, s.height, chunks,
                SETTLE_MS]


@pytest.mark.slow
def test_the_browsers_decoder_gives_a_frame_per_sample_of_the_prepared_video(tmp_path, chromium):
    import http.server
    import threading
    street = shared_copy(tmp_path / "in", "videos", "street-people.mp4")
    stat = street.stat()
    prepared = video_payload(str(street), stat.st_mtime_ns, stat.st_size, 40).source
    (tmp_path / "index.html").write_text("<html></html>")  # WebCodecs needs a secure context: loopback http
    handler = lambda *a: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path))  # noqa: E731
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        page = chromium.new_page()
        page.goto(f"http://127.0.0.1:{server.server_address[1]}/index.html")
        original = page.evaluate(DECODE, _chunks(street, 6))    # held from the second sample on
        ready = page.evaluate(DECODE, _chunks(prepared, 12))
        page.close()
    finally:
        server.shutdown()
    assert original["err"] is None and ready["err"] is None
    assert original["held"][-1] == max(original["held"]) == 2   # B-frames: the last two samples' frames wait for a flush
    assert original["total"] == 6 and ready["total"] == 12      # the flush gives them
    assert ready["held"] == [0] * 12       # the prepared copy: every sample's frame comes out
