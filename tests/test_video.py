"""A clip's video as the Rerun web viewer can show it: B-frame H.264 (the street
video, the sample clips) goes out as a cached Constrained Baseline copy with
one frame per sample in display order; the timeline plays at the clip's fps."""

from pathlib import Path

import pytest

from collabviz import video as video_mod
from collabviz.clip import open_clip
from collabviz.recording import blueprint
from collabviz.video import mp4_facts, video_payload, web_playable

from conftest import ROOT, shared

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


def test_a_b_frame_video_is_detected_and_a_playable_one_passes(tmp_path):
    facts = mp4_facts(CLIP_L / "video.mp4")
    assert facts.codec == "avc1" and facts.reordered         # x264 defaults: B-frames
    assert web_playable(CLIP_L / "video.mp4") is None
    assert mp4_facts(ROOT / "README.md") is None
    copy = video_mod.transcoded(CLIP_L / "video.mp4", 30)   # beside it, in .collabviz-cache/
    assert copy.parent.name == ".collabviz-cache" and web_playable(copy) == copy


def test_the_street_video_is_prepared_once_without_b_frames(tmp_path, monkeypatch):
    street = shared("videos", "street-people.mp4")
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
