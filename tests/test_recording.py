"""The .rrd written by `collabviz run --rrd`, read back with Rerun's own reader."""

import os
import re
import subprocess
import sys

import pytest
from rerun.chunk import RrdReader

from pipeline import Params, run
from pipeline.synthetic import random_clip
from collabviz.recording import tree_layout, write_rrd

from conftest import ROOT

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"
SNAPSHOT = ROOT / "tests" / "snapshots" / "l-not-touching-the-bowl.summary.txt"


def summary(path) -> dict[str, list[tuple[int, bool, str]]]:
    rows: dict[str, list] = {}
    for line in RrdReader(str(path)).store().summary().splitlines():
        m = re.match(r"(\S+) rows=(\d+) static=(\w+) timelines=\[(.*?)\] cols=\[(.*)\]", line)
        rows.setdefault(m.group(1), []).append((int(m.group(2)), m.group(3) == "True", m.group(5)))
    return rows


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    out = tmp_path_factory.mktemp("rrd") / "l.rrd"
    subprocess.run([sys.executable, "-m", "collabviz", "run", str(CLIP_L), "--rrd", str(out), "--quiet"],
                   check=True, capture_output=True)
    return out


def test_every_stage_is_in_the_recording(rrd):
    s = summary(rrd)
    frames = lambda path: [r for r in s[path] if not r[1]][0][0]  # noqa: E731
    for path in ("/scene/hands", "/scene/objects", "/scene/video",
                 "/scene/links/hand_object/kept", "/scene/links/hand_object/dropped",
                 "/scene/links/tool_object/kept", "/scene/links/tool_object/dropped"):
        assert frames(path) == 100, path      # one row per frame: empty batches clear
    assert "AssetVideo:blob" in s["/scene/video"][0][2]
    assert "Boxes2D:labels" in [r for r in s["/scene/hands"] if not r[1]][0][2]
    # (l)'s failure is visible: the bowl has an owner lane although nobody holds it
    assert "/ownership/bowl_6" in s and "/ownership/spoon_2" in s
    assert "StateChange:state" in [r for r in s["/ownership/bowl_6"] if not r[1]][0][2]
    assert {"/distance/hand_object/threshold", "/distance/hand_object/LH_P1"} <= set(s)
    for n in (1, 2):
        assert "GraphNodes:positions" in s[f"/sentences/{n}/tree"][0][2]  # explicit tree layout
        assert frames(f"/sentences/lanes/{n}") == 2                      # span: start, end + 1
    assert frames("/sentences/events") == 2
    assert {"/run/params", "/run/verdict"} <= set(s)


def test_summary_snapshot(rrd):
    text = RrdReader(str(rrd)).store().summary() + "\n"
    if os.environ.get("COLLABVIZ_UPDATE_SNAPSHOTS"):
        SNAPSHOT.write_text(text)
    assert text == SNAPSHOT.read_text(), "recording layout changed; COLLABVIZ_UPDATE_SNAPSHOTS=1 to accept"


def test_a_clip_without_video_or_truth(tmp_path):
    result = run(random_clip(300, seed=4), Params())
    out = write_rrd(result, tmp_path / "x.rrd")
    s = summary(out)
    assert "/scene/video" not in s and "/run/verdict" not in s and "/run/params" in s
    assert [p for p in tmp_path.iterdir()] == [out]  # nothing half-written left behind


def test_person_boxes_are_drawn_when_present(tmp_path):
    from pipeline import parse_detections
    from pipeline.synthetic import ClipBuilder
    b = ClipBuilder(["pot", "spoon"], 20)
    b.hand(0, "right", range(20), [10, 10, 30, 30]).object(1, range(20), [15, 15, 40, 40], "pot")
    d = b.document()
    for fr in d["frames"]:
        fr["persons"] = [{"id": 0, "box": [0, 0, 60, 120], "score": 0.9}]
    out = write_rrd(run(parse_detections(d), Params()), tmp_path / "p.rrd")
    assert [r for r in summary(out)["/scene/persons"] if not r[1]][0][0] == 20


def test_tree_layout_places_parents_over_children():
    from nltk import Tree
    ids, labels, pos, edges = tree_layout(Tree.fromstring("(HP (HP (H RH_P1) (O spoon)) (AP (A Stir) (O pot)))"))
    where = dict(zip(ids, pos))
    assert labels[ids.index("n")] == "HP" and where["n"][1] == 0
    leaves = [i for i, l in zip(ids, labels) if l in ("RH_P1", "spoon", "Stir", "pot")]
    assert sorted(where[i][0] for i in leaves) == [0, 90, 180, 270]
    assert all(where[child][1] == where[parent][1] + 80 for parent, child in edges)


def test_rrd_export_failure_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = subprocess.run([sys.executable, "-m", "collabviz", "run", str(CLIP_L), "--quiet",
                        "--rrd", str(blocker / "x.rrd")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert str(blocker) in r.stderr


def test_sentences_pack_into_as_few_timeline_rows_as_never_overlap():
    """First fit by start is optimal for intervals: as many rows as sentences
    overlap at the busiest frame, none overlapping within a row, each once."""
    import random
    from types import SimpleNamespace

    from pipeline.types import Hand, Side

    from collabviz.recording import lane_rows
    rng = random.Random(3)
    hand = Hand(0, Side.RIGHT)
    for _ in range(50):
        spans = [(s, s + rng.randint(0, 40)) for s in (rng.randint(0, 300) for _ in range(rng.randint(0, 30)))]
        sentences = [SimpleNamespace(start=a, end=b, tokens=("RH_P1", "pot"), hands=(hand,)) for a, b in spans]
        rows = lane_rows(sentences)
        busiest = max((sum(a <= f <= b for a, b in spans) for f in range(400)), default=0)
        assert len(rows) == busiest
        assert sorted(span.n for row in rows for span in row.spans) == list(range(1, len(spans) + 1))
        for row in rows:
            assert all(x.end < y.start for x, y in zip(row.spans, row.spans[1:]))
