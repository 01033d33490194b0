"""The .rrd written by `collabviz run --rrd`, read back with Rerun's own reader."""

import os
import re
import subprocess
import sys

import pytest
from rerun.chunk import RrdReader

from pipeline import Params, run
from pipeline.synthetic import random_clip
from collabviz.recording import write_rrd
from collabviz.views.sentences import tree_layout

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

    from collabviz.views.lanes import lane_rows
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


# --- box labels: none covers another -------------------------------------------

#: Rerun 0.41's 2D label geometry (re_view_spatial ui.rs), written out here on its own so the
#: check does not lean on the code it checks: a box's label hangs under the box's centre, a
#: point's under the point; the text's top 5 px below; a 6 x 4 px background around it.
#: 7 px a character bounds the viewer's label font; 0.73 is the scene view's scale in the
#: 1280 x 800 window (640 px of video in ~470 px, measured on a screenshot).
CHAR_PX, LINE_PX, PAD, OFFSET, SCALE_1280 = 7.0, 16.0, (6.0, 4.0), 5.0, 470 / 640


def drawn_labels(rrd_path, frame: int) -> list[tuple[str, float, float]]:
    """(first line of text, anchor x, anchor y) of every label the 2D scene draws at ``frame``."""
    from rerun.chunk import RrdReader
    chunks = RrdReader(str(rrd_path)).store().stream().to_chunks()
    hidden = set()
    for c in chunks:
        cols = c.to_record_batch().to_pydict() if c.is_static else {}
        for name, values in cols.items():
            if name.endswith(":show_labels") and values and values[0] in ([False], False):
                hidden.add(str(c.entity_path))
    out = []
    for c in chunks:
        path = str(c.entity_path)
        if c.is_static or not path.startswith("/scene/") or path in hidden:
            continue
        rows = c.to_record_batch().to_pydict()
        labels = next((v for k, v in rows.items() if k.endswith(":labels")), None)
        if labels is None:
            continue
        for i, f in enumerate(rows["frame"]):
            if f != frame or not labels[i]:
                continue
            if "Boxes2D:centers" in rows:   # anchored at the box's bottom centre
                anchors = [(cx, cy + hy) for (cx, cy), (_, hy) in zip(rows["Boxes2D:centers"][i],
                                                                      rows["Boxes2D:half_sizes"][i])]
            else:
                anchors = [tuple(p) for p in rows["Points2D:positions"][i]]
            out += [(text.split("\n")[0] + ("…" if "\n" in text else ""), x, y)
                    for text, (x, y) in zip(labels[i], anchors)]
    return out


def test_no_two_box_labels_overlap_in_the_first_frame(tmp_path):
    import pipeline
    from collabviz.clip import open_clip, verdict
    from collabviz.recording import write_rrd
    clip = open_clip(ROOT / "sample_clips" / "l-not-touching-the-bowl")
    result = pipeline.run(clip.detections)
    path = write_rrd(result, tmp_path / "l.rrd", None, verdict(clip, result))
    labels = drawn_labels(path, 0)
    assert len(labels) >= 7, labels            # every hand and object is named

    def rect(text, x, y):
        half = (len(text) * CHAR_PX / 2 + PAD[0]) / SCALE_1280
        return (x - half, y + (OFFSET - PAD[1]) / SCALE_1280, x + half, y + (OFFSET + LINE_PX + PAD[1]) / SCALE_1280)
    rects = [(text, rect(text, x, y)) for text, x, y in labels]
    for i, (a, ra) in enumerate(rects):
        for b, rb in rects[i + 1:]:
            apart = ra[2] <= rb[0] or rb[2] <= ra[0] or ra[3] <= rb[1] or rb[3] <= ra[1]
            assert apart, f"the labels {a!r} and {b!r} overlap at frame 0: {ra} {rb}"
    h = clip.detections.clip.height
    assert all(0 <= r[1] and r[3] <= h for _, r in rects)   # inside the picture


def test_sentence_bars_are_red_when_not_in_the_truth_and_no_person_is_red():
    from collabviz.views.lanes import lane_rows
    from collabviz.views.style import PERSON_COLOURS, WRONG_COLOUR
    import pipeline
    from collabviz.clip import open_clip, verdict
    clip = open_clip(ROOT / "sample_clips" / "l-not-touching-the-bowl")
    result = pipeline.run(clip.detections)
    truth = verdict(clip, result)
    spans = {s.text: s for row in lane_rows(result.sentences, truth.extra) for s in row.spans}
    assert spans["LH_P1 bowl Pour pot"].colour == WRONG_COLOUR
    assert spans["RH_P1 spoon Stir pot"].colour == PERSON_COLOURS[0] != WRONG_COLOUR
    assert all(not (r > 180 and g < 110 and b < 110) for r, g, b in PERSON_COLOURS)   # none reads as red
