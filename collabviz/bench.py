"""``collabviz bench``: the speed targets, measured.

Long-clip cases (``long_clip_cases``): an 18,000-frame clip in a tuning
session with a real viewer: ``open`` (first and cached), ``tune`` (median and
max of 20 changes, and the old full re-run path in the same run), the
incremental pipeline per kind of change; ``--memory`` adds resident memory over
1,000 changes.

Pipeline cases: synthetic clips (2 persons, 4 hands, 12 objects) of 100 and
18,000 frames, full ``pipeline.run`` with the vectorised stages and with the
literal reference loops. Targets: 100 frames <= 20 ms, 18,000 frames <= 1.5 s,
>= 20x faster than the reference at 18,000 frames.
"""

from __future__ import annotations

import json
import time
from typing import Callable

from .samples import sample_clips_dir

CASES = (100, 18_000)
TARGETS = {100: 0.020, 18_000: 1.5}
RATIO_TARGET = 20.0


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def pipeline_cases(quick: bool = False) -> list[dict]:
    from pipeline import ActionModel, Params, reference, run
    from pipeline.synthetic import random_clip
    model = ActionModel.default()
    params = Params()
    cases = []
    for frames in ((100, 1000) if quick else CASES):
        det = random_clip(frames, persons=2, objects=12, seed=frames)
        run(det, params, model)  # warm caches (aligned tables, nltk)
        fast = best_of(lambda: run(det, params, model), 20 if frames <= 1000 else 3)
        ref = best_of(lambda: run(det, params, model, pairer=reference.pair,
                                  find=reference.find_interactions), 3 if frames <= 1000 else 1)
        case = {"name": "pipeline", "frames": frames, "fast_s": fast, "reference_s": ref,
                "ratio": ref / fast}
        if frames in TARGETS:
            case["target_s"] = TARGETS[frames]
            case["meets_target"] = fast <= TARGETS[frames] and (
                frames != 18_000 or ref / fast >= RATIO_TARGET)
        cases.append(case)
    return cases


def preset_cases(quick: bool = False) -> list[dict]:
    """Preset ``contact`` (every cue measured and applied) against ``paper`` on
    the same clip; target: within 2x at 18,000 frames."""
    from pipeline import ActionModel, Params, run
    from pipeline.synthetic import random_clip
    model = ActionModel.default()
    frames = 1000 if quick else 18_000
    det = random_clip(frames, persons=2, objects=12, seed=frames)
    paper, contact = Params.preset("paper"), Params.preset("contact")
    run(det, contact, model)
    t_paper = best_of(lambda: run(det, paper, model), 3)
    t_contact = best_of(lambda: run(det, contact, model), 3)
    ratio = t_contact / t_paper
    return [{"name": "preset", "preset": "contact", "frames": frames, "fast_s": t_contact,
             "paper_s": t_paper, "ratio_to_paper": ratio, "target_ratio": 2.0,
             "meets_target": ratio <= 2.0}]


def action_cases() -> list[dict]:
    """Eq. (1) over full belief vectors of every object the shipped table knows."""
    import numpy as np
    from pipeline import ActionModel
    model = ActionModel.default()
    aligned = model.aligned(model.objects)
    rng = np.random.default_rng(0)
    first, second = rng.dirichlet(np.ones(len(model.objects)), size=2)
    n = 2000
    per_call = best_of(lambda: [aligned.predict(first, second) for _ in range(n)], 3) / n
    return [{"name": "eq1", "labels": len(model.objects), "fast_s": per_call,
             "target_s": 1e-4, "meets_target": per_call <= 1e-4}]


def recording_cases(quick: bool) -> list[dict]:
    """Result → .rrd on disk (headless), imports excluded: the shipped 100-frame
    sample clip (with its H.264 video) and a synthetic 18,000-frame clip."""
    import tempfile
    from pathlib import Path
    from pipeline import Params, run
    from pipeline.synthetic import random_clip
    from .clip import open_clip, verdict
    from .recording import write_rrd
    cases = []
    samples = sample_clips_dir()  # the checkout's, or the wheel's
    root = samples / "l-not-touching-the-bowl" if samples else None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.rrd"
        if root is not None and root.exists():
            clip = open_clip(root)

            def sample():
                result = run(clip.detections, Params())
                write_rrd(result, out, clip.video, verdict(clip, result))
            sample()
            t = best_of(sample, 3)
            cases.append({"name": "record", "frames": clip.detections.num_frames, "fast_s": t,
                          "target_s": 1.0, "meets_target": t <= 1.0, "bytes": out.stat().st_size})
        frames = 2000 if quick else 18_000
        result = run(random_clip(frames, seed=frames), Params())
        t = best_of(lambda: write_rrd(result, out), 1 if frames > 2000 else 2)
        case = {"name": "record", "frames": frames, "fast_s": t, "bytes": out.stat().st_size}
        if frames == 18_000:
            case.update(target_s=10.0, meets_target=t <= 10.0)
        cases.append(case)
    return cases


