"""The one window in a real browser: a real Rerun web viewer, a real viser panel, Debian chromium."""

import json
import time
import urllib.request

import pytest


from conftest import ROOT, page_request, window_running

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="module")
def running():
    with window_running(CLIP_L) as run:
        yield run


@pytest.fixture(scope="module")
def page(running, chromium):
    """One page for every browser check: the viewer's wasm compiles once (tens of seconds on 2 busy cores)."""
    page = chromium.new_page(viewport={"width": 1280, "height": 800})
    page.set_default_timeout(120_000)  # the software-rendered viewer and other work share 2 cores
    page.goto(running.url)
    page.wait_for_function("window.collabviz && (window.collabviz.ready || window.collabviz.error)",
                           timeout=120_000)
    assert page.evaluate("window.collabviz.error") is None
    page.get_by_role("button", name="LH_P1 bowl Pour pot").wait_for(timeout=60_000)
    # the viser panel in its iframe: slow to start when other work shares the 2 cores
    page.frame_locator("#panel").get_by_text("k1", exact=True).wait_for(timeout=180_000)
    yield page
    page.close()


def post(running, body):
    return json.loads(page_request(running, "focus", body))


def test_page_and_viewer_files_are_served_on_loopback(running):
    assert running.url.startswith("http://127.0.0.1:")
    cfg = json.loads(page_request(running, "config.json"))
    assert cfg["panel_url"].startswith("http://127.0.0.1:") and cfg["grpc_url"].startswith("rerun+http://127.0.0.1:")
    assert page_request(running, "rerun/re_viewer_bg.wasm")[:4] == b"\0asm"
    html = page_request(running, "index.html").decode()
    assert "http" not in html.replace("http-equiv", "")  # nothing loaded from anywhere else


def test_focus_requests_step_through_sentences_and_link_changes(running):
    w = running.page.window
    first = post(running, {"sentence": 2})
    assert first["sentence"] == 2 and first["frame"] == 7 and "bowl_6 never moved" in first["html"]
    assert post(running, {"step": "next-sentence"})["sentence"] == 1
    assert post(running, {"step": "previous-sentence"})["sentence"] == 2
    changes = w.explanation.change_frames.tolist()
    nxt = post(running, {"step": "next-change", "frame": 7})
    assert nxt["frame"] == min(f for f in changes if f > 7)
    prev = post(running, {"step": "previous-change", "frame": 7})
    assert prev["frame"] == max(f for f in changes if f < 7)
    assert "never moved" in running.panel.explanation.content or prev["sentence"] != 2  # the viser panel follows
    with pytest.raises(urllib.error.HTTPError):
        post(running, {"sentence": 99})


@pytest.mark.slow
@pytest.mark.parametrize("size", [(1280, 800), (1920, 1080)])
def test_layout_viewer_fills_most_of_the_window_beside_the_controls(page, size):
    width, height = size
    page.set_viewport_size({"width": width, "height": height})
    time.sleep(0.5)
    geo = page.evaluate("""() => {
        const box = (id) => { const r = document.getElementById(id).getBoundingClientRect();
                              return [r.left, r.top, r.width, r.height]; };
        return {viewer: box('viewer'), canvas: box('viewer-canvas'), side: box('side'),
                list: box('sentences'), panel: box('panel-box'),
                scroll: [document.scrollingElement.scrollWidth, document.scrollingElement.scrollHeight]};
    }""")
    vx, vy, vw, vh = geo["viewer"]
    assert vw * vh >= 0.6 * width * height, geo
    assert geo["canvas"][2] >= vw - 1 and geo["canvas"][3] >= vh - 1          # the viewer fills its pane
    assert geo["scroll"] == [width, height]                                      # nothing below the fold
    sx, sy, sw, sh = geo["side"]
    assert sx >= vx + vw and sx + sw <= width + 0.5 and sw >= 400                # controls beside it
    assert geo["list"][3] > 20 and geo["panel"][3] > 150
    panel = page.frame_locator("#panel")
    panel.get_by_text("k1", exact=True).wait_for(timeout=60_000)
    assert panel.get_by_text("q2", exact=True).is_visible()
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"window-{width}x{height}.png"), timeout=120_000)
    bar = page.locator("#split-x").bounding_box()                               # the divider drags
    page.mouse.move(bar["x"] + 3, bar["y"] + 200)
    page.mouse.down()
    page.mouse.move(bar["x"] - 150, bar["y"] + 200, steps=2)
    page.mouse.up()
    after = page.evaluate("document.getElementById('viewer').getBoundingClientRect().width")
    page.evaluate("document.getElementById('viewer').style.flexBasis = ''")
    assert vw - 170 < after < vw - 100


def viewer_frame(page):
    return page.evaluate("window.collabviz.viewerTime()")


def wait_for_frame(page, frame, timeout=20.0):
    deadline = time.monotonic() + timeout
    seen = None
    while time.monotonic() < deadline:
        seen = viewer_frame(page)
        if seen and seen["timeline"] == "frame" and seen["time"] == frame:
            return seen
        time.sleep(0.1)
    raise AssertionError(f"the viewer's time did not move to frame {frame}: {seen}")


