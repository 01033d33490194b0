import shutil
from contextlib import contextmanager
from pathlib import Path

import pytest

from pipeline import ACTIONS, ActionModel

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"


def pytest_collection_modifyitems(items):
    """Test files with the most ``slow`` tests first, the rest in their order: the suite
    runs on two workers a file each (``pyproject.toml``: ``-n 2 --dist loadfile``), and a
    browser file started last kept one worker busy for minutes after the other was done."""
    slow: dict[str, int] = {}
    for item in items:
        slow[item.path.name] = slow.get(item.path.name, 0) + (item.get_closest_marker("slow") is not None)
    items.sort(key=lambda item: -slow[item.path.name])   # stable: within a file, and among equals, as collected


def onehot(action: str) -> list[float]:
    return [1.0 if a == action else 0.0 for a in ACTIONS]


TINY_TABLE = {
    "format": "collabviz.actions", "version": 1, "actions": list(ACTIONS),
    "objects": ["knife", "spoon", "pot", "meat", "plate", "bowl", "oil", "food", "cabbage"],
    "pairs": [
        {"first": "knife", "second": "meat", "probs": onehot("Cut"), "count": 5},
        {"first": "knife", "second": "cabbage", "probs": onehot("Cut"), "count": 5},
        {"first": "spoon", "second": "pot", "probs": onehot("Stir"), "count": 7},
        {"first": "spoon", "second": "food", "probs": onehot("Transfer"), "count": 4},
        {"first": "spoon", "second": "plate", "probs": onehot("Transfer"), "count": 4},
        {"first": "oil", "second": "pot", "probs": onehot("Pour"), "count": 3},
        {"first": "bowl", "second": "pot", "probs": onehot("Pour"), "count": 3},
    ],
}


@pytest.fixture
def tiny_model() -> ActionModel:
    return ActionModel.from_dict(TINY_TABLE)


def shared(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared holds the real test data; CI always has it)")
    return path


def shared_copy(dest: Path, *parts: str) -> Path:
    """A copy of a ``../shared`` file in ``dest``: whatever a run writes beside its
    input (detection caches, the video's web copy) stays out of ``../shared``."""
    import shutil
    dest.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy(shared(*parts), dest / parts[-1]))


#: Debian's chromium, driven by Python playwright (``.ci/run`` installs it; never ``playwright install``)
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]


def playwright_or_skip():
    """``playwright.sync_api``, or skip the test when the browser or playwright is missing."""
    if not Path(CHROMIUM).exists():
        pytest.skip("Debian chromium is not installed (.ci/run installs it)")
    return pytest.importorskip("playwright.sync_api")


def launch_chromium(p):
    """A headless chromium from a ``sync_playwright()`` context."""
    return p.chromium.launch(executable_path=CHROMIUM, args=BROWSER_ARGS)


@pytest.fixture(scope="module")
def chromium():
    """One headless chromium for a test module's browser tests, each of which opens its own
    page (``new_page``: a context of its own, so cookies and storage do not leak between them).
    Per module, not per session: a started sync playwright leaves an asyncio loop running in
    this thread, and ``asyncio.run`` (nbclient's kernels, ...) in a later test would fail."""
    playwright = playwright_or_skip()
    with playwright.sync_playwright() as p:
        browser = launch_chromium(p)
        yield browser
        browser.close()


@contextmanager
def panel_in_browser(clip: Path, height: int):
    """``collabviz tune``'s panel alone (no viewer, no page) on a free loopback port, open
    in headless chromium: yields (page, app); stops it all after."""
    playwright = playwright_or_skip()
    from collabviz.app import start
    from collabviz.viewer import free_port
    with start(clip, port=free_port(), with_viewer=False, with_page=False) as app:
        app.session.wait_idle(30)
        with playwright.sync_playwright() as p:
            browser = launch_chromium(p)
            page = browser.new_page(viewport={"width": 1300, "height": height})
            page.goto(app.url)
            yield page, app
            browser.close()


@contextmanager
def window_running(clip: Path, with_viewer: bool = True):
    """``collabviz tune``'s whole window (``app.App``) on free loopback ports, its first
    run done and explained; closed after."""
    import time
    from collabviz.app import start
    run = start(clip, port=0, with_viewer=with_viewer)
    try:
        run.session.wait_idle(30)
        deadline = time.monotonic() + 10
        while run.page.window.explanation is None and time.monotonic() < deadline:
            time.sleep(0.05)
        yield run
    finally:
        run.close()


def page_request(running, path: str, body: dict | None = None, timeout: float = 30):
    """``path`` of a running window (``app.App``) as its own page asks for it: with
    the run's secret, and for a POST the page's own Origin. Returns the response's bytes."""
    import json
    import urllib.request
    base = f"http://127.0.0.1:{running.page.port}"
    sep = "&" if "?" in path else "?"
    url = f"{base}/{path}{sep}token={running.page.access.token}"
    if body is None:
        req = urllib.request.Request(url)
    else:
        req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                     headers={"Content-Type": "application/json", "Origin": base})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return r.read()
