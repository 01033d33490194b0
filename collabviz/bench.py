"""``collabviz bench``: the speed targets, measured against yardsticks of the same run.

Every case is built by ``bench_case.measured``: its seconds ("on this machine")
beside a yardstick measured in the same run, and a target written as a ratio to
that yardstick (``vs_yardstick`` = seconds / yardstick seconds, met when at most
``target_vs_yardstick``), so a target is met or missed by the code, not by the
machine. Yardsticks: one ``pipeline.run`` from scratch of the same clip (tune,
incremental, sweep, bands, record), the literal reference loops (pipeline),
``json.loads`` of the same file (open), each model alone (detect), one worker on
one inference thread (batch), one worker (fit).

Long-clip cases (``long_clip_cases``): an 18,000-frame clip in a tuning session
with a real viewer: ``open`` (first, from the clip picker, in a new session),
``tune`` (median and max of 20 changes, the old full re-run path in the same
run), the incremental pipeline per kind of change; ``--memory`` adds resident
memory over N changes.

Where the issue sets no ratio, the target is two to three times the ratio measured on a
quiet machine when the case was written (it catches a regression, not a slow
machine); the millisecond targets these replace are in the README's history.
"""

from __future__ import annotations

import json
import os
import statistics
import time

from .bench_case import best_of, checked, interleaved, measured, skipped, timed
from .samples import sample_clips_dir

CASES = (100, 18_000)
#: the vectorised pipeline against the literal reference loops: >= 4x faster on a
#: short clip (overheads dominate), >= 20x on 18,000 frames
PIPELINE_TARGETS = {100: 0.25, 1000: 0.25, 18_000: 0.05}
RUN_YARDSTICK = "one pipeline.run from scratch of the same clip"


def pipeline_run(det, params=None, model=None):
    """The yardstick most cases use: the whole pipeline, no memo, on ``det``."""
    import pipeline
    return lambda: pipeline.run(det, params or pipeline.Params(), model)


def settled(pid: int, timeout_s: float = 3.0) -> None:
    """Return once process ``pid`` (the viewer) has used no CPU for 50 ms: it ingests
    what a change sent after the session's flush, and a yardstick run started at
    once would share the cores with it (a slower yardstick flatters the case)."""
    from pathlib import Path
    stat = Path(f"/proc/{pid}/stat")
    if not stat.exists():
        return

    def ticks() -> int:
        fields = stat.read_text().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])  # utime + stime
    end, before = time.monotonic() + timeout_s, ticks()
    while time.monotonic() < end:
        time.sleep(0.05)
        now = ticks()
        if now == before:
            return
        before = now


def pipeline_cases(quick: bool = False) -> list[dict]:
    from pipeline import ActionModel, Params, reference, run
    from pipeline.synthetic import random_clip
    model = ActionModel.default()
    params = Params()
    cases = []
    for frames in ((100, 1000) if quick else CASES):
        det = random_clip(frames, persons=2, objects=12, seed=frames)
        run(det, params, model)  # warm caches (aligned tables, nltk)
        fast, ref = interleaved(pipeline_run(det, params, model),
                                lambda: run(det, params, model, pairer=reference.pair,
                                            find=reference.find_interactions),
                                2 if frames > 1000 else 3 if quick else 10)
        cases.append(measured("pipeline", fast, "the literal reference loops (pipeline.reference) on the same clip",
                              ref, PIPELINE_TARGETS[frames], frames=frames))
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
    t_contact, t_paper = interleaved(pipeline_run(det, contact, model), pipeline_run(det, paper, model), 3)
    return [measured("preset", t_contact, "pipeline.run of the same clip with preset paper", t_paper, 2.0,
                     preset="contact", frames=frames)]


def action_cases() -> list[dict]:
    """Eq. (1) over full belief vectors of every object the shipped table knows,
    against the same sum written as one direct contraction (``einsum`` over the
    [L, L, A] table): >= 2x faster."""
    import numpy as np
    from pipeline import ActionModel
    model = ActionModel.default()
    aligned = model.aligned(model.objects)
    rng = np.random.default_rng(0)
    first, second = rng.dirichlet(np.ones(len(model.objects)), size=2)
    n = 2000
    fast, direct = interleaved(lambda: [aligned.predict(first, second) for _ in range(n)],
                               lambda: [np.einsum("i,j,ija->a", first, second, aligned.table) for _ in range(n)], 3)
    return [measured("eq1", fast / n, "np.einsum('i,j,ija->a') of the same beliefs and table", direct / n, 0.5,
                     labels=len(model.objects))]


def recording_cases(quick: bool) -> list[dict]:
    """Result → .rrd on disk (headless), imports excluded: the shipped 100-frame
    sample clip (run + record, with its H.264 video; target 30x one run) and a
    synthetic 18,000-frame clip (record only; target 15x one run)."""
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
            t, yard = interleaved(sample, pipeline_run(clip.detections), 3)
            cases.append(measured("record", t, RUN_YARDSTICK, yard, 30.0, frames=clip.detections.num_frames,
                                  what="run + record with video", bytes=out.stat().st_size))
        frames = 2000 if quick else 18_000
        det = random_clip(frames, seed=frames)
        result = run(det, Params())
        t, yard = interleaved(lambda: write_rrd(result, out), pipeline_run(det), 1 if frames > 2000 else 2)
        cases.append(measured("record", t, RUN_YARDSTICK, yard, 15.0, frames=frames, what="record",
                              bytes=out.stat().st_size))
    return cases