@pytest.mark.slow
def test_a_sentence_click_moves_the_viewers_time_and_shows_why(running, page):
    page.set_viewport_size({"width": 1280, "height": 800})
    page.get_by_role("button", name="RH_P1 spoon Stir pot").click()
    wait_for_frame(page, 0)
    page.get_by_role("button", name="LH_P1 bowl Pour pot").click()
    seen = wait_for_frame(page, 7)                      # the bowl sentence's first frame, read back
    assert seen["store_id"].startswith("Recording:collabviz:")
    page.wait_for_function("window.collabviz.highlighted === true")   # its hands and objects outlined
    why = page.locator("#explain").inner_text()
    assert "bowl_6 never moved" in why and "bowl_6–pot_1" in why and "(HP" in why
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "window-bowl-sentence.png"))
    page.get_by_role("button", name="link change ▶").click()
    changes = running.page.window.explanation.change_frames.tolist()
    wait_for_frame(page, min(f for f in changes if f > 7))


def test_the_results_stay_usable_with_500_sentences():
    """The viser summary stays short; the window lists every sentence, each one a button."""
    import dataclasses
    import pipeline
    from collabviz.clip import open_clip, verdict
    from collabviz.panel import results_markdown
    from collabviz.session import Outcome
    from collabviz.window import Window
    clip = open_clip(CLIP_L)
    result = pipeline.run(clip.detections)
    many = dataclasses.replace(result, sentences=result.sentences * 250)
    outcome = Outcome(1, CLIP_L.name, result.params, many, verdict(clip, result), 0.01)
    assert len(results_markdown(outcome, None).splitlines()) < 30
    window = Window("http://127.0.0.1:9/?websocket=ws%3A%2F%2F127.0.0.1%3A9%2F")
    window.show(outcome)
    deadline = time.monotonic() + 30
    while window.explanation is None and time.monotonic() < deadline:
        time.sleep(0.05)
    state = window.state()
    assert [s["index"] for s in state["sentences"]] == list(range(1, 501))
    assert window.focus({"sentence": 500}).frame == many.sentences[-1].start
    assert window.focus({"step": "next-sentence"}).sentence == 1


TREE_TAB = """async () => {   // the name of the tab in front in the viewer's trees (read back from its blueprint)
    const cv = window.collabviz, views = cv.views(), bp = await readBlueprint(cv.handle);
    const one = views.find((v) => v.name === '[1] tree');
    const tabs = one && tabsHolding(bp.json, one.id);
    const active = tabs && bp.json[tabs].ContainerBlueprint.active_tab;
    const shown = active && views.find((v) => '/view/' + v.id === active);
    return shown ? shown.name : null;
}"""


@pytest.mark.slow
def test_clip_l_at_1280x800_follows_the_chosen_sentence_and_says_when_video_loads(running, page):
    """Choosing sentence 2 brings its tree to the front and link-change steps keep it chosen; a
    reload (a fresh load: the first screenshot shows video pixels or the 'loading video' note)
    starts on the chosen sentence's frame, paused, and says when the video arrives. On the
    module's page: a first load of its own cost 30-60 s of wasm and viewer start on 2 busy cores."""
    ARTIFACTS.mkdir(exist_ok=True)
    page.set_viewport_size({"width": 1280, "height": 800})
    page.get_by_role("button", name="LH_P1 bowl Pour pot").click()
    wait_for_frame(page, 7)
    page.wait_for_function("window.collabviz.shownSentence === 2", timeout=60_000)
    assert page.evaluate(TREE_TAB) == "[2] tree"
    page.screenshot(path=str(ARTIFACTS / "window-l-sentence-2.png"))
    changes = running.page.window.explanation.change_frames.tolist()
    frame = 7
    for _ in range(2):
        page.get_by_role("button", name="link change ▶").click()
        frame = min(f for f in changes if f > frame)
        wait_for_frame(page, frame)
        page.wait_for_function(f"document.getElementById('frame').textContent.startsWith('frame {frame}')")
        assert page.locator("button.sentence.chosen").inner_text().startswith("[2]")
        assert running.page.window.current.sentence == 2
        assert f"frame {frame}" in page.locator("#explain .change").inner_text()
        assert page.evaluate(TREE_TAB) == "[2] tree"
    page.screenshot(path=str(ARTIFACTS / "window-l-link-change.png"))
    page.reload()
    page.wait_for_function("window.collabviz && (window.collabviz.ready || window.collabviz.error)",
                           timeout=180_000)
    assert page.evaluate("window.collabviz.error") is None
    page.screenshot(path=str(ARTIFACTS / "window-l-first.png"))
    note_visible = page.locator("#video-note").is_visible()
    assert note_visible or page.evaluate("window.collabviz.videoShown === true")
    seen = wait_for_frame(page, frame, timeout=60)
    page.wait_for_function("window.collabviz.shownSentence === 2", timeout=60_000)
    assert page.evaluate(TREE_TAB) == "[2] tree"
    state = page.evaluate("pb.decode(window.collabviz.handle.viewer_state())[3].map((r) => String(pb.decode(r)[5]?.[0]))")
    assert seen and "2" not in state   # PLAY_STATE_PLAYING = 2: paused, not playing on
    # the video arrives: the note goes away and the scene shows pictures (software rendering: slow)
    page.wait_for_function("window.collabviz.videoShown === true", timeout=150_000)
    assert not page.locator("#video-note").is_visible()
    page.screenshot(path=str(ARTIFACTS / "window-l-video.png"))


def test_no_viser_notice_covers_the_panel(page):
    """viser's 'software WebGL rendering' toast (about its 3D canvas, which the window crops
    away) never closed and covered the panel's title and first slider."""
    panel = next(f for f in page.frames if "websocket=" in f.url)
    panel.get_by_text("collabviz — tune the pipeline").wait_for()
    shown = panel.evaluate("() => [...document.querySelectorAll('.mantine-Notification-root')]"
                           ".filter((e) => e.getBoundingClientRect().height > 0).length")
    assert shown == 0
