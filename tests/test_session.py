"""The tuning session's live recording: the clip once, each run's new layers
under runs/<n>/, and exports equal to a fresh run's. Real Rerun recordings,
read back with RrdReader (the live one written to a file instead of a viewer)."""

import dataclasses
import json

import numpy as np
import pytest
from rerun.chunk import RrdReader

import pipeline
from pipeline import Params
from pipeline.synthetic import random_clip
from collabviz import session as session_mod
from collabviz.recording import write_rrd
from collabviz.views.base import Content
from collabviz.views.sentences import sentences_document
from collabviz.session import TuningSession

from conftest import ROOT

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"


def content(path) -> list:
    """A recording's data, chunk by chunk, without the ids that differ per write."""
    out = []
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        cols = tuple((name, tuple(map(repr, batch.column(name).to_pylist())))
                     for name in batch.schema.names if name != "rerun.controls.RowId")
        out.append((chunk.entity_path, chunk.is_static, cols))
    return sorted(out)


def rows_of(path, entity: str) -> int:
    """How many rows ``entity`` was logged with in the recording at ``path``."""
    return sum(c.num_rows for c in RrdReader(str(path)).store().stream().to_chunks() if c.entity_path == entity)


def entities(path) -> set[str]:
    return {c.entity_path for c in RrdReader(str(path)).store().stream().to_chunks()}