def tune_cases() -> list[dict]:
    """Panel change → new recording sent to a real Rerun web viewer (debounce
    included), on the 100-frame demo clip; one pipeline.run of the clip before
    each change, once the viewer is idle, is the yardstick (medians of both);
    target 25x."""
    from pathlib import Path
    from pipeline import Params
    from .session import TuningSession
    from .tune import DEMO_CLIP, SAMPLE_CLIPS
    from .viewer import RerunWebViewer
    clip = SAMPLE_CLIPS / DEMO_CLIP
    if not clip.exists():
        return [skipped("tune", f"{clip} is absent")]
    with RerunWebViewer.for_clip(100) as viewer:
        session = TuningSession({DEMO_CLIP: Path(clip)}, viewer.grpc_url, recording_budget=viewer.recording_budget)
        try:
            session.request(DEMO_CLIP, Params())
            session.wait_idle(30)
            yardstick = pipeline_run(session.clip(DEMO_CLIP).detections, None, session.model)
            latencies, runs = [], []
            for k1 in list(range(2, 12)) * 2:
                settled(viewer.proc.pid)
                runs.append(timed(yardstick))
                session.request(DEMO_CLIP, Params(k1=k1))
                latencies.append(session.wait_idle(30).latency_s)
        finally:
            session.close()
    return [measured("tune", statistics.median(latencies), RUN_YARDSTICK + " (medians)", statistics.median(runs),
                     25.0, frames=100, stat="median", max_s=max(latencies))]


