"""The sample clips: deterministic generation, truth consistent with the scenes, eval."""

import json

import pytest

from pipeline import Params, parse_detections, run
from collabviz.evaluate import action_slot, evaluate, score_clip
from collabviz.truth import parse_truth
from collabviz.scenes.clips import LABELS, SCENES
from collabviz.scenes.generate import dumps_detections, generate, seed_of, truth_document
from collabviz.scenes.noise import detect

from conftest import ROOT

CLIPS = ROOT / "sample_clips"


def masked(tokens):
    tokens = list(tokens)
    slot = action_slot(tokens)
    if slot is not None:
        tokens[slot] = "*"
    return tuple(tokens)


@pytest.mark.parametrize("key", list(SCENES))
def test_committed_clip_is_what_the_generator_makes(key):
    scene = SCENES[key]
    clip = CLIPS / scene.name
    assert (clip / "video.mp4").stat().st_size > 10_000
    assert (clip / "video.mp4").read_bytes()[4:8] == b"ftyp"
    assert (clip / "detections.json").read_text() == dumps_detections(detect(scene, LABELS, seed_of(scene)))
    assert json.loads((clip / "truth.json").read_text()) == truth_document(scene)


def x264_core(video: bytes) -> bytes:
    """The x264 build an H.264 stream was encoded with (its SEI names it)."""
    start = video.index(b"x264 - core ")
    return video[start:start + 16]


def test_rendering_is_byte_reproducible_across_processes(tmp_path):
    """The README's claim: `collabviz scenes` makes the committed files. Two fresh
    processes (other hash seeds): the same bytes; and the committed video of clip (j)
    (the one that differed by 20 bytes before the renderer left out CPU-dependent paths)."""
    import os
    import subprocess
    import sys
    pytest.importorskip("av")
    made = []
    for seed in ("1", "2"):
        out = tmp_path / seed
        env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": seed}
        subprocess.run([sys.executable, "-m", "collabviz", "scenes", "--only", "j", "--out", str(out)],
                       check=True, capture_output=True, env=env, timeout=120)
        made.append({name: (out / SCENES["j"].name / name).read_bytes()
                     for name in ("video.mp4", "detections.json", "truth.json")})
    assert made[0] == made[1]
    made = [m["video.mp4"] for m in made]
    committed = (CLIPS / SCENES["j"].name / "video.mp4").read_bytes()
    if x264_core(committed) != x264_core(made[0]):
        pytest.skip(f"the sample videos were encoded by {x264_core(committed)!r}, this PyAV has "
                    f"{x264_core(made[0])!r}: another encoder, other bytes")
    assert made[0] == committed


@pytest.mark.parametrize("key", list(SCENES))
def test_sample_videos_have_no_b_frames(key):
    """Decode order is display order, so the web viewer shows the file as it is
    (collabviz/video.py re-encodes a video with B-frames)."""
    av = pytest.importorskip("av")
    from collabviz.video import web_playable
    video = CLIPS / SCENES[key].name / "video.mp4"
    with av.open(str(video)) as c:
        packets = [(p.pts, p.dts) for p in c.demux(video=0) if p.size]
    with av.open(str(video)) as c:
        types = {str(f.pict_type) for f in c.decode(video=0)}
    assert len(packets) == 100 and all(pts == dts for pts, dts in packets)
    assert types <= {"I", "P", "PictureType.I", "PictureType.P", "1", "2"}, types
    assert web_playable(video) == video