@pytest.fixture
def long_clip(tmp_path, monkeypatch):
    monkeypatch.setenv("COLLABVIZ_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "long.json"
    path.write_text(json.dumps(random_clip(400, seed=11).to_dict()))
    return path


def live_session(clips, tmp_path, **kw):
    files = []

    def to_file(rec):
        files.append(tmp_path / f"live-{len(files)}.rrd")
        rec.save(files[-1])
    session = TuningSession(clips, export_dir=tmp_path / "exports", connect=to_file, **kw)
    return session, files


def run(session, clip, params):
    session.request(clip, params)
    return session.wait_idle(60)


def test_the_clip_is_sent_once_and_a_q_change_sends_no_links(long_clip, tmp_path):
    progress = []
    session, files = live_session({"long": long_clip}, tmp_path, on_progress=progress.append)
    try:
        first = run(session, "long", Params())
        q = run(session, "long", Params(q1=14))
        k = run(session, "long", Params(q1=14, k1=8))
    finally:
        session.close()
    assert len(files) == 1 and any("opening" in m for m in progress)
    paths = entities(files[0])
    assert {"/scene/hands", "/scene/objects"} <= paths
    assert not [p for p in paths if p.startswith("/runs/") and "/scene/hands" in p]  # boxes: once per clip
    links = lambda o: f"/runs/{o.generation}/scene/links/hand_object/kept"  # noqa: E731
    assert links(first) in paths and links(q) not in paths and links(k) in paths
    assert q.roots.of("links/hand_object") == first.roots.of("links/hand_object") == f"runs/{first.generation}/"
    assert k.roots.of("distance/hand_object") == first.roots.of("distance/hand_object")  # K1 moves no distance
    # documents, trees and bars are at fixed roots, each run's over the last (the run
    # before's parameters beside them, for its tab), and logged only when they change
    assert {"/live/run/params", "/live/before/run/params", "/live/sentences/all"} <= paths
    assert q.roots.of("run/params") == q.roots.of("sentences/all") == "live/"
    doc = lambda o: sentences_document(Content(o.result, live=True))  # noqa: E731
    changes = sum(doc(after) != doc(before) for before, after in ((first, q), (q, k)))
    assert rows_of(files[0], "/live/sentences/all") == 1 + changes
    assert rows_of(files[0], "/live/run/params") == 3                 # the parameters change every run
    rows = [name for name in q.roots.layers if name.startswith("lanes/")]
    assert first.result.sentences and rows and all(
        f"/{q.roots.of(name)}sentences/{name}" in paths for name in rows)


def test_a_recording_sent_its_budget_gives_way_to_a_fresh_one(long_clip, tmp_path):
    """Once a live recording's runs have been sent ``recording_budget`` bytes the next
    run starts a fresh one, complete on its own, and the panel side forgets the old
    runs' roots; below the budget the recording goes on."""
    session, files = live_session({"long": long_clip}, tmp_path)
    try:
        run(session, "long", Params(k1=2))
        first = session._live
        session.recording_budget = first.runs_bytes + first.runs_bytes // 2  # about one run more
        steps = []
        for k in range(3, 9):
            before = session._live
            full = before.runs_bytes >= session.recording_budget
            outcome = run(session, "long", Params(k1=k))
            steps.append((full, session._live is not before, outcome))
        since = max((i for i, (_, restarted, _) in enumerate(steps) if restarted), default=0)
        assert set(session._live.sent.values()) <= {f"runs/{o.generation}/" for _, _, o in steps[since:]}
    finally:
        session.close()
    assert all(full == restarted for full, restarted, _ in steps)
    assert 2 <= sum(restarted for _, restarted, _ in steps) < len(steps)   # some restarts, not every run
    assert len(files) == 1 + sum(restarted for _, restarted, _ in steps)
    last = entities(files[-1])
    assert "/scene/hands" in last                            # each recording complete on its own
    assert not [p for p in last if p.startswith("/runs/1/")]



def test_a_clip_larger_than_the_budget_still_keeps_its_recording_between_runs(long_clip, tmp_path):
    """The clip's own layers (a video's bytes among them) go out once per recording
    whatever their size: a budget smaller than they are must not start a fresh
    recording, and re-send them, at every run; the runs alone are measured."""
    session, files = live_session({"long": long_clip}, tmp_path)
    try:
        run(session, "long", Params(k1=2))
        first = session._live
        clip_bytes = sum(chunk.to_record_batch().nbytes for chunk in session._clips["long"].layers)
        session.recording_budget = max(1, clip_bytes // 2)   # the clip alone is over it
        assert first.runs_bytes < session.recording_budget
        run(session, "long", Params(k1=3))
        assert session._live is first
    finally:
        session.close()
    assert len(files) == 1


def test_the_export_after_changes_equals_a_fresh_export(long_clip, tmp_path):
    session, _ = live_session({"long": long_clip}, tmp_path)
    final = Params(k1=3, q1=7, hand_object_threshold=0.03, grammar="collab")
    try:
        for params in (Params(k1=3), Params(k1=3, q1=7), Params(k1=3, q1=7, hand_object_threshold=0.03), final):
            run(session, "long", params)
        exported = session.export()
        clip = session.clip("long")
    finally:
        session.close()
    fresh = write_rrd(pipeline.run(clip.detections, final), tmp_path / "fresh.rrd", clip.video)
    assert content(exported) == content(fresh)
    assert content(exported) != content(write_rrd(pipeline.run(clip.detections, Params()), tmp_path / "d.rrd"))


def test_switching_clips_starts_the_other_clips_recording(long_clip, tmp_path):
    session, files = live_session({"long": long_clip, "l": CLIP_L}, tmp_path)
    try:
        run(session, "long", Params())
        outcome = run(session, "l", Params())
    finally:
        session.close()
    assert len(files) == 2 and "/scene/video" in entities(files[1])
    assert outcome.truth is not None and outcome.roots.run == f"runs/{outcome.generation}/"


def sweep_of(clip_name, params, marker="k1"):
    """A sweep of one parameter with one value (what bands.py would hand the session)."""
    from collabviz.sweep import Band
    from collabviz.views.sweep import SweepBands
    return SweepBands(clip_name, params, {marker: Band(marker, (params.k1,), 40, params.k1, (True,))})


def test_the_sweep_gets_its_views_when_it_first_arrives(long_clip, tmp_path):
    """A layout holds the sweep's views (one per parameter) only once a sweep is
    logged: the first sweep sends the layout again, later ones only their data."""
    session, files = live_session({"long": long_clip}, tmp_path)
    try:
        first = run(session, "long", Params())
        name = first.result.detections.clip.name
        live = session._live
        sent = live.blueprints.sent
        session.log_sweep("other clip", sweep_of(name, Params()))     # not the clip on screen: nothing
        assert live.blueprints.sent == sent and live.sweep is None
        session.log_sweep("long", sweep_of(name, Params()))
        assert live.sweep is not None and live.blueprints.sent == sent + 1
        session.log_sweep("long", sweep_of(name, Params(k1=4)))
        assert live.blueprints.sent == sent + 1
    finally:
        session.close()
    assert "/sweep/k1" in entities(files[0])


def test_a_fresh_recording_gets_the_sweep_already_known(long_clip, tmp_path, monkeypatch):
    """After a recording's budget is spent (or a clip switch) the new recording is not
    left without the sweep the panel computed for these parameters; an export of
    the run has it too, and a run at other parameters has none."""
    session, files = live_session({"long": long_clip}, tmp_path, recording_budget=1)  # a recording a run
    try:
        first = run(session, "long", Params(k1=4))
        session.log_sweep("long", sweep_of(first.result.detections.clip.name, Params(k1=4)))
        run(session, "long", Params(k1=4, q1=7))                # a second recording, other parameters
        run(session, "long", Params(k1=4))                      # a third, the sweep's parameters
        exported = session.export()
    finally:
        session.close()
    assert len(files) == 3 and ["/sweep/k1" in entities(f) for f in files] == [True, False, True]
    assert "/sweep/k1" in entities(exported)


def test_a_run_shows_its_own_sweep_again_after_another_replaced_it(long_clip, tmp_path):
    """A sweep is static at the top of the recording: the newest logged replaces the one
    before. Back at parameters whose sweep was replaced, the run logs that sweep again
    (once: a run that finds it shown logs nothing)."""
    session, files = live_session({"long": long_clip}, tmp_path)
    try:
        first = run(session, "long", Params())
        name = first.result.detections.clip.name
        session.log_sweep("long", sweep_of(name, Params()))          # shown
        session.log_sweep("long", sweep_of(name, Params(k1=4)))      # replaces it (the panel moved on)
        run(session, "long", Params())                                # back: its own sweep again
        run(session, "long", Params(q1=7))                            # no sweep known: the last one stays
        shown = session._live.top["sweep"]
    finally:
        session.close()
    logged = sum(c.num_rows for c in RrdReader(str(files[0])).store().stream().to_chunks()
                 if c.entity_path == "/sweep/k1")                     # each log a row (the store merges chunks)
    assert logged == 3 and shown == sweep_of(name, Params()).key


def test_a_run_that_moves_no_view_sends_only_the_tabs_names(long_clip, tmp_path):
    """Every layer of a re-run with the same parameters is where the run before put
    it, so its layout differs only in the two tabs' names (this run, the one before):
    two blueprint entities, not the ~30 of a whole layout."""
    session, files = live_session({"long": long_clip}, tmp_path)
    try:
        run(session, "long", Params(q1=14))
        run(session, "long", Params(q1=14))
        live = session._live
        before, layouts = live.blueprints.entities_sent, live.blueprints.sent
        again = run(session, "long", Params(q1=14))
        assert live.blueprints.entities_sent - before == 2 and live.blueprints.sent == layouts + 1
        changed = run(session, "long", Params(q1=14, k1=8))   # the links move: their views follow
        assert changed.roots.of("links/hand_object") != again.roots.of("links/hand_object")
        assert live.blueprints.entities_sent - before > 3
    finally:
        session.close()


def test_a_late_viewer_gets_the_current_run_whole_once_the_server_drops_old_data(tmp_path, monkeypatch):
    """The viewer's server holds at most its memory limit and then drops the oldest
    messages; a viewer that connects late (a page reload) still gets the current
    recording whole: the clip's boxes at every frame and the newest run's layers. A
    second ``rerun`` process saving what the server replays stands in for the page."""
    import re
    import signal
    import subprocess
    import time
    from collabviz.viewer import RerunWebViewer, free_port, rerun_binary
    monkeypatch.setenv("COLLABVIZ_CACHE_DIR", str(tmp_path / "cache"))
    long_clip = tmp_path / "long.json"
    long_clip.write_text(json.dumps(random_clip(2000, seed=11).to_dict()))
    out = tmp_path / "late.rrd"
    with RerunWebViewer(memory_limit=8 << 20) as viewer:      # 8 MiB: a dozen runs of this clip
        session = TuningSession({"long": long_clip}, viewer.grpc_url, recording_budget=viewer.recording_budget)
        try:
            for i in range(60):
                newest = run(session, "long", Params(k1=1 + i % 40, q1=1 + i % 37))
            assert newest.generation > 40 and session._live.runs < 40   # recordings came and went
        finally:
            session.close()
        late = subprocess.Popen([str(rerun_binary()), viewer.grpc_url, "--save", str(out), "--bind", "127.0.0.1",
                                 "--port", str(free_port())], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                # a background job's children inherit SIGINT ignored, and rerun keeps
                                # it so: the SIGINT below never stopped it (a fresh clone's suite, once)
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        try:
            size, deadline = -1, time.monotonic() + 30
            while time.monotonic() < deadline and (size <= 0 or out.stat().st_size != size):
                size = out.stat().st_size if out.exists() else -1
                time.sleep(1)                                   # until the replay has stopped growing
        finally:
            late.send_signal(signal.SIGINT)
            late.wait(10)
    printed = subprocess.run([str(rerun_binary()), "rrd", "print", str(out)], capture_output=True, text=True,
                             check=True).stdout
    rows: dict[str, int] = {}
    for n, path in re.findall(r"with (\d+) rows .* - (/\S+) - ", printed):
        rows[path] = rows.get(path, 0) + int(n)
    assert rows.get("/scene/hands", 0) >= newest.result.detections.num_frames   # every frame's boxes
    for layer in ("links/hand_object", "lanes/1"):
        assert any(p.startswith(f"/{newest.roots.of(layer)}") for p in rows), layer
    assert {"/live/run/params", "/live/sentences/all"} <= set(rows)
    assert not [p for p in rows if p.startswith("/runs/1/")]    # the oldest runs were dropped


def test_the_viewer_is_sized_for_the_clip_and_two_copies_of_its_video():
    """A fresh recording re-sends the video while the one before still holds it (static:
    the server drops it last), so the limit makes room for two copies; the budget is half
    the limit, read from rerun's own spelling of it."""
    from collabviz.viewer import MEMORY_FLOOR, MEMORY_PER_FRAME, RerunWebViewer, memory_limit_for
    assert memory_limit_for(100) == MEMORY_FLOOR
    assert memory_limit_for(100_000, 50 << 20) == 100_000 * MEMORY_PER_FRAME + (100 << 20)
    assert RerunWebViewer.for_clip(100_000, 50 << 20).recording_budget == memory_limit_for(100_000, 50 << 20) // 2
    assert [RerunWebViewer(memory_limit=m).recording_budget for m in ("4GiB", "512MiB", "1GB")] == \
        [2 << 30, 256 << 20, 500_000_000]
    with pytest.raises(ValueError):
        RerunWebViewer(memory_limit="lots").memory_limit_bytes


def test_a_sentence_without_a_tree_clears_the_tree_the_fixed_root_showed(tmp_path):
    """At a fixed root sentence 3's tree view shows whatever was logged there last: a
    run whose sentence 3 has no parse (or no eq. 1 bars) must clear them, not leave the
    run before's sentence 3 on screen."""
    import rerun as rr
    from rerun.chunk import RrdReader
    from collabviz.views.sentences import SentenceView, log_sentence_details
    rec = rr.RecordingStream("collabviz-test", recording_id="t", send_properties=False)
    stream = rec.binary_stream()
    tree = ([0, 1], ["S", "V"], [[0.0, 0.0], [0.0, 1.0]], [(0, 1)])
    with_tree = SentenceView(3, "RH_P1 knife Cut tomato", 0, 9, 1, "md", tree, "(S (V Cut))",
                             np.array([0.25, 0.75], dtype=np.float32).tobytes())
    log_sentence_details(rec, with_tree, "live/")
    log_sentence_details(rec, dataclasses.replace(with_tree, tree=None, bracketed=None, probs=None), "live/")
    path = tmp_path / "r.rrd"
    path.write_bytes(stream.read(flush=True))
    rec.disconnect()
    cleared = {c.entity_path for c in RrdReader(str(path)).store().stream().to_chunks()
               if "Clear:is_recursive" in c.to_record_batch().schema.names}
    assert cleared == {"/live/sentences/3/tree", "/live/sentences/3/actions"}
