"""collabviz in Jupyter (issue 19): the session object, its tables, its panel, the
notebooks executed top to bottom in a real kernel. The JupyterLab browser test is
tests/test_notebook_browser.py."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from conftest import ROOT

pytest.importorskip("pandas")
pytest.importorskip("ipywidgets")

BOWL = "l-not-touching-the-bowl"
NOTEBOOKS = ROOT / "notebooks"
HOSTILE = "<img src=x onerror=alert(1)>"


@pytest.fixture(scope="module")
def cv():
    import collabviz.notebook as cv
    return cv


@pytest.fixture
def bowl(cv):
    with cv.open(BOWL) as s:
        yield s


def test_without_the_extra_the_import_names_the_pip_install():
    code = "import sys; sys.modules['pandas'] = None; import collabviz.notebook"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 1
    assert last == ("ImportError: collabviz.notebook needs the notebook extra (pandas missing): "
                    "pip install 'collabviz[notebook]'")


def test_the_command_line_imports_nothing_of_the_notebook(tmp_path):
    """(pandas is no test: pyarrow, which reads detections, may load it on a cold cache)"""
    code = ("import sys, json; from collabviz.cli import main; "
            "main(['run', 'sample_clips/quickstart.json', '--quiet']); "
            "print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('ipywidgets', 'anywidget', 'rerun_notebook', 'matplotlib') or m.startswith('collabviz.notebook'))))")
    env = dict(os.environ, COLLABVIZ_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True, env=env)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_bowl_found_explained_and_fixed_through_the_live_session(bowl):
    html = bowl._repr_html_()
    assert 'data-verdict="incorrect"' in html
    assert '<li data-sentence="2" data-wrong="1" style="color:#c62828"><code>LH_P1 bowl Pour pot</code>' in html
    assert 'data-sentence="1" data-wrong="0"' in html
    runs = bowl.tuning.runs
    why = bowl.explain(2).to_dict()["sentences"][0]
    assert why["tokens"] == ["LH_P1", "bowl", "Pour", "pot"] and why["evidence"]
    assert "never moved" in bowl.explain(2)._repr_html_()
    assert bowl.set(tool_object_threshold=0) is bowl
    assert bowl.tuning.runs == runs + 1             # one run of the tool's session, not a private engine
    assert bowl.verdict.correct and 'data-verdict="correct"' in bowl._repr_html_()
    assert "tool_object_threshold = 0.0" in bowl._repr_html_()
    assert [" ".join(s.tokens) for s in bowl.result.sentences] == ["RH_P1 spoon Stir pot"]
    with pytest.raises(ValueError, match="sentence 2: the run has 1 sentence"):
        bowl.explain(2)
    from pipeline import ParamsError
    with pytest.raises(ParamsError, match="tool_object_threshold: must be <= 0.5"):
        bowl.set(tool_object_threshold=9)
    assert bowl.params.tool_object_threshold == 0.0   # the refused change ran nothing
    assert bowl.set(preset="contact").verdict.correct and bowl.params.comotion_window == 0.25


def test_every_clip_text_in_the_html_is_escaped(cv, tmp_path):
    clip = tmp_path / "clip"
    shutil.copytree(ROOT / "sample_clips" / BOWL, clip)
    det = json.loads((clip / "detections.json").read_text())
    det["labels"] = [HOSTILE if label == "bowl" else label for label in det["labels"]]
    det["clip"]["name"] = HOSTILE
    (clip / "detections.json").write_text(json.dumps(det))
    truth = json.loads((clip / "truth.json").read_text())
    truth["caption"] = HOSTILE
    truth["expected"].append({"tokens": ["LH_P1", HOSTILE, "Pour", "pot"], "actions": ["Pour"]})
    (clip / "truth.json").write_text(json.dumps(truth))
    with cv.open(clip, tool_object_threshold=0) as s:   # the hostile sentence goes missing
        shown = s._repr_html_() + s.explain()._repr_html_()
        assert "data-missing" in shown and "img" in shown
        s.set(tool_object_threshold=0.02)               # and comes back, red
        shown += s._repr_html_() + s.explain()._repr_html_()
        assert "onerror" in shown
    assert "<img" not in shown and "&#60;img" in shown


def test_the_run_tables_share_the_batch_parquets_columns(bowl):
    from collabviz.batch.aggregate import InputRecord, schema, sentence_rows
    from collabviz.batch.work import params_hash
    df = bowl.result.sentences_df()
    names = schema().names
    assert list(df.columns) == [*names, "in_truth"]
    result = bowl.result.result
    record = InputRecord(0, BOWL, BOWL, "ok", fps=result.detections.clip.fps)
    batch = sentence_rows(result.to_dict(), record, params_hash(result.params), "paper")
    assert df[names].to_dict("records") == batch             # the batch's rows for the same run
    assert df["in_truth"].tolist() == [True, False]


def test_ownership_and_links_tables_add_up_to_the_run(bowl):
    import numpy as np
    result = bowl.result.result
    own, links = bowl.result.ownership_df(), bowl.result.links_df()
    held = result.holders
    for hand_index, hand in enumerate(result.detections.hands):
        frames = int(((held >> hand_index) & 1).sum())
        assert own[own.hand == hand.token]["frames"].sum() == frames
        kept = links[(links.hand == hand.token) & (links["round"] == 1) & links.kept]["frames"].sum()
        assert kept == frames                               # kept round-1 links are what a hand holds
        raw = int((result.pairing.raw_object[:, hand_index] >= 0).sum())
        assert links[(links.hand == hand.token) & (links["round"] == 1)]["frames"].sum() == raw
    bowl_links = links[(links["round"] == 2) & (links.tool == "bowl")]
    assert set(bowl_links.object) == {"pot"} and bowl_links.kept.any()
    assert np.all(links.end_frame >= links.start_frame)


def test_sweep_is_collabviz_sweep_as_a_table(bowl):
    df = bowl.sweep("tool_object_threshold", over="sample_clips")
    assert df.index.name == "tool_object_threshold" and len(df) == 101   # the slider's range, 0..0.5 by 0.005
    assert df.loc[0.0, "correct"] == 11 and df.loc[0.02, "correct"] == 10 and (df.total == 12).all()
    assert BOWL in df.loc[0.02, "wrong"] and BOWL not in df.loc[0.0, "wrong"]
    one = bowl.sweep("tool_object_threshold", values=[0, 0.02])
    assert one["correct"].tolist() == [1, 0]


def test_eval_is_collabviz_eval_per_clip(cv):
    paper, contact = cv.eval("sample_clips"), cv.eval("sample_clips", preset="contact")
    assert len(paper) == 12 and paper.attrs["correct"] == paper.correct.sum() == 10
    assert contact.set_index("name").loc[BOWL, "correct"] and not paper.set_index("name").loc[BOWL, "correct"]


def test_the_panels_controls_are_the_tuning_panels(bowl):
    import ipywidgets as w
    from collabviz.controls import controls
    from pipeline import params as params_mod
    from collabviz.notebook.widgets import Panel
    panel = Panel(bowl)
    bowl._listeners.append(panel)
    try:
        assert list(panel.inputs) == [f.name for f in params_mod.fields()]
        for c in controls():
            widget = panel.inputs[c.name]
            if c.is_choice:
                assert isinstance(widget, w.Dropdown) and tuple(widget.options) == c.choices
            else:
                assert (widget.min, widget.max, widget.step) == (c.min, c.max, c.step)
                assert isinstance(widget, w.IntSlider if c.is_int else w.FloatSlider)
        before = panel.results.value
        panel.inputs["tool_object_threshold"].value = 0.0        # a slider moved
        bowl.tuning.wait_idle(30)
        assert bowl.verdict.correct and panel.results.value != before
        assert "LH_P1 bowl Pour pot" in before and "LH_P1 bowl Pour pot" not in panel.results.value
        bowl.set(tool_object_threshold=0.02, k1=7)               # code moves the sliders
        assert panel.inputs["k1"].value == 7 and panel.inputs["tool_object_threshold"].value == 0.02
        panel.preset.value = "contact"
        bowl.tuning.wait_idle(30)
        assert bowl.params == params_mod.preset("contact") and panel.inputs["comotion_window"].value == 0.25
        import time
        deadline = time.monotonic() + 60
        while 'data-correct' not in panel.bands["k1"].value and time.monotonic() < deadline:
            time.sleep(0.2)
        assert 'data-band="k1"' in panel.bands["k1"].value and "data-correct" in panel.bands["k1"].value
    finally:
        panel.close()


def test_export_writes_where_asked_never_beside_the_clip(bowl, tmp_path):
    path = bowl.export(tmp_path / "out")
    assert path.parent == tmp_path / "out" and path.suffix == ".rrd" and path.stat().st_size > 1000
    default = bowl.export()
    assert ROOT not in default.parents


def test_the_notebooks_are_saved_without_outputs():
    import nbformat
    books = sorted(NOTEBOOKS.glob("*.ipynb"))
    assert [b.name for b in books] == ["batch_parquet.ipynb", "long_clip.ipynb", "tour.ipynb"]
    for book in books:
        nb = nbformat.read(book, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code and all(not c.outputs and c.execution_count is None for c in code), book.name


NOTEBOOK_NAMES = ("tour", "long_clip", "batch_parquet")


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """Every notebook run top to bottom, each in a fresh kernel of its own (its own IPython
    folder, collabviz cache and working folder), the three side by side: a kernel's start and
    imports are most of its time, so one after another they took 29 s on 2 idle cores.
    Returns name -> the executed notebook, or the exception its run raised."""
    import asyncio
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    jupyter = tmp_path_factory.mktemp("jupyter")   # the connection files this process writes
    runs = {}
    for name in NOTEBOOK_NAMES:
        folder = tmp_path_factory.mktemp(name)
        env = dict(os.environ, IPYTHONDIR=str(folder / "ipythondir"), COLLABVIZ_CACHE_DIR=str(folder / "cache"),
                   COLLABVIZ_NOTEBOOK_FRAMES="1500",   # the long clip, shortened for the suite
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
                   **{f"JUPYTER_{k}_DIR": str(jupyter / k.lower()) for k in ("RUNTIME", "DATA", "CONFIG")})
        nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
        client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                         resources={"metadata": {"path": str(folder)}})
        runs[name] = (client, env)

    async def run_all():
        return await asyncio.gather(*(client.async_execute(env=env) for client, env in runs.values()),
                                    return_exceptions=True)

    with pytest.MonkeyPatch.context() as mp:
        for k in ("RUNTIME", "DATA", "CONFIG"):
            mp.setenv(f"JUPYTER_{k}_DIR", str(jupyter / k.lower()))
        outcomes = asyncio.run(run_all())
    return dict(zip(NOTEBOOK_NAMES, outcomes))


@pytest.mark.parametrize("name", NOTEBOOK_NAMES)
def test_the_notebook_runs_top_to_bottom_in_a_real_kernel(name, executed):
    nb = executed[name]
    if isinstance(nb, BaseException):
        raise nb
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert errors == []
    assert all(c.execution_count for c in nb.cells if c.cell_type == "code")   # every cell ran
    shown = "".join(json.dumps(o.get("data", {})) for c in nb.cells for o in c.get("outputs", []))
    if name == "tour":
        assert "application/vnd.jupyter.widget-view+json" in shown     # the viewer and the panel
        assert "image/png" in shown                                     # the sweep's plot
        assert 'data-verdict=\\"incorrect\\"' in shown and 'data-verdict=\\"correct\\"' in shown


def test_the_panel_asked_again_is_the_same_panel(bowl):
    """Re-running a notebook's ``s.panel()`` cell shows the session's one panel again
    (each panel owns a band worker process: a new one each time would pile them up)."""
    first = bowl.panel()
    try:
        assert bowl.panel() is first
        panels = [listener for listener in bowl._listeners if hasattr(listener, "worker")]
        assert len(panels) == 1
    finally:
        for listener in list(bowl._listeners):
            listener.close()
        bowl._listeners.clear()
        bowl._panel = None