def tune_cases() -> list[dict]:
    """Panel change → new recording sent to a real Rerun web viewer (debounce included)."""
    import statistics
    from pathlib import Path
    from pipeline import Params
    from .session import TuningSession
    from .tune import DEMO_CLIP, SAMPLE_CLIPS
    from .viewer import RerunWebViewer
    clip = SAMPLE_CLIPS / DEMO_CLIP
    if not clip.exists():
        return []
    with RerunWebViewer() as viewer:
        session = TuningSession({DEMO_CLIP: Path(clip)}, viewer.grpc_url)
        try:
            session.request(DEMO_CLIP, Params())
            session.wait_idle(30)
            latencies = []
            for k1 in list(range(2, 12)) * 2:
                session.request(DEMO_CLIP, Params(k1=k1))
                latencies.append(session.wait_idle(30).latency_s)
        finally:
            session.close()
    median = statistics.median(latencies)
    return [{"name": "tune", "frames": 100, "fast_s": median, "max_s": max(latencies),
             "target_s": 0.150, "meets_target": median <= 0.150}]



LONG_FRAMES = 18_000
TUNE_MAX_S = 0.300
OPEN_TARGET_S, REOPEN_TARGET_S = 3.0, 1.0


def long_clip_changes(n: int = 20):
    """``n`` panel changes as a person makes them: one knob at a time, every
    parameter set new (no cache hit is flattered), thresholds and K among them."""
    from pipeline import Params
    params, out = Params(), []
    steps = [("k1", lambda p: p.k1 + 1), ("q1", lambda p: p.q1 + 1),
             ("hand_object_threshold", lambda p: round(p.hand_object_threshold + 0.005, 3)),
             ("q2", lambda p: p.q2 + 1), ("k2", lambda p: p.k2 + 1),
             ("tool_object_threshold", lambda p: round(p.tool_object_threshold + 0.005, 3)),
             ("grammar", lambda p: "collab" if p.grammar == "auto" else "auto")]
    for i in range(n):
        name, step = steps[i % len(steps)]
        params = params.replace(**{name: step(params)})
        out.append(params)
    return out


def full_rerun(grpc_url: str, clip, params, model, name: str) -> None:
    """The path every change took before incremental runs: the whole pipeline,
    and a new recording with everything in it (video, boxes, every layer)."""
    import pipeline
    from .clip import verdict
    from .recording import Content, blueprint, log_result, new_recording
    result = pipeline.run(clip.detections, params, model)
    truth = verdict(clip, result)
    rec = new_recording(name)
    rec.connect_grpc(grpc_url, default_blueprint=blueprint(Content(result, truth)))
    log_result(rec, result, clip.video, truth)
    rec.flush(timeout_sec=30)
    rec.disconnect()