LONG_FRAMES = 18_000
#: the issue's targets: a change's median <= 0.35x one pipeline.run of the clip, its max <= 0.7x
TUNE_MEDIAN_TARGET, TUNE_MAX_TARGET = 0.35, 0.7
#: first open <= 1.5x json.loads of the file; reopened (the clip picker) <= 0.1x; a new
#: session (only the detections cache on disk helps) <= 0.5x: the arrays, one run, the send
OPEN_TARGET, REOPEN_TARGET, NEW_SESSION_TARGET = 1.5, 0.1, 0.5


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
    from .layout import blueprint
    from .recording import log_result, new_recording
    from .views.base import Content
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
    new session, where only the detections cache on disk helps), each against
    ``json.loads`` of the file (the median of three, one before each open);
    ``changes`` panel changes through the incremental path, each after one
    ``pipeline.run`` of the clip once the viewer is idle (the yardstick; medians
    of both), and the old full path in the
    same run. ``memory_changes`` > 0 adds that many more changes and the
    resident memory of this process and the viewer before/after."""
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
            loads = []

            def json_loads():
                loads.append(timed(lambda: json.loads(path.read_bytes())))
            with RerunWebViewer.for_clip(LONG_FRAMES) as viewer:   # sized as app.start sizes it
                def open_in(session, name: str) -> float:
                    t = time.perf_counter()
                    session.request(name, pipeline.Params())
                    session.wait_idle(300)
                    return time.perf_counter() - t
                session = TuningSession(clips, viewer.grpc_url, recording_budget=viewer.recording_budget)
                json_loads()
                first = open_in(session, "long")          # nothing cached: JSON, validation, first run
                open_in(session, "short")
                json_loads()
                again = open_in(session, "long")          # the panel's clip picker, back to the long clip
                session.close()
                session = TuningSession(clips, viewer.grpc_url, recording_budget=viewer.recording_budget)
                json_loads()
                fresh = open_in(session, "long")          # a new session: only the detections cache helps
                # each open is one sample, so its yardstick is a typical sample too: the median
                loads_s, what = statistics.median(loads), "json.loads of the same file (median of 3, between the opens)"
                size = {"frames": LONG_FRAMES, "bytes": path.stat().st_size}
                cases += [measured("open", first, what, loads_s, OPEN_TARGET, **size, stat="first"),
                          measured("open", again, what, loads_s, REOPEN_TARGET, **size, stat="reopened"),
                          measured("open", fresh, what, loads_s, NEW_SESSION_TARGET, **size, stat="new session")]
                try:
                    clip, model = session.clip("long"), session.model
                    yardstick = pipeline_run(clip.detections, None, model)
                    fast, runs = [], []
                    for params in long_clip_changes(changes):
                        settled(viewer.proc.pid)
                        runs.append(timed(yardstick))
                        session.request("long", params)
                        fast.append(session.wait_idle(60).latency_s)
                    full = [timed(lambda: full_rerun(viewer.grpc_url, clip, params, model, f"long full #{i}"))
                            for i, params in enumerate(long_clip_changes(changes)[: max(3, changes // 4)])]
                    run_s = statistics.median(runs)
                    also = dict(frames=LONG_FRAMES, changes=len(fast), full_s=statistics.median(full),
                                full_changes=len(full))
                    cases += [measured("tune", statistics.median(fast), RUN_YARDSTICK + " (medians)", run_s,
                                       TUNE_MEDIAN_TARGET, stat="median", **also),
                              measured("tune", max(fast), RUN_YARDSTICK + " (median)", run_s,
                                       TUNE_MAX_TARGET, stat="max", **also)]
                    cases += pipeline_stage_cases(clip.detections, model)
                    if memory_changes:
                        cases += memory_cases(session, viewer, memory_changes, LONG_FRAMES)
                finally:
                    session.close()
        finally:
            if old_cache is None:
                os.environ.pop("COLLABVIZ_CACHE_DIR", None)
            else:
                os.environ["COLLABVIZ_CACHE_DIR"] = old_cache
    return cases


#: a notebook's ``s.set`` costs what a panel change costs (its wrapper adds nothing)
NOTEBOOK_TARGET = 1.1


def notebook_cases(changes: int = 20) -> list[dict]:
    """``s.set(...)`` in a notebook session (``collabviz.notebook``, its viewer widget
    shown) on the 18,000-frame clip, beside its yardstick: the same changes as panel
    changes (``TuningSession.request`` to a real viewer, as ``tune`` above), in the same
    run, each timed as ``s.set`` is: from the call until the session is idle (the views
    that follow a run's shown ones included; ``panel_shown_s`` is ``tune``'s end point,
    which came out the same). The notebook adds nothing but its wrapper: target 1.1x.
    What it pays on top is most likely the widget's transport (not profiled): rerun-notebook hands each flushed
    batch of bytes to a Python hook (``_flush_hook``) on the session's GIL, where the
    panel's gRPC sink stays in Rust. With no frontend here the widget queues what it is
    sent (the kernel's comm send is not measured)."""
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
        return [skipped("notebook", str(exc))]
    with tempfile.TemporaryDirectory() as tmp, mock.patch.dict(os.environ, {"COLLABVIZ_CACHE_DIR": f"{tmp}/cache"}):
        path = Path(tmp) / "long.json"
        path.write_text(json.dumps(random_clip(LONG_FRAMES, persons=2, objects=12, seed=LONG_FRAMES).to_dict()))
        sequence = long_clip_changes(changes)
        with RerunWebViewer.for_clip(LONG_FRAMES) as viewer:
            session = TuningSession({"long": path}, viewer.grpc_url, recording_budget=viewer.recording_budget)
            try:
                session.request("long", pipeline.Params())
                session.wait_idle(300)
                panel, shown = [], []
                for params in sequence:   # timed as s.set is: the call, until the session is idle
                    t = time.perf_counter()
                    session.request("long", params)
                    shown.append(session.wait_idle(60).latency_s)
                    panel.append(time.perf_counter() - t)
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
    return [measured("notebook", median, "a panel change's median (TuningSession.request until the session "
                     "is idle, as s.set returns), this run", yardstick, NOTEBOOK_TARGET, frames=LONG_FRAMES,
                     max_s=max(notebook), changes=len(notebook), panel_shown_s=statistics.median(shown))]


HOUR_FRAMES = 108_000
#: the issue's hour targets, against the same case at 18,000 frames in the same run
HOUR_TUNE_TARGET, HOUR_OPEN_TARGET, HOUR_MEMORY_TARGET = 2.0, 6.5, 6.0
HOUR_CHANGES = 8


def clip_in_session(frames: int, changes: int) -> dict:
    """One synthetic clip of ``frames`` frames (generated like the 18k bench clip) in a
    new ``TuningSession`` with a real viewer, in this process: its first open (no
    detections cache), the median of ``changes`` panel changes (each once the viewer
    is idle), and this process's resident memory after them (MB)."""
    import tempfile
    from pathlib import Path
    import pipeline
    from pipeline.synthetic import random_clip
    from .session import TuningSession
    from .viewer import RerunWebViewer
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["COLLABVIZ_CACHE_DIR"] = str(Path(tmp) / "cache")
        path = Path(tmp) / "clip.json"
        path.write_text(json.dumps(random_clip(frames, persons=2, objects=12, seed=frames).to_dict()))
        with RerunWebViewer.for_clip(frames) as viewer:
            session = TuningSession({"clip": path}, viewer.grpc_url, recording_budget=viewer.recording_budget)
            try:
                t = time.perf_counter()
                session.request("clip", pipeline.Params())
                session.wait_idle(600)
                opened = time.perf_counter() - t
                latencies = []
                for params in long_clip_changes(changes):
                    settled(viewer.proc.pid)
                    session.request("clip", params)
                    latencies.append(session.wait_idle(300).latency_s)
            finally:
                session.close()
            return {"open_s": opened, "change_s": statistics.median(latencies), "max_change_s": max(latencies),
                    "panel_mb": rss_mb(os.getpid()), "viewer_mb": rss_mb(viewer.proc.pid)}


def hour_cases(changes: int = HOUR_CHANGES) -> list[dict]:
    """An hour at 30 fps (108,000 frames) against the 18,000-frame clip, each in a
    fresh process (so neither's memory is the other's): the median panel change
    (target <= 2x the 18k change), the first open (<= 6.5x) and the panel's resident
    memory after the changes (<= 6x). ``collabviz bench --hour``; not in the suite."""
    import multiprocessing
    with multiprocessing.get_context("spawn").Pool(1, maxtasksperchild=1) as pool:
        short = pool.apply(clip_in_session, (LONG_FRAMES, changes))
        hour = pool.apply(clip_in_session, (HOUR_FRAMES, changes))
    what = f"the same case on the {LONG_FRAMES:,}-frame clip"
    also = dict(frames=HOUR_FRAMES, changes=changes, short=short, hour=hour)
    return [measured("tune", hour["change_s"], what, short["change_s"], HOUR_TUNE_TARGET, stat="median", **also),
            measured("open", hour["open_s"], what, short["open_s"], HOUR_OPEN_TARGET, stat="first", **also),
            measured("memory", hour["panel_mb"], what, short["panel_mb"], HOUR_MEMORY_TARGET, process="panel",
                     unit="MB", **also)]


def pipeline_stage_cases(det, model) -> list[dict]:
    """``Incremental.run`` after one kind of change, at 18,000 frames: q1/q2 or the
    grammar (target 0.35x one pipeline.run of the clip) and a threshold (0.7x, as a
    panel change's max); medians of 5, each after one pipeline.run (their median
    is the yardstick)."""
    from pipeline import Params
    from pipeline.incremental import Incremental
    inc = Incremental(det, model)
    inc.run(Params())
    yardstick = pipeline_run(det, None, model)
    cases = []
    for kind, target, make in (("q", 0.35, lambda i: Params(q1=11 + i, q2=11 + i)),
                               ("grammar", 0.35, lambda i: Params(q1=11 + i, q2=11 + i, grammar="collab")),
                               ("threshold", 0.7, lambda i: Params(q1=11 + i, q2=11 + i,
                                                                   hand_object_threshold=0.021 + 0.001 * i))):
        times, runs = [], []
        for i in range(5):
            runs.append(timed(yardstick))
            params = make(i)
            times.append(timed(lambda: inc.run(params)))
        cases.append(measured(f"incremental {kind}", statistics.median(times), RUN_YARDSTICK + " (medians)",
                              statistics.median(runs), target, frames=det.num_frames))
    return cases


def rss_mb(pid: int) -> float:
    from pathlib import Path
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


#: resident memory after N more changes <= 1.3x before them (the issue's "memory flat")
MEMORY_TARGET = 1.3


#: the changes after which the memory case reads its yardstick (the issue's "after 100")
MEMORY_FIRST = 100


def memory_cases(session, viewer, changes: int, frames: int = 18_000) -> list[dict]:
    """Resident memory of this process (the panel's) and of the viewer child after
    ``MEMORY_FIRST`` changes on the long clip (the yardstick) and after ``changes``
    (the issue's 100 and 1,000: fields ``panel_mb_100``, ``panel_mb_1000``, …). The
    one bench case whose figures are not seconds: ``seconds`` and ``yardstick_s``
    hold MB (``unit``), the rule is the same."""
    from pipeline import Params
    first = min(MEMORY_FIRST, changes)
    seen = {}
    for i in range(changes):
        session.request("long", Params(k1=1 + i % 40, q1=1 + i % 37))
        session.wait_idle(60)
        if i + 1 in (first, changes):
            seen[i + 1] = rss_mb(os.getpid()), rss_mb(viewer.proc.pid)
    fields = {f"{who}_mb_{n}": seen[n][k] for n in (first, changes) for k, who in enumerate(("panel", "viewer"))}
    return [measured("memory", seen[changes][k], f"the {who}'s resident memory after {first} changes",
                     seen[first][k], MEMORY_TARGET, process=who, unit="MB", frames=frames, changes=changes,
                     viewer_memory_limit=viewer.memory_limit, **fields)
            for k, who in enumerate(("panel", "viewer"))]


#: end to end >= 0.9x the frames/s of the slower of its two models alone, written as
#: seconds per frame: <= 1 / 0.9 of the slower model's
DETECT_TARGET = 1 / 0.9


def perception_cases(quick: bool) -> list[dict]:
    """Detection on 640×360 frames of the real street video in ../shared
    (skipped when it is absent): end to end (objects + poses + tracking) against
    the slower of its two models alone (``end_to_end_case``); ``detect`` on the
    video file against the same frames decoded beforehand (``decode_overlap_case``);
    Yolo-Fastest alone is reported beside; then the hand models (``hand_cases``)."""
    import cv2
    from pathlib import Path
    from pipeline.perception.models import load_object_detector
    shared = Path(__file__).resolve().parent.parent.parent / "shared"
    video, models = shared / "videos" / "street-people.mp4", shared / "models"
    if not video.exists():
        return [skipped("detect", f"{video} is absent")]
    count = 20 if quick else 60
    native = decoded_frames(video, count)
    frames = [cv2.resize(f, (640, 360), interpolation=cv2.INTER_AREA) for f in native]
    fastest = load_object_detector(models / "yolo-fastest-1.1.cfg")
    fastest(frames[0], 0.3)
    fastest_s = best_of(lambda: [fastest(f, 0.3) for f in frames], 2) / len(frames)
    parts = {"yolox-nano": {"objects": str(models / "yolox_nano.onnx")},
             "movenet multipose": {"poses": str(models / "movenet-multipose.onnx")}}
    case = end_to_end_case(frames, parts, "end to end: yolox-nano + movenet + tracking", beside=not quick)
    case["yolo_fastest_alone_fps"] = 1 / fastest_s
    cases = [case]
    if not quick:
        cases.append(decode_overlap_case(video, native, parts))
    return cases + hand_cases(frames, models, quick)


def decoded_frames(video, count: int) -> list:
    """The first ``count`` frames of ``video`` as OpenCV decodes them (BGR, its own size)."""
    import cv2
    cap = cv2.VideoCapture(str(video))
    frames = []
    while len(frames) < count:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    return frames


def end_to_end_case(frames: list, parts: dict[str, dict], backend: str, beside: bool = True) -> dict:
    """A ``Detector`` of every part (their models run concurrently, tracking included)
    against the slower part alone in a ``Detector`` of its own, per frame.

    Like for like: in the end to end run each ONNX session gets its share of the
    cores (``models.share_threads``: 1 intra-op thread each of 2 models on 2 cores),
    so the yardstick runs each part alone on that same share. Met, the models
    overlap: a frame costs the slower model, not the sum. Reported beside: each part
    alone on every core (``alone_all_cores_s``, onnxruntime's default: what the
    models cost one at a time), the parts one after the other on their share
    (``one_after_another_s``: no overlap), the models alone without the tracking and
    the entries (``models_only_s``; these two not with ``beside`` false: the quick
    bench), and the processor time of a frame (``cpu_s``, the
    process's user + system seconds; ``alone_cpu_s``): the work does not depend on the
    load the way the seconds do, so ``cpu_s`` against the sum of ``alone_cpu_s`` says
    what running concurrently costs, and ``cores_used`` (processor over wall seconds)
    how many of the cores the run got. Interleaved rounds; best of each.

    Why not the slower part alone on every core: spread over every core, a frame takes
    at least its work (the sum of ``alone_cpu_s``) over the core count, and the slower
    part alone at best its own processor time over the same count; their quotient,
    ``floor_vs_slower_all_cores``, is the least ``vs_slower_all_cores`` any schedule of
    the models could reach, and it does not depend on the load (processor time only).
    Above 1.11, no code meets 0.9x that yardstick on this machine."""
    from pipeline.perception.detect import Detector, DetectSettings
    from pipeline.perception.models import share_threads
    from pipeline.perception.tracking import IoUTracker
    every = DetectSettings(**{k: v for kw in parts.values() for k, v in kw.items()})
    together = Detector(every)
    with share_threads(len(parts)):  # each part alone on the threads it has in the end to end run
        alone = {name: Detector(DetectSettings(**kw)) for name, kw in parts.items()}
    all_cores = {name: Detector(DetectSettings(**kw)) for name, kw in parts.items()} if beside else {}
    detectors = [together, *alone.values(), *all_cores.values()]

    def per_frame(detector):
        def once():
            trackers = IoUTracker(), IoUTracker(), detector.hand_finder()
            for f in frames:
                detector.frame(f, *trackers)
        return once

    def models_only():
        finder = together.hand_finder()
        for f in frames:
            together.run_models(f, finder)
    try:
        runs = {"end to end": per_frame(together), **({"models only": models_only} if beside else {}),
                **{f"{name} alone": per_frame(d) for name, d in alone.items()},
                **{f"{name} all cores": per_frame(d) for name, d in all_cores.items()}}
        for run in runs.values():  # warm: first runs allocate
            run()
        seconds, cpu = {name: [] for name in runs}, {name: [] for name in runs}
        for _ in range(2):
            for name, run in runs.items():
                start = time.process_time()
                seconds[name].append(timed(run) / len(frames))
                cpu[name].append((time.process_time() - start) / len(frames))
        best = {name: min(s) for name, s in seconds.items()}
        cpu_s = {name: min(s) for name, s in cpu.items()}
        fastest = seconds["end to end"].index(best["end to end"])
        cores_used = cpu["end to end"][fastest] / best["end to end"]  # of the round the case reports
    finally:
        for d in detectors:
            d.close()
    alone_s = {name: best[f"{name} alone"] for name in parts}
    slower = max(alone_s, key=alone_s.get)
    share = together.intra_op_threads
    assert all(d.intra_op_threads == share for d in alone.values())
    alone_cpu_s = {name: cpu_s[f"{name} alone"] for name in parts}
    fields = {}
    if beside:
        slower_all_cores = best[f"{slower} all cores"]
        fields = {"alone_all_cores_s": {name: best[f"{name} all cores"] for name in parts},
                  "models_only_s": best["models only"],
                  "vs_slower_all_cores": best["end to end"] / slower_all_cores,
                  "floor_vs_slower_all_cores": sum(alone_cpu_s.values()) / cpu_s[f"{slower} all cores"]}
    return measured("detect", best["end to end"],
                    f"{slower} alone on {share} intra-op thread{'s' * (share != 1)}, its share of the cores in the "
                    f"end to end run (seconds per frame; the slower of its models: they run concurrently)",
                    alone_s[slower], DETECT_TARGET, backend=backend, frames=len(frames), unit="s/frame",
                    fps=1 / best["end to end"], threads_end_to_end=share, threads_alone=alone[slower].intra_op_threads,
                    threads_all_cores=os.cpu_count(), alone_s=alone_s, one_after_another_s=sum(alone_s.values()),
                    cpu_s=cpu_s["end to end"], alone_cpu_s=alone_cpu_s, cores_used=cores_used, **fields)


#: ``detect`` on the video file (decode, frames, tracking, the document) <= 1.1x the same
#: frames decoded beforehand: the decoder runs ahead in its own thread (``read_ahead``)
DECODE_OVERLAP_TARGET = 1.1


def decode_overlap_case(video, native: list, parts: dict[str, dict]) -> dict:
    """``pipeline.perception.detect.detect`` on the street video (1280×720, decoded as it
    goes, the document built) against the same ``Detector`` on the same frames decoded
    beforehand; decoding alone is reported beside (``decode_s``)."""
    from pipeline.perception.detect import Detector, DetectSettings, detect, open_source
    from pipeline.perception.tracking import IoUTracker
    settings = DetectSettings(**{k: v for kw in parts.values() for k, v in kw.items()}, max_frames=len(native))
    detector = Detector(settings)
    source = open_source(video)
    try:
        def decoded():
            trackers = IoUTracker(), IoUTracker(), None
            for f in native:
                detector.frame(f, *trackers)
        t, y = interleaved(lambda: detect(source, settings, detector=detector), decoded, 2)
    finally:
        detector.close()
    decode_s = best_of(lambda: decoded_frames(video, len(native)), 2) / len(native)
    return measured("detect", t / len(native), "the same detector on the same frames decoded beforehand "
                    "(seconds per frame)", y / len(native), DECODE_OVERLAP_TARGET,
                    backend="detect on the video file: decode (read ahead) + yolox-nano + movenet + tracking",
                    frames=len(native), unit="s/frame", fps=len(native) / t, decode_s=decode_s,
                    size=f"{native[0].shape[1]}x{native[0].shape[0]}")


#: the 30-value sweep over the 12 sample clips <= 15x one pipeline.run of each clip;
#: one clip's bands <= 50x one pipeline.run of it (the issue's target)
SWEEP_TARGET, BANDS_TARGET = 15.0, 50.0


#: a model's decoding (letterbox, anchors, NMS, the crop) against its ONNX session alone
HAND_MODEL_OVERHEAD_TARGET = 1.25
#: following hands by their landmarks against running the palm detector every frame
HAND_REUSE_TARGET = 0.8


def hand_cases(frames: list, models, quick: bool = False) -> list[dict]:
    """The hand models (MediaPipe palm detector, hand landmarks) on the street video's
    640×360 frames, each against its ONNX session alone; detect end to end with every
    model (objects, poses, hands: run concurrently) against the slower of its models
    alone (``end_to_end_case``); and the landmark re-use: the palm detector only when a
    hand is lost against every frame, on the street video and on a close-up (a real
    photo cut to the hands, panned 2 px a frame). Where the palm detector finds no hand
    at all (the street video: hands a few pixels wide), nothing is followed and both
    runs are the palm detector on every frame, so re-use is not what they measure: that
    case is reported as skipped, with its figures. ``quick``: the two models alone only."""
    import cv2
    from pipeline.perception.hand_tracking import HandFinder
    from pipeline.perception.landmarks import INPUT_SIZE, LandmarkModel, upright_crop
    from pipeline.perception.palms import INPUT_SIZE as PALM_SIZE, PalmDetector, letterbox_square, palm_rect
    palm_path, landmark_path = models / "palm_detection_full.onnx", models / "hand_landmark_full.onnx"
    photo = models.parent / "images" / "COCO_val2014_000000000294.jpg"
    if not (palm_path.exists() and landmark_path.exists() and photo.exists()):
        return [skipped("detect", f"{palm_path}, {landmark_path} or {photo} is absent")]
    palms, landmarks = PalmDetector(palm_path), LandmarkModel(landmark_path)
    cases = []
    blobs = [letterbox_square(f, PALM_SIZE)[0][None] for f in frames]
    session = lambda model, blob: model.session.run(None, {model.input_name: blob})  # noqa: E731
    alone = best_of(lambda: [session(palms, b) for b in blobs], 2) / len(frames)
    t = best_of(lambda: [palms(f) for f in frames], 2) / len(frames)
    cases.append(measured("detect", t, "its ONNX session alone (no letterbox, decoding, NMS)", alone,
                          HAND_MODEL_OVERHEAD_TARGET, backend="mediapipe palm detector (onnxruntime)",
                          frames=len(frames), unit="s/frame", fps=1 / t))
    image = cv2.imread(str(photo))
    found = palms(image)
    rects = [palm_rect(b, k) for b, k in zip(found.boxes, found.keypoints)] * (len(frames) // 2)
    crops = [upright_crop(image, r)[None] for r in rects]
    alone = best_of(lambda: [session(landmarks, c) for c in crops], 2) / len(rects)
    t = best_of(lambda: [landmarks(image, r) for r in rects], 2) / len(rects)
    cases.append(measured("detect", t, "its ONNX session alone (no rotated crop, projection)", alone,
                          HAND_MODEL_OVERHEAD_TARGET,
                          backend=f"mediapipe hand landmarks, {INPUT_SIZE}px crop (onnxruntime)",
                          frames=len(rects), unit="s/crop", fps=1 / t))
    if quick:   # each model against its session; the end to end and the re-use take a minute
        return cases
    cases.append(end_to_end_case(frames, {"yolox-nano": {"objects": str(models / "yolox_nano.onnx")},
                                          "movenet multipose": {"poses": str(models / "movenet-multipose.onnx")},
                                          "palm + landmarks": {"hands": str(palm_path),
                                                               "hand_landmarks": str(landmark_path)}},
                                 "end to end: yolox-nano + movenet + palm + landmarks"))
    pan = [image[130:380, 235 + 2 * i:430 + 2 * i] for i in range(len(frames))]
    for name, clip in (("street video", frames), ("close-up (COCO 294 cut to the hands, panned)", pan)):
        runs = {}
        for interval in (1, 0):  # every frame; only when a hand is lost (or none is followed)
            last = []
            seconds = best_of(lambda: last.append(_follow(HandFinder(palms, landmarks, palm_interval=interval),
                                                          clip)), 2) / len(clip)
            runs[interval] = (seconds, *last[-1])
        (every_s, _, every_hands), (reuse_s, reuse, reuse_hands) = runs[1], runs[0]
        if every_hands == 0:  # nothing found, nothing followed: both runs are the palm detector on every frame
            cases.append(skipped("detect", "no hand to follow: the palm detector finds none on any frame (the "
                                 "hands are a few pixels of a 192-pixel input), so landmark re-use cannot start; "
                                 "re-use is measured where there are hands (the close-up)",
                                 backend=f"hand re-use: {name}", frames=len(clip), palm_frames=reuse.palm_frames,
                                 hands=reuse_hands, palm_every_frame_fps=1 / every_s,
                                 palm_every_frame_hands=every_hands, reuse_fps=1 / reuse_s))
            continue
        cases.append(measured("detect", reuse_s, "the palm detector on every frame", every_s, HAND_REUSE_TARGET,
                              backend=f"hand re-use: {name}", frames=len(clip), unit="s/frame", fps=1 / reuse_s,
                              palm_frames=reuse.palm_frames, hands=reuse_hands,
                              palm_every_frame_fps=1 / every_s, palm_every_frame_hands=every_hands))
    return cases


def _follow(finder, clip) -> tuple:
    """(the finder, hands it found) after following the hands through ``clip``."""
    return finder, sum(len(finder(f)) for f in clip)


def sweep_cases(quick: bool = False) -> list[dict]:
    """``collabviz sweep``: 30 values of one parameter over the 12 sample clips
    (as the command runs it: one core at this size; and forced over two) against
    one pipeline.run of each clip; the panel's bands: every slider of one
    100-frame clip (one core) against one pipeline.run of it. Cold memos each
    time: nothing carried over; interleaved with the yardsticks."""
    from pipeline import Params
    from .sweep import ClipEvaluator, axis, clip_bands, load_clips, sweep
    root = sample_clips_dir()
    if root is None:
        return [skipped("sweep", "the sample clips are absent")]
    clips = load_clips(root)

    def fresh():
        return [ClipEvaluator(c.name, c.detections, c.truth, c.model) for c in clips]

    def every_clip():
        for c in clips:
            pipeline_run(c.detections, None, c.model)()
    values = axis("tool_object_threshold", range_="0:0.145:30")
    repeat = 1 if quick else 3
    t, yard = interleaved(lambda: sweep(fresh(), [values]), every_clip, repeat)   # as the command runs it
    two = best_of(lambda: sweep(fresh(), [values], jobs=2), repeat)              # forced over both cores
    clip = next(c for c in clips if c.name == "l-not-touching-the-bowl")
    bands, run_s = interleaved(lambda: clip_bands(fresh()[clips.index(clip)], Params()),
                               pipeline_run(clip.detections, None, clip.model), repeat)
    return [measured("sweep", t, "one pipeline.run from scratch of each of the same clips", yard, SWEEP_TARGET,
                     frames=100, clips=len(clips), values=30, two_cores_s=two,
                     load_average=round(os.getloadavg()[0], 1)),
            measured("bands", bands, RUN_YARDSTICK, run_s, BANDS_TARGET, frames=clip.frames)]


BATCH_INPUTS, BATCH_FRAMES = 4, 50
#: the issue's target: the default configuration's frames/s >= 0.85 x 2 x one worker on
#: one thread's, on 2 cores. "2" is what two cores give; on a loaded machine they give
#: less, so the bench reads it from two plain Python processes measured in the same
#: rounds (at most 2): seconds per frame <= 1 / (0.85 x that) of the yardstick's
BATCH_EFFICIENCY = 0.85


def batch_target(machine_speedup: float, workers: int) -> float:
    """The largest seconds-per-frame ratio that meets the batch target, given what
    ``workers`` plain processes gave over one in the same run."""
    return 1 / (BATCH_EFFICIENCY * min(float(workers), machine_speedup))


def two_process_speedup(seconds: float = 1.0) -> float:
    """What the machine gives right now: a pure-Python loop in one process, then
    the same loop in two processes at once; the work done per second, two over one."""
    import subprocess
    import sys
    loop = "import sys\nn = int(sys.argv[1])\nwhile n: n -= 1"
    n = 2_000_000
    one = timed(lambda: subprocess.run([sys.executable, "-c", loop, str(n)], check=True))
    n = max(n, int(n * seconds / one))  # about ``seconds`` a process
    one = timed(lambda: subprocess.run([sys.executable, "-c", loop, str(n)], check=True))

    def two():
        procs = [subprocess.Popen([sys.executable, "-c", loop, str(n)]) for _ in range(2)]
        for p in procs:
            p.wait()
    return 2 * one / timed(two)


def batch_cases(engines: tuple[str, ...] = ("local", "ray")) -> list[dict]:
    """``collabviz batch`` frames per second in the configuration the command picks
    by default (``batch.command.default_layout``) against one worker on one
    inference thread (the yardstick), on the same four short inputs (the street
    video, 50 frames each, detected afresh: each input is its own link, so its own
    cache), interleaved in two rounds (best of each), with the workers
    started and warm (Ray's start-up and the workers' imports excluded; model
    loading included), and one worker on every core's threads (the other default
    one could pick). Each round starts with two plain Python processes' speedup
    over one (what the machine gives now); the target's "2 x" is their median
    (``batch_target``), 2 on a quiet machine."""
    import tempfile
    from pathlib import Path
    from pipeline import Params
    from pipeline.perception.detect import DetectSettings
    from .batch.command import default_layout
    from .batch.engines import LocalEngine, Outcome, RayEngine, cores
    from .batch.work import Task, WorkerConfig
    shared = Path(__file__).resolve().parent.parent.parent / "shared"
    video, models = shared / "videos" / "street-people.mp4", shared / "models"
    if not video.exists():
        return [skipped("batch", f"{video} is absent")]
    warmup = sample_clips_dir() / "quickstart.json"  # the checkout's, or the wheel's
    settings = DetectSettings(objects=str(models / "yolox_nano.onnx"), poses=str(models / "movenet-multipose.onnx"),
                              max_frames=BATCH_FRAMES)
    cases = []
    for engine_name in engines:
        if engine_name == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                cases.append(skipped("batch", "ray is not installed (pip install 'collabviz[ray]')", engine="ray"))
                continue
        default = default_layout(engine_name, None, None, cores(), BATCH_INPUTS)

        def seconds_per_frame(workers: int | None, threads: int) -> tuple[float, int]:
            config = WorkerConfig(settings, Params(), threads=threads)
            engine = (RayEngine(config, workers, None, threads, most=BATCH_INPUTS) if engine_name == "ray"
                      else LocalEngine(config, workers))
            try:
                list(engine.run([Task(i, str(warmup), f"w{i}", None) for i in range(engine.workers)]))
                with tempfile.TemporaryDirectory() as tmp:
                    tasks = []
                    for i in range(BATCH_INPUTS):
                        (Path(tmp) / f"v{i}.mp4").symlink_to(video)
                        tasks.append(Task(i, str(Path(tmp) / f"v{i}.mp4"), f"v{i}", None))
                    t = time.perf_counter()
                    done = [e for e in engine.run(tasks) if isinstance(e, Outcome)]
                    seconds = time.perf_counter() - t
                started = engine.workers
            finally:
                engine.close()
            failed = [o.error for o in done if o.status != "ok"]
            if failed:
                raise RuntimeError(f"batch bench: {failed[0]}")
            return seconds / sum(o.frames for o in done), started
        machine, yard, picked, threaded = [], [], [], []
        for _ in range(2):  # rounds: what the machine gives, the yardstick, the default, 1 x all cores
            machine.append(two_process_speedup())
            yard.append(seconds_per_frame(1, 1)[0])
            s, workers = seconds_per_frame(*default)
            picked.append(s)
            threaded.append(seconds_per_frame(1, cores())[0])
        t, y, machine_speedup = min(picked), min(yard), statistics.median(machine)
        cases.append(measured("batch", t, "one worker on one inference thread (seconds per frame)", y,
                              batch_target(machine_speedup, workers), engine=engine_name, workers=workers,
                              threads=default[1], cores=cores(), inputs=BATCH_INPUTS,
                              frames=BATCH_INPUTS * BATCH_FRAMES, unit="s/frame", fps=1 / t, yardstick_fps=1 / y,
                              speedup=y / t, python_two_process_speedup=machine_speedup,
                              python_two_process_speedups=machine, one_worker_all_threads_fps=1 / min(threaded),
                              target_on_a_quiet_machine=batch_target(2.0, 2),
                              load_average=round(os.getloadavg()[0], 1)))
    return cases


FIT_TRIALS = 200
#: two workers >= 1.6x one: seconds <= 1 / 1.6 of one worker's
FIT_TARGET = 1 / 1.6


def fit_cases() -> list[dict]:
    """``collabviz fit``'s search: 200 trials over the 32 Something-Else videos, on one
    worker (in this process) and on two (the local pool, started and warm), one run."""
    import tempfile
    from pathlib import Path
    try:
        import optuna  # noqa: F401
    except ImportError:
        return [skipped("fit", "optuna is not installed (pip install 'collabviz[fit]')")]
    from pipeline import Params
    from .fit import clips_for, load_clips, make_pool, search, space
    from .importers.something_else import import_something_else
    data = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "something-else"
    if not data.exists():
        return [skipped("fit", f"{data} is absent")]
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
    return [measured("fit", seconds[2], "the same search on one worker", seconds[1], FIT_TARGET, workers=2,
                     trials=FIT_TRIALS, clips=len(chosen), speedup=seconds[1] / seconds[2],
                     load_average=round(os.getloadavg()[0], 1))]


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
    import gc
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
        fps = doc["clip"]["fps"]
        del doc          # as in the command's own process: millions of live objects make every collection slow
        gc.collect()
        open_s = best_of(lambda: pipeline.load_detections(v1), 2)
        t = time.perf_counter()
        args = parser.parse_args(["import", "openpose", str(keypoints), "--objects", str(results), "--categories",
                                  str(dataset), "--class-map", "as-is", "--fps", str(fps),
                                  "--out", str(tmp / "imported"), "--quiet"])
        importers.run_import(importers.BY_NAME["openpose"], args)   # the command without its "wrote" on stdout
        import_s = time.perf_counter() - t
    return [measured("import", import_s, "opening the same clip's v1 file the first time "
                     "(pipeline.load_detections, no detections cache)", open_s, IMPORT_RATIO_TARGET,
                     frames=frames, what="openpose + COCO")]


def size_of(c: dict) -> str:
    """What a case measured, in a few words: its clip, model, engine or kind."""
    parts = [f"{c['frames']:,} frames" if "frames" in c else f"{c['labels']} labels" if "labels" in c else ""]
    parts += [str(c[k]) for k in ("stat", "process", "what", "preset", "backend", "engine") if k in c]
    return ", ".join(p for p in parts if p)


def amount(value: float, unit: str) -> str:
    if unit == "MB":
        return f"{value:,.0f} MB"
    per = "/frame" if unit == "s/frame" else ""
    if value >= 1:
        return f"{value:.2f} s{per}"
    return f"{value * 1e3:.1f} ms{per}" if value >= 1e-3 else f"{value * 1e6:.1f} µs{per}"


def line(c: dict) -> str:
    """One case as a person reads it: the ratio against its target (the verdict),
    the seconds as what this machine took."""
    if "skipped" in c:
        return f"{c['name']:<20} skipped: {c['skipped']}"
    unit = c.get("unit", "s")
    rate = f", {c['fps']:.1f} frames/s" if "fps" in c else ""
    if "python_two_process_speedup" in c:
        rate += (f" ({c['speedup']:.2f}x one worker on one thread; two plain Python processes gave "
                 f"{c['python_two_process_speedup']:.2f}x one)")
    return (f"{c['name']:<20} {size_of(c)}: {c['vs_yardstick']:.3g}x {c['yardstick']}  target <= "
            f"{c['target_vs_yardstick']:.3g}x  {'ok' if c['meets_target'] else 'MISSED'}  (on this machine: "
            f"{amount(c['seconds'], unit)}{rate} against {amount(c['yardstick_s'], unit)})")


def run_bench(as_json: bool = False, quick: bool = False, batch: bool = False, memory: int = 0,
              fit: bool = False, imports: bool = False, hour: bool = False) -> int:
    cases = [checked(c) for c in collect(quick, batch, memory, fit, imports, hour)]
    load = [round(x, 2) for x in os.getloadavg()]  # how busy the machine was, over 1, 5 and 15 minutes
    if as_json:
        print(json.dumps({"cases": cases, "load_average": load}))
        return 0
    for c in cases:
        print(line(c))
    print(f"load average at the end (1, 5, 15 min): {', '.join(map(str, load))} on {os.cpu_count()} cores")
    return 0


def collect(quick: bool = False, batch: bool = False, memory: int = 0, fit: bool = False,
            imports: bool = False, hour: bool = False) -> list[dict]:
    """Every case the options ask for, in the order they print (``hour``: the hour alone)."""
    if hour:
        return hour_cases()
    return (pipeline_cases(quick) + preset_cases(quick) + action_cases() + recording_cases(quick)
            + sweep_cases(quick)
            + ([] if quick else tune_cases() + long_clip_cases(memory_changes=memory) + notebook_cases())
            + perception_cases(quick) + (batch_cases() if batch else []) + (fit_cases() if fit else [])
            + (import_cases() if imports else []))
