"""The tour in a real JupyterLab (issue 19): JupyterLab on 127.0.0.1 with a token and
private JUPYTER_* folders, the tour opened in headless chromium, every cell run. The
Rerun viewer's canvas appears in the output, moving a slider of the panel changes
the listed sentences, and nothing is fetched from anywhere but this machine (the
viewer's code included: collabviz.notebook serves rerun-notebook's assets locally)."""

import os
import secrets
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from urllib.parse import urlparse

import pytest

from conftest import ROOT, launch_chromium, playwright_or_skip

pytest.importorskip("jupyterlab")
pytest.importorskip("rerun_notebook")

LOOPBACK = {"127.0.0.1", "localhost", "[::1]", "::1"}
#: the software-rendered viewer needs 15-60 s to its first frame on a busy machine
VIEWER_S = 180


def wait_for_lab(url: str, proc: subprocess.Popen, log, timeout: float = 90) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"jupyter lab exited with status {proc.returncode}: {log.read_text()[-2000:]}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"jupyter lab did not answer {url}")


@pytest.fixture
def lab(tmp_path):
    """JupyterLab serving a copy of the tour, on a free loopback port, with a token; it and
    its kernel (its process group) stop after the test, and die with this process."""
    from collabviz.viewer import die_with_parent, free_port
    root = tmp_path / "root"
    root.mkdir()
    shutil.copy(ROOT / "notebooks" / "tour.ipynb", root / "tour.ipynb")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               COLLABVIZ_CACHE_DIR=str(tmp_path / "cache"), IPYTHONDIR=str(tmp_path / "ipython"),
               **{f"JUPYTER_{k}_DIR": str(tmp_path / k.lower()) for k in ("CONFIG", "DATA", "RUNTIME")})
    env.pop("RERUN_NOTEBOOK_ASSET", None)
    # every cell in the page (JupyterLab renders only the visible ones by default)
    settings = tmp_path / "config" / "lab" / "user-settings" / "@jupyterlab" / "notebook-extension"
    settings.mkdir(parents=True)
    (settings / "tracker.jupyterlab-settings").write_text('{"windowingMode": "none"}')
    port, token = free_port(), secrets.token_hex(16)
    log = tmp_path / "lab.log"
    with open(log, "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1", f"--port={port}",
             f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root}", "--expose-app-in-browser",
             "--LabApp.news_url=", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
             "--LabApp.extension_manager=readonly", "--ServerApp.terminals_enabled=False",
             "--ServerApp.port_retries=0", *(["--allow-root"] if os.geteuid() == 0 else [])],
            env=env, cwd=root, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
            start_new_session=True, preexec_fn=die_with_parent())
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_lab(f"{base}/api/status?token={token}", proc, log)
        yield base, token, root
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)   # the server and the kernel it started
            proc.wait(timeout=20)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


#: the open notebook's code cells' error outputs ("name: value")
ERRORS = """() => [...window.jupyterapp.shell.currentWidget.content.model.cells]
  .flatMap(c => c.type === 'code' ? c.outputs.toJSON() : [])
  .filter(o => o.output_type === 'error').map(o => o.ename + ': ' + o.evalue)"""
#: the kernel is idle again and every code cell has run (or one failed: run-all stops there)
ALL_RAN = f"""() => {{
  const panel = window.jupyterapp.shell.currentWidget;
  const cells = [...panel.content.model.cells];
  return panel.sessionContext.session?.kernel?.status === 'idle'
    && (cells.every(c => c.type !== 'code' || c.executionCount) || ({ERRORS})().length > 0);
}}"""


def sentences_in_panel(page) -> list[str]:
    return page.locator(".collabviz-panel .collabviz-sentences li code").all_inner_texts()


@pytest.mark.slow
def test_the_tour_runs_in_jupyterlab_with_the_viewer_and_a_live_slider(lab):
    base, token, root = lab
    playwright = playwright_or_skip()
    requested: list[str] = []
    with playwright.sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.on("request", lambda r: requested.append(r.url))
            page.goto(f"{base}/lab/tree/tour.ipynb?token={token}")
            page.wait_for_function("window.jupyterapp && document.querySelector('.jp-Notebook')", timeout=90_000)
            page.wait_for_function(  # the kernel is up
                "window.jupyterapp.shell.currentWidget?.sessionContext?.session?.kernel?.status === 'idle'",
                timeout=90_000)
            page.evaluate("() => { window.jupyterapp.commands.execute('notebook:run-all-cells'); }")
            page.wait_for_function(ALL_RAN, timeout=300_000)
            assert page.evaluate(ERRORS) == []
            # the viewer: rerun-notebook's widget draws into a canvas in the output
            page.locator(".jp-OutputArea-output canvas").first.wait_for(state="attached", timeout=VIEWER_S * 1000)
            # the panel lists the fixed run (s.set(tool_object_threshold=0) moved its slider to 0)
            page.wait_for_function("document.querySelectorAll('.collabviz-panel .collabviz-sentences li').length === 1",
                                   timeout=60_000)
            assert sentences_in_panel(page) == ["RH_P1 spoon Stir pot"]
            slider = page.locator(".collabviz-panel .widget-slider", has_text="tool_object_threshold")
            handle = slider.locator(".noUi-handle")
            handle.scroll_into_view_if_needed()
            handle.focus()
            for _ in range(4):                    # 4 steps of 0.005: back to the papers' 0.02
                page.keyboard.press("ArrowRight")
            page.wait_for_function("document.querySelectorAll('.collabviz-panel .collabviz-sentences li').length === 2",
                                   timeout=60_000)
            assert sentences_in_panel(page) == ["RH_P1 spoon Stir pot", "LH_P1 bowl Pour pot"]
            assert slider.locator(".widget-readout").inner_text().strip() == "0.020"
        finally:
            browser.close()
    assert requested
    outside = sorted({u for u in requested if urlparse(u).scheme not in ("data", "blob")
                      and urlparse(u).hostname not in LOOPBACK})
    assert outside == []                   # the viewer's update check (assets.UPDATE_CHECK) included
    assert any(urlparse(u).path.endswith("/widget.js") for u in requested)   # the viewer's code, served here
    assert not (root / "l-not-touching-the-bowl").exists() and sorted(p.name for p in root.iterdir() if not
                                                                      p.name.startswith(".")) == ["tour.ipynb"]