def long_clip_cases(changes: int = 20, memory_changes: int = 0) -> list[dict]:
    """An 18,000-frame clip (``random_clip(18000, persons=2, objects=12)`` saved
    as a detections file) in a ``TuningSession`` with a real Rerun web viewer:
    opening it (first time; again from the clip picker after another clip; in a
    new session, where only the detections cache on disk helps), ``changes``
    panel changes through the incremental path, and the same changes through the
    old full path, in the same run. ``memory_changes`` > 0 adds that many more
    changes and the resident memory of this process and the viewer before/after."""
    import os
    import statistics
    import tempfile
    from pathlib import Path
    import pipeline
    from pipeline.synthetic import random_clip
    from .session import TuningSession
    from .viewer import RerunWebViewer
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        old_cache = os.environ.get("COLLABVIZ_CACHE_DIR")
        os.environ["COLLABVIZ_CACHE_DIR"] = str(Path(tmp) / "cache")  # the first open is a real first open
        try:
            path = Path(tmp) / "long.json"
            path.write_text(json.dumps(random_clip(LONG_FRAMES, persons=2, objects=12, seed=LONG_FRAMES).to_dict()))
            other = Path(tmp) / "short.json"
            other.write_text(json.dumps(random_clip(100, seed=1).to_dict()))
            clips = {"long": path, "short": other}
            with RerunWebViewer() as viewer:
                def open_in(session, name: str) -> float:
                    t = time.perf_counter()
                    session.request(name, pipeline.Params())
                    session.wait_idle(300)
                    return time.perf_counter() - t
                session = TuningSession(clips, viewer.grpc_url)
                first = open_in(session, "long")          # nothing cached: JSON, validation, first run
                open_in(session, "short")
                again = open_in(session, "long")          # the panel's clip picker, back to the long clip
                session.close()
                session = TuningSession(clips, viewer.grpc_url)
                fresh = open_in(session, "long")          # a new session: only the detections cache helps
                cases.append({"name": "open", "frames": LONG_FRAMES, "fast_s": first, "cached_s": again,
                              "new_session_s": fresh, "target_s": OPEN_TARGET_S,
                              "cached_target_s": REOPEN_TARGET_S,
                              "meets_target": first <= OPEN_TARGET_S and again <= REOPEN_TARGET_S})
                try:
                    sequence = long_clip_changes(changes)
                    fast = []
                    for params in sequence:
                        session.request("long", params)
                        fast.append(session.wait_idle(60).latency_s)
                    clip, model = session.clip("long"), session.model
                    full = []
                    for i, params in enumerate(sequence[: max(3, changes // 4)]):
                        t = time.perf_counter()
                        full_rerun(viewer.grpc_url, clip, params, model, f"long full #{i}")
                        full.append(time.perf_counter() - t)
                    median = statistics.median(fast)
                    cases.append({"name": "tune", "frames": LONG_FRAMES, "fast_s": median, "max_s": max(fast),
                                  "full_s": statistics.median(full), "changes": len(fast), "full_changes": len(full),
                                  "target_s": 0.150, "max_target_s": TUNE_MAX_S,
                                  "meets_target": median <= 0.150 and max(fast) <= TUNE_MAX_S})
                    cases += pipeline_stage_cases(session.clip("long").detections, model)
                    if memory_changes:
                        cases.append(memory_case(session, viewer, memory_changes))
                finally:
                    session.close()
        finally:
            if old_cache is None:
                os.environ.pop("COLLABVIZ_CACHE_DIR", None)
            else:
                os.environ["COLLABVIZ_CACHE_DIR"] = old_cache
    return cases


def notebook_cases(changes: int = 20) -> list[dict]:
    """``s.set(...)`` in a notebook session (``collabviz.notebook``, its viewer widget
    shown) on the 18,000-frame clip, beside its yardstick: the same changes as panel
    changes (``TuningSession.request`` to views sent to a real viewer, as ``tune``
    above), in the same run. The notebook adds nothing but its wrapper: target 1.1x.
    With no frontend here the widget queues what it is sent (the kernel's comm send
    is not measured)."""
    import contextlib
    import os
    import statistics
    import sys
    import tempfile
    from pathlib import Path
    from unittest import mock
    import pipeline
    from pipeline.synthetic import random_clip
    from .session import TuningSession
    from .viewer import RerunWebViewer
    try:
        import collabviz.notebook as cv
    except ImportError as exc:
        return [{"name": "notebook", "skipped": str(exc)}]
    with tempfile.TemporaryDirectory() as tmp, mock.patch.dict(os.environ, {"COLLABVIZ_CACHE_DIR": f"{tmp}/cache"}):
        path = Path(tmp) / "long.json"
        path.write_text(json.dumps(random_clip(LONG_FRAMES, persons=2, objects=12, seed=LONG_FRAMES).to_dict()))
        sequence = long_clip_changes(changes)
        with RerunWebViewer() as viewer:
            session = TuningSession({"long": path}, viewer.grpc_url)
            try:
                session.request("long", pipeline.Params())
                session.wait_idle(300)
                panel = []
                for params in sequence:
                    session.request("long", params)
                    panel.append(session.wait_idle(60).latency_s)
            finally:
                session.close()
        with cv.open(path) as s:
            with contextlib.redirect_stdout(sys.stderr):  # rerun-notebook announces its asset server
                s.viewer()
            notebook = []
            for params in sequence:
                t = time.perf_counter()
                s.set(**params.to_dict())
                notebook.append(time.perf_counter() - t)
    median, yardstick = statistics.median(notebook), statistics.median(panel)
    return [{"name": "notebook", "frames": LONG_FRAMES, "fast_s": median, "max_s": max(notebook),
             "changes": len(notebook), "yardstick": "panel change (TuningSession.request to views sent), this run",
             "yardstick_s": yardstick, "vs_yardstick": median / yardstick, "target_vs_yardstick": 1.1,
             "meets_target": median / yardstick <= 1.1}]


def pipeline_stage_cases(det, model) -> list[dict]:
    """``Incremental.run`` after one kind of change, at 18,000 frames: q1/q2 or the
    grammar (target 50 ms) and a threshold (target 100 ms); medians of 5."""
    import statistics
    from pipeline import Params
    from pipeline.incremental import Incremental
    inc = Incremental(det, model)
    inc.run(Params())
    cases = []
    for kind, target, make in (("q", 0.050, lambda i: Params(q1=11 + i, q2=11 + i)),
                               ("grammar", 0.050, lambda i: Params(q1=11 + i, q2=11 + i, grammar="collab")),
                               ("threshold", 0.100, lambda i: Params(q1=11 + i, q2=11 + i,
                                                                     hand_object_threshold=0.021 + 0.001 * i))):
        times = []
        for i in range(5):
            params = make(i)
            t = time.perf_counter()
            inc.run(params)
            times.append(time.perf_counter() - t)
        median = statistics.median(times)
        cases.append({"name": f"incremental {kind}", "frames": det.num_frames, "fast_s": median,
                      "target_s": target, "meets_target": median <= target})
    return cases


def rss_mb(pid: int) -> float:
    from pathlib import Path
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def memory_case(session, viewer, changes: int) -> dict:
    """Resident memory of this process (the panel's) and of the viewer child
    before and after ``changes`` more changes on the long clip."""
    import os
    from pipeline import Params
    before = rss_mb(os.getpid()), rss_mb(viewer.proc.pid)
    for i in range(changes):
        session.request("long", Params(k1=1 + i % 40, q1=1 + i % 37))
        session.wait_idle(60)
    after = rss_mb(os.getpid()), rss_mb(viewer.proc.pid)
    return {"name": "memory", "frames": LONG_FRAMES, "changes": changes,
            "panel_mb_before": before[0], "panel_mb_after": after[0],
            "viewer_mb_before": before[1], "viewer_mb_after": after[1]}


def perception_cases(quick: bool) -> list[dict]:
    """Frames per second per backend on 640×360 frames of the real street video
    in ../shared (skipped when it is absent), and end to end (objects + poses)."""
    import cv2
    from pathlib import Path
    from pipeline.perception.detect import Detector, DetectSettings
    from pipeline.perception.models import OnnxPoseModel, load_object_detector
    from pipeline.perception.tracking import IoUTracker
    shared = Path(__file__).resolve().parent.parent.parent / "shared"
    video, models = shared / "videos" / "street-people.mp4", shared / "models"
    if not video.exists():
        return [{"name": "detect", "skipped": f"{video} is absent"}]
    cap = cv2.VideoCapture(str(video))
    frames = []
    while len(frames) < (20 if quick else 60):
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(cv2.resize(frame, (640, 360), interpolation=cv2.INTER_AREA))
    cap.release()
    backends = {"yolox-nano (onnxruntime)": lambda: load_object_detector(models / "yolox_nano.onnx"),
                "yolo-fastest (opencv dnn)": lambda: load_object_detector(models / "yolo-fastest-1.1.cfg"),
                "movenet multipose (onnxruntime)": lambda: OnnxPoseModel(models / "movenet-multipose.onnx")}
    cases = []
    for name, load in backends.items():
        model = load()
        model(frames[0], 0.3)
        t = best_of(lambda: [model(f, 0.3) for f in frames], 2)
        cases.append({"name": "detect", "backend": name, "frames": len(frames), "fps": len(frames) / t,
                      "fast_s": t / len(frames)})
    detector = Detector(DetectSettings(objects=str(models / "yolox_nano.onnx"),
                                       poses=str(models / "movenet-multipose.onnx")))
    t = best_of(lambda: [detector.frame(f, IoUTracker(), IoUTracker()) for f in frames], 2)
    detector.close()
    fps = len(frames) / t
    slower = max((c for c in cases if c["backend"] in ("yolox-nano (onnxruntime)", "movenet multipose (onnxruntime)")),
                 key=lambda c: c["fast_s"])
    yard = _yardstick(t / len(frames), f"the slower of its models alone ({slower['backend']}; they run "
                      f"concurrently)", slower["fast_s"], DETECT_CONCURRENT_TARGET)
    cases.append({"name": "detect", "backend": "end to end: yolox-nano + movenet + tracking",
                  "frames": len(frames), "fps": fps, "fast_s": t / len(frames), "target_fps": 10.0,
                  **yard, "meets_target": fps >= 10.0 and yard["meets_target"]})
    return cases + hand_cases(frames, models)


#: detect end to end against the slower of its models alone (the models run concurrently):
#: at least 0.9 × its frames per second, so at most 1 / 0.9 of its seconds (issue 22)
DETECT_CONCURRENT_TARGET = round(1 / 0.9, 3)
#: a model's decoding (letterbox, anchors, NMS, the crop) against its ONNX session alone
HAND_MODEL_OVERHEAD_TARGET = 1.25
#: following hands by their landmarks against running the palm detector every frame
HAND_REUSE_TARGET = 0.8


def _yardstick(seconds: float, what: str, yardstick_s: float, target: float) -> dict:
    """Issue 22's comparison fields: this case's seconds against another figure of the same run."""
    ratio = seconds / yardstick_s
    return {"yardstick": what, "yardstick_s": yardstick_s, "vs_yardstick": ratio,
            "target_vs_yardstick": target, "meets_target": ratio <= target}


def hand_cases(frames: list, models) -> list[dict]:
    """The hand models (MediaPipe palm detector, hand landmarks) on the street video's
    640×360 frames, each against its ONNX session alone; detect end to end with every
    model (objects, poses, hands: run concurrently) against the slower of its models
    alone; and the landmark re-use: the palm detector only when a hand is lost against
    every frame, on the street video and on a close-up (a real photo cut to the hands,
    panned 2 px a frame)."""
    import cv2
    from pipeline.perception.hand_tracking import HandFinder
    from pipeline.perception.landmarks import INPUT_SIZE, LandmarkModel, upright_crop
    from pipeline.perception.palms import INPUT_SIZE as PALM_SIZE, PalmDetector, letterbox_square, palm_rect
    palm_path, landmark_path = models / "palm_detection_full.onnx", models / "hand_landmark_full.onnx"
    photo = models.parent / "images" / "COCO_val2014_000000000294.jpg"
    if not (palm_path.exists() and landmark_path.exists() and photo.exists()):
        return [{"name": "detect", "skipped": f"{palm_path}, {landmark_path} or {photo} is absent"}]
    palms, landmarks = PalmDetector(palm_path), LandmarkModel(landmark_path)
    cases = []
    blobs = [letterbox_square(f, PALM_SIZE)[0][None] for f in frames]
    session = lambda model, blob: model.session.run(None, {model.input_name: blob})  # noqa: E731
    alone = best_of(lambda: [session(palms, b) for b in blobs], 2) / len(frames)
    t = best_of(lambda: [palms(f) for f in frames], 2) / len(frames)
    cases.append({"name": "detect", "backend": "mediapipe palm detector (onnxruntime)", "frames": len(frames),
                  "fps": 1 / t, "fast_s": t,
                  **_yardstick(t, "its ONNX session alone (no letterbox, decoding, NMS)", alone,
                               HAND_MODEL_OVERHEAD_TARGET)})
    image = cv2.imread(str(photo))
    found = palms(image)
    rects = [palm_rect(b, k) for b, k in zip(found.boxes, found.keypoints)] * (len(frames) // 2)
    crops = [upright_crop(image, r)[None] for r in rects]
    alone = best_of(lambda: [session(landmarks, c) for c in crops], 2) / len(rects)
    t = best_of(lambda: [landmarks(image, r) for r in rects], 2) / len(rects)
    cases.append({"name": "detect", "backend": f"mediapipe hand landmarks, {INPUT_SIZE}px crop (onnxruntime)",
                  "frames": len(rects), "fps": 1 / t, "fast_s": t,
                  **_yardstick(t, "its ONNX session alone (no rotated crop, projection)", alone,
                               HAND_MODEL_OVERHEAD_TARGET)})
    cases.append(_end_to_end_case(frames, models, palm_path, landmark_path))
    pan = [image[130:380, 235 + 2 * i:430 + 2 * i] for i in range(len(frames))]
    for name, clip in (("street video", frames), ("close-up (COCO 294 cut to the hands, panned)", pan)):
        runs = {}
        for interval in (1, 0):  # every frame; only when a hand is lost (or none is followed)
            last = []
            seconds = best_of(lambda: last.append(_follow(HandFinder(palms, landmarks, palm_interval=interval),
                                                          clip)), 2) / len(clip)
            runs[interval] = (seconds, *last[-1])
        (every_s, _, every_hands), (reuse_s, reuse, reuse_hands) = runs[1], runs[0]
        cases.append({"name": "detect", "backend": f"hand re-use: {name}", "frames": len(clip), "fps": 1 / reuse_s,
                      "fast_s": reuse_s, "palm_frames": reuse.palm_frames, "hands": reuse_hands,
                      "palm_every_frame_fps": 1 / every_s, "palm_every_frame_hands": every_hands,
                      **_yardstick(reuse_s, "the palm detector on every frame", every_s, HAND_REUSE_TARGET)})
    return cases


def _follow(finder, clip) -> tuple:
    """(the finder, hands it found) after following the hands through ``clip``."""
    return finder, sum(len(finder(f)) for f in clip)


def _end_to_end_case(frames, models, palm_path, landmark_path) -> dict:
    """Objects, poses and hands in one ``Detector`` (concurrently) against each model alone."""
    from pipeline.perception.detect import Detector, DetectSettings
    from pipeline.perception.tracking import IoUTracker
    parts = {"yolox-nano": {"objects": str(models / "yolox_nano.onnx")},
             "movenet": {"poses": str(models / "movenet-multipose.onnx")},
             "palm + landmarks": {"hands": str(palm_path), "hand_landmarks": str(landmark_path)}}

    def per_frame(settings: DetectSettings) -> float:
        detector = Detector(settings)
        try:
            def once():
                trackers = IoUTracker(), IoUTracker(), detector.hand_finder()
                for f in frames:
                    detector.frame(f, *trackers)
            return best_of(once, 2) / len(frames)
        finally:
            detector.close()
    alone = {name: per_frame(DetectSettings(**kw)) for name, kw in parts.items()}
    t = per_frame(DetectSettings(**{k: v for kw in parts.values() for k, v in kw.items()}))
    slower = max(alone, key=alone.get)
    return {"name": "detect", "backend": "end to end: yolox-nano + movenet + palm + landmarks",
            "frames": len(frames), "fps": 1 / t, "fast_s": t, "alone_s": alone,
            **_yardstick(t, f"the slower of its models alone ({slower}; they run concurrently)", alone[slower],
                         DETECT_CONCURRENT_TARGET)}


def sweep_cases(quick: bool = False) -> list[dict]:
    """``collabviz sweep``: 30 values of one parameter over the 12 sample clips
    (as the command runs it: one core at this size; and forced over two); the
    panel's bands: every slider of one 100-frame clip (one core). Cold memos
    each time: nothing carried over."""
    from pathlib import Path
    from pipeline import Params
    import os
    from .sweep import ClipEvaluator, axis, clip_bands, load_clips, sweep
    root = sample_clips_dir()
    if root is None:
        return []
    clips = load_clips(root)

    def fresh():
        return [ClipEvaluator(c.name, c.detections, c.truth, c.model) for c in clips]
    values = axis("tool_object_threshold", range_="0:0.145:30")
    repeat = 1 if quick else 3
    t = best_of(lambda: sweep(fresh(), [values]), repeat)             # as the command runs it
    two = best_of(lambda: sweep(fresh(), [values], jobs=2), repeat)   # forced over both cores
    clip = next(c for c in clips if c.name == "l-not-touching-the-bowl")
    bands = best_of(lambda: clip_bands(fresh()[clips.index(clip)], Params()), repeat)
    return [{"name": "sweep", "frames": 100, "clips": len(clips), "values": 30, "fast_s": t,
             "two_cores_s": two, "target_s": 1.0, "meets_target": t <= 1.0,
             "load_average": round(os.getloadavg()[0], 1)},
            {"name": "bands", "frames": clip.frames, "fast_s": bands, "target_s": 1.0,
             "meets_target": bands <= 1.0}]


BATCH_INPUTS, BATCH_FRAMES, BATCH_RATIO_TARGET = 4, 50, 1.6


def batch_cases(engines: tuple[str, ...] = ("local", "ray")) -> list[dict]:
    """``collabviz batch`` frames per second with 1 and 2 workers on the same four
    short inputs (the street video, 50 frames each, detected afresh: each input
    is its own link, so its own cache), with the workers started and warm
    (Ray's start-up and the workers' imports excluded; model loading included).
    1 worker gets every core's thread, 2 workers one each, as the command does."""
    import tempfile
    from pathlib import Path
    from pipeline import Params
    from pipeline.perception.detect import DetectSettings
    from .batch.engines import LocalEngine, Outcome, RayEngine, cores
    from .batch.work import Task, WorkerConfig
    shared = Path(__file__).resolve().parent.parent.parent / "shared"
    video, models = shared / "videos" / "street-people.mp4", shared / "models"
    if not video.exists():
        return [{"name": "batch", "skipped": f"{video} is absent"}]
    warmup = sample_clips_dir() / "quickstart.json"  # the checkout's, or the wheel's
    settings = DetectSettings(objects=str(models / "yolox_nano.onnx"), poses=str(models / "movenet-multipose.onnx"),
                              max_frames=BATCH_FRAMES)
    cases = []
    for engine_name in engines:
        if engine_name == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                cases.append({"name": "batch", "engine": "ray",
                              "skipped": "ray is not installed (pip install 'collabviz[ray]')"})
                continue
        fps = {}
        for workers in (1, 2):
            threads = max(1, cores() // workers)
            config = WorkerConfig(settings, Params(), threads=threads)
            engine = (RayEngine(config, workers, None, threads) if engine_name == "ray"
                      else LocalEngine(config, workers))
            try:
                list(engine.run([Task(i, str(warmup), f"w{i}", None) for i in range(workers)]))
                with tempfile.TemporaryDirectory() as tmp:
                    tasks = []
                    for i in range(BATCH_INPUTS):
                        (Path(tmp) / f"v{i}.mp4").symlink_to(video)
                        tasks.append(Task(i, str(Path(tmp) / f"v{i}.mp4"), f"v{i}", None))
                    t = time.perf_counter()
                    done = [e for e in engine.run(tasks) if isinstance(e, Outcome)]
                    seconds = time.perf_counter() - t
            finally:
                engine.close()
            failed = [o.error for o in done if o.status != "ok"]
            if failed:
                raise RuntimeError(f"batch bench: {failed[0]}")
            fps[workers] = sum(o.frames for o in done) / seconds
        ratio = fps[2] / fps[1]
        import os
        cases.append({"name": "batch", "engine": engine_name, "inputs": BATCH_INPUTS, "cores": cores(),
                      "load_average": round(os.getloadavg()[0], 1),
                      "frames": BATCH_INPUTS * BATCH_FRAMES, "fps_1": fps[1], "fps_2": fps[2], "ratio": ratio,
                      "target_ratio": BATCH_RATIO_TARGET, "meets_target": ratio >= BATCH_RATIO_TARGET})
    return cases


FIT_TRIALS = 200
FIT_SPEEDUP_TARGET = 1.6


def fit_cases() -> list[dict]:
    """``collabviz fit``'s search: 200 trials over the 32 Something-Else videos, on one
    worker (in this process) and on two (the local pool, started and warm), one run."""
    import os
    import tempfile
    from pathlib import Path
    try:
        import optuna  # noqa: F401
    except ImportError:
        return [{"name": "fit", "skipped": "optuna is not installed (pip install 'collabviz[fit]')"}]
    from pipeline import Params
    from .fit import clips_for, load_clips, make_pool, search, space
    from .importers.something_else import import_something_else
    data = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "something-else"
    if not data.exists():
        return [{"name": "fit", "skipped": f"{data} is absent"}]
    seconds = {}
    with tempfile.TemporaryDirectory() as tmp:
        import_something_else(data / "annots_dev.json", data / "phases_dev.csv", Path(tmp) / "se")
        roots = [str(Path(tmp) / "se")]
        chosen = clips_for("contact", load_clips(roots))
        for workers in (1, 2):
            pool = make_pool(roots, "local", workers)
            try:
                pool.map([({}, Params().to_dict(), chosen, "contact")] * workers)     # started, clips loaded
                t = time.perf_counter()
                search(pool, "contact", space(), Params(), chosen, FIT_TRIALS, 0, 0.85, "bench", lambda _: None)
                seconds[workers] = time.perf_counter() - t
            finally:
                pool.close()
    speedup = seconds[1] / seconds[2]
    return [{"name": "fit", "trials": FIT_TRIALS, "clips": len(chosen), "seconds_1": seconds[1],
             "seconds_2": seconds[2], "speedup": speedup, "target_speedup": FIT_SPEEDUP_TARGET,
             "load_average": round(os.getloadavg()[0], 1), "meets_target": speedup >= FIT_SPEEDUP_TARGET}]


IMPORT_FRAMES = 18_000
IMPORT_RATIO_TARGET = 2.0


def import_cases(frames: int = IMPORT_FRAMES) -> list[dict]:
    """``collabviz import openpose`` of an 18,000-frame clip re-expressed as OpenPose
    keypoint files (people shuffled, no person ids) and COCO results (no track ids, a
    detector's top two classes per box), against opening the same clip's v1 file in the
    same run.

    The yardstick is what a user pays to open a v1 file the first time:
    ``pipeline.load_detections`` (Arrow's JSON reader and the bulk checks), not the
    detections cache a second open reads (``load_detections_cached``: milliseconds, which
    would make any import look slow). Its objects stay in their places (``carry=0``): a
    carried object of ``random_clip`` is back in its place in one frame when the carry
    ends, so the importer, which finds identities itself, rightly starts a new track
    there, and the 18,000 frames' ~230 tracks exceed the v1 loader's memory limit; the
    yardstick's 12 tracks would not be the same clip."""
    import json as json_mod
    import tempfile
    from pathlib import Path
    import pipeline
    from pipeline.synthetic import random_clip
    import argparse
    from . import importers
    from .importers.roundtrip import to_openpose_and_coco
    parser = argparse.ArgumentParser(prog="collabviz")
    importers.add_commands(parser.add_subparsers(dest="command"))   # the command's own arguments
    doc = random_clip(frames, persons=2, objects=12, seed=frames, carry=0.0).to_dict()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        v1 = tmp / "v1" / "detections.json"
        v1.parent.mkdir()
        v1.write_text(json_mod.dumps(doc))
        keypoints, results, dataset = to_openpose_and_coco(doc, tmp / "openpose", top=2)
        open_s = best_of(lambda: pipeline.load_detections(v1), 2)
        t = time.perf_counter()
        args = parser.parse_args(["import", "openpose", str(keypoints), "--objects", str(results), "--categories",
                                  str(dataset), "--class-map", "as-is", "--fps", str(doc["clip"]["fps"]),
                                  "--out", str(tmp / "imported"), "--quiet"])
        importers.run_import(importers.BY_NAME["openpose"], args)   # the command without its "wrote" on stdout
        import_s = time.perf_counter() - t
    ratio = import_s / open_s
    return [{"name": "import", "frames": frames, "import_s": import_s, "yardstick": "opening the same clip's v1 "
             "file the first time (pipeline.load_detections, no detections cache)", "yardstick_s": open_s, "vs_yardstick": ratio,
             "target_vs_yardstick": IMPORT_RATIO_TARGET, "meets_target": ratio <= IMPORT_RATIO_TARGET}]


#: how the cases measured against another figure of the same run print (their verdict follows)
SCALING_LINES = {
    "import": lambda c: (f"{'import':<12} {c['frames']:>6} frames  openpose + COCO {c['import_s']:.2f} s, opening "
                         f"the v1 file {c['yardstick_s']:.2f} s: {c['vs_yardstick']:.2f}x  target <= "
                         f"{c['target_vs_yardstick']}x"),
    "fit": lambda c: (f"{'fit':<12} {c['trials']} trials × {c['clips']} clips: 1 worker {c['seconds_1']:.1f} s, "
                      f"2 workers {c['seconds_2']:.1f} s, {c['speedup']:.2f}x  target >= {c['target_speedup']}x "
                      f"(load average {c['load_average']})"),
    "batch": lambda c: (f"{c['name']:<12} {c['engine']:<6} {c['inputs']} inputs × {c['frames'] // c['inputs']} "
                        f"frames: 1 worker {c['fps_1']:5.1f}, 2 workers {c['fps_2']:5.1f} frames/s, ratio "
                        f"{c['ratio']:.2f}x  target >= {c['target_ratio']}x (load average {c['load_average']} "
                        f"on {c['cores']} cores)"),
}


def run_bench(as_json: bool = False, quick: bool = False, batch: bool = False, memory: int = 0,
              fit: bool = False, imports: bool = False) -> int:
    cases = (pipeline_cases(quick) + preset_cases(quick) + action_cases() + recording_cases(quick)
             + sweep_cases(quick)
             + ([] if quick else tune_cases() + long_clip_cases(memory_changes=memory) + notebook_cases())
             + perception_cases(quick) + (batch_cases() if batch else []) + (fit_cases() if fit else []) + (import_cases() if imports else []))
    if as_json:
        print(json.dumps({"cases": cases}))
        return 0
    for c in cases:
        if "skipped" in c:
            print(f"{c['name']:<12} skipped: {c['skipped']}")
            continue
        if c["name"] in SCALING_LINES:
            print(SCALING_LINES[c["name"]](c) + ("  ok" if c["meets_target"] else "  MISSED"))
            continue
        if "fps" in c:
            target = f"  target >= {c['target_fps']:.0f} frames/s" if "target_fps" in c else ""
            if "yardstick" in c:
                target += (f"  {c['vs_yardstick']:.2f}x {c['yardstick']} ({1 / c['yardstick_s']:.1f} frames/s),"
                           f" target <= {c['target_vs_yardstick']}x")
            if "palm_frames" in c:
                target += f"; palm detector on {c['palm_frames']} of {c['frames']} frames"
            ok = ("  ok" if c["meets_target"] else "  MISSED") if "meets_target" in c else ""
            print(f"{c['name']:<12} {c['backend']:<45} {c['fps']:6.1f} frames/s (640x360){target}{ok}")
            continue
        verdict = "" if "meets_target" not in c else ("  ok" if c["meets_target"] else "  MISSED")
        if c["name"] == "memory":
            print(f"{'memory':<12} {c['frames']:>6} frames  {c['changes']} changes: panel "
                  f"{c['panel_mb_before']:.0f} -> {c['panel_mb_after']:.0f} MB, viewer "
                  f"{c['viewer_mb_before']:.0f} -> {c['viewer_mb_after']:.0f} MB")
            continue
        if c["name"] == "open":
            print(f"{'open':<12} {c['frames']:>6} frames  first {c['fast_s']:.2f} s  target {c['target_s']:.0f} s;"
                  f"  reopened {c['cached_s']:.2f} s  target {c['cached_target_s']:.0f} s{verdict}"
                  f"  (new session, detections cache only: {c['new_session_s']:.2f} s)")
            continue
        if "full_s" in c:
            print(f"{c['name']:<12} {c['frames']:>6} frames  median {c['fast_s'] * 1e3:.0f} ms  max "
                  f"{c['max_s'] * 1e3:.0f} ms  (full re-run {c['full_s'] * 1e3:.0f} ms, "
                  f"{c['full_s'] / c['fast_s']:.1f}x)  target {c['target_s'] * 1e3:.0f} ms median, "
                  f"{c['max_target_s'] * 1e3:.0f} ms max{verdict}")
            continue
        ref = (f"  reference {c['reference_s'] * 1e3:9.1f} ms  ratio {c['ratio']:6.1f}x"
               if "reference_s" in c else "")
        if "paper_s" in c:
            ref = f"  (contact; paper {c['paper_s'] * 1e3:.1f} ms, {c['ratio_to_paper']:.2f}x; target <= 2x)"
        size = f"{c['frames']:>6} frames" if "frames" in c else f"{c['labels']:>6} labels"
        fast = f"{c['fast_s'] * 1e3:8.2f} ms" if c["fast_s"] >= 1e-3 else f"{c['fast_s'] * 1e6:8.1f} µs"
        target = ""
        if "target_s" in c:
            t = c["target_s"]
            target = f"  target {t * 1e3:.0f} ms" if t >= 1e-3 else f"  target {t * 1e6:.0f} µs"
        print(f"{c['name']:<12} {size}  fast {fast}{ref}{target}{verdict}")
    return 0