def test_scenes_without_pyav_names_the_extra_and_writes_nothing(tmp_path):
    import os
    import subprocess
    import sys
    blocker = tmp_path / "no-av"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text("import sys\nsys.modules['av'] = None  # import av fails\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(blocker), str(ROOT)])}
    out = tmp_path / "clips"
    r = subprocess.run([sys.executable, "-m", "collabviz", "scenes", "--only", "a", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr == ("collabviz: scenes needs PyAV to encode the videos (--no-video skips them): "
                        "pip install 'collabviz[scenes]'\n")
    assert not out.exists()
    r = subprocess.run([sys.executable, "-m", "collabviz", "scenes", "--only", "a", "--out", str(out), "--no-video"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0 and sorted(p.name for p in (out / SCENES["a"].name).iterdir()) == [
        "detections.json", "truth.json"], r.stderr


def test_video_is_h264():
    import av
    with av.open(str(CLIPS / SCENES["a"].name / "video.mp4")) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and stream.frames in (0, 100)
        assert sum(1 for _ in c.decode(video=0)) == 100


@pytest.mark.parametrize("key", list(SCENES))
def test_truth_is_consistent_with_the_scene_script(key):
    """Without detector noise the scene's geometry yields exactly the expected
    hands and objects; only (l) adds the bowl its left hand never touches."""
    scene = SCENES[key]
    result = run(parse_detections(detect(scene, LABELS, 0, noise=False)), Params())
    got = sorted(masked(s.tokens) for s in result.sentences)
    want = sorted(masked(e.tokens) for e in scene.expected)
    if key == "l":
        extra = [t for t in got if t not in want]
        assert [t for t in got if t in want] == want and len(extra) == 1 and "bowl" in extra[0]
    else:
        assert got == want
    for e in scene.expected:
        slot = action_slot(list(e.tokens))
        assert (slot is None) == (not e.actions) and (slot is None or e.tokens[slot] in e.actions)


def test_all_twelve_clips_are_small():
    assert sum(p.stat().st_size for p in CLIPS.rglob("*") if p.is_file()) <= 15 * 2**20


def test_eval_counts_on_a_tiny_clip(tmp_path):
    clip = generate(SCENES["h"], tmp_path, video=False)
    truth = json.loads((clip / "truth.json").read_text())
    truth["expected"].append({"tokens": ["RH_P2", "knife", "Cut", "meat"], "actions": ["Cut"]})
    (clip / "truth.json").write_text(json.dumps(truth))
    report = evaluate(tmp_path, Params())
    assert (report["total"], report["correct"]) == (1, 0)
    assert report["sentence_precision"] == 1.0 and report["sentence_recall"] == 0.5
    assert report["object_accuracy"] == 0.5 and report["action_accuracy"] == 0.5
    c = report["clips"][0]
    assert c["missing"] == [["RH_P2", "knife", "Cut", "meat"]] and c["extra"] == []


def test_an_allowed_alternative_action_counts_as_correct():
    class S:
        def __init__(self, tokens):
            self.tokens, self.action_probs = tokens, None

    class R:
        sentences = [S(("RH_P1", "knife", "Chop", "LH_P1", "meat"))]
        actions = None
    truth = parse_truth({"format": "collabviz.truth", "version": 1, "clip": "x",
                         "expected": [{"tokens": ["RH_P1", "knife", "Cut", "LH_P1", "meat"],
                                       "actions": ["Cut", "Chop"]}]})
    assert score_clip(truth, R()).correct


def test_eval_of_the_twelve_clips_matches_the_paper(tmp_path):
    import subprocess
    import sys
    subprocess.run([sys.executable, "-m", "collabviz", "eval", str(CLIPS), "--out", str(tmp_path)],
                   check=True, capture_output=True, cwd=ROOT)
    report = json.loads((tmp_path / "eval.json").read_text())
    assert (report["total"], report["correct"]) == (12, 10)
    failed = {c["name"][0]: c for c in report["clips"] if not c["correct"]}
    assert set(failed) == {"k", "l"}
    # (k): right hands and objects, the corpus verb is not the one she performs
    k = failed["k"]
    assert [masked(t) for t in k["generated"]] == [masked(t) for t in k["expected"]]
    assert k["generated"][0][2] != "Spread"
    # (l): the overlap creates an association that does not exist
    l = failed["l"]
    assert l["missing"] == [] and len(l["extra"]) == 1 and "bowl" in l["extra"][0]
    assert "| l-not-touching-the-bowl |" in (tmp_path / "eval.md").read_text()
