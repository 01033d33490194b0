"""The tuning panel: a real viser server, a real Rerun web viewer, a real browser."""

import ipaddress
import socket
import time
import urllib.request
from pathlib import Path

import psutil
import pytest
from rerun.chunk import RrdReader

from collabviz.app import start
from collabviz.viewer import RerunWebViewer, free_port

from conftest import ROOT, panel_in_browser

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"
ARTIFACTS = ROOT / "test-artifacts"


def http_ok(url: str) -> bool:
    with urllib.request.urlopen(url, timeout=5) as r:
        return r.status == 200


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """Panel + session + real Rerun web viewer, all on 127.0.0.1."""
    port = free_port()
    with start(CLIP_L, port=port, with_page=False) as app:
        app.session.export_dir = tmp_path_factory.mktemp("exports")
        app.session.wait_idle(30)
        yield app.panel, app.session, app.viewer, f"http://127.0.0.1:{port}"


def listening_on(port: int) -> set[str]:
    """The local addresses of every socket listening on ``port`` (any process, IPv4 and IPv6)."""
    return {c.laddr.ip for c in psutil.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN and c.laddr.port == port}


def other_addresses() -> list[str]:
    """This machine's non-loopback IPv4 addresses (a LAN peer would connect to these)."""
    return [a.address for addrs in psutil.net_if_addrs().values() for a in addrs
            if a.family == socket.AF_INET and not ipaddress.ip_address(a.address).is_loopback]


def test_servers_bind_loopback_only(live):
    """The listening sockets themselves are bound to 127.0.0.1 (a 0.0.0.0 or :: bind
    answers on 127.0.0.1 too, so reaching the URLs proves nothing), and a connection
    to any other address of the machine is refused."""
    _, _, viewer, url = live
    assert http_ok(url) and http_ok(viewer.web_url)                         # they do serve
    ports = {"panel": int(url.rsplit(":", 1)[1]), "viewer data": viewer.grpc_port, "viewer web": viewer.web_port}
    for name, port in ports.items():
        assert listening_on(port) == {"127.0.0.1"}, (name, port, listening_on(port))
        for address in other_addresses():
            with socket.socket() as s:
                s.settimeout(2)
                assert s.connect_ex((address, port)) != 0, f"{name} answers on {address}:{port}"


def test_panel_change_reruns_and_changes_the_result(live):
    panel, session, _, _ = live
    first = session.wait_idle()
    assert first.truth is not None and not first.truth.correct           # (l) fails by default
    assert any("bowl" in " ".join(s.tokens) for s in first.result.sentences)
    panel.controls["tool_object_threshold"].value = 0.0                  # fires on_update, as the GUI would
    after = session.wait_idle()
    assert after.generation > first.generation and after.params.tool_object_threshold == 0.0
    assert after.truth.correct and [s.tokens for s in after.result.sentences] == [("RH_P1", "spoon", "Stir", "pot")]
    assert "removed `LH_P1 bowl Pour pot`" in panel.results.content
    assert after.latency_s < 5
    panel.reset()
    assert session.wait_idle().params.tool_object_threshold == 0.02


def test_preset_dropdown_sets_every_control(live):
    from pipeline import Params
    panel, session, _, _ = live
    panel.preset.value = "contact"                                       # fires on_update, as the GUI would
    after = session.wait_idle()
    assert after.params == Params.preset("contact") and after.truth.correct  # (l) is right under contact
    assert panel.controls["comotion_window"].value == Params.preset("contact").comotion_window
    panel.preset.value = "paper"
    assert session.wait_idle().params == Params()


def test_clip_picker_switches_clips(live):
    panel, session, _, _ = live
    assert "c-hold-pot-for-stir" in panel.clip.options
    panel.clip.value = "c-hold-pot-for-stir"
    outcome = session.wait_idle()
    assert outcome.clip == "c-hold-pot-for-stir" and outcome.truth.correct
    assert [s.tokens[2] for s in outcome.result.sentences] == ["Holding"]
    panel.clip.value = "l-not-touching-the-bowl"
    assert session.wait_idle().clip == "l-not-touching-the-bowl"


def test_bad_values_are_refused_and_the_server_lives(live):
    panel, session, _, url = live
    before = session.wait_idle()
    panel.controls["k1"].value = 0                                         # below the field's minimum
    assert "refused" in panel.status.content and "k1" in panel.status.content
    assert session.wait_idle() is before and http_ok(url)
    panel.controls["k1"].value = 5
    assert session.wait_idle().generation > before.generation


def test_a_thousand_rapid_changes_apply_the_last(live):
    panel, session, _, url = live
    start_runs = session.runs
    k1 = panel.controls["k1"]
    for i in range(1000):
        k1.value = 1 + i % 40
    final = session.wait_idle(60)
    assert final.params.k1 == 1 + 999 % 40
    assert session.runs - start_runs < 200                                 # debounced, not 1,000 runs
    assert http_ok(url)
    k1.value = 5
    session.wait_idle()


def test_export_writes_a_readable_rrd_atomically(live):
    _, session, _, _ = live
    session.wait_idle()
    path = session.export()
    assert path.exists() and "/scene/hands" in RrdReader(str(path)).store().summary()
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]
    toml = session.save_params()
    assert "[params]" in toml.read_text()


def test_viewer_process_group_is_gone_after_stop():
    viewer = RerunWebViewer().start()
    pid = viewer.proc.pid
    viewer.stop()
    time.sleep(0.2)
    assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()




def test_browser_moves_a_slider_and_sees_the_results_change():
    with panel_in_browser(CLIP_L, height=1100) as (page, app):
        session = app.session
        page.get_by_text("INCORRECT").wait_for(timeout=30_000)
        assert page.get_by_text("LH_P1 bowl Pour pot").first.is_visible()
        row = page.get_by_text("tool_object_threshold", exact=True).locator("xpath=ancestor::div[3]")
        row.get_by_role("slider").press("Home")                      # slide to 0
        page.get_by_text("removed LH_P1 bowl Pour pot").wait_for(timeout=30_000)
        assert page.get_by_text("INCORRECT").count() == 0
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "tune-panel.png"), full_page=True)
        assert session.wait_idle().params.tool_object_threshold == 0.0


def test_the_fit_button_adds_the_fitted_settings_as_a_preset(live):
    pytest.importorskip("optuna")
    from pipeline import Params
    panel, session, _, _ = live
    panel.fitter.trials, panel.fitter.folds = 4, 2
    panel._report(panel.fit)
    assert "fitting to 12 clips" in panel.status.content
    panel._report(panel.fit)                                             # one at a time
    assert "already running" in panel.status.content
    deadline = time.monotonic() + 240
    while "added to the presets" not in panel.status.content and time.monotonic() < deadline:
        assert "fit failed" not in panel.status.content, panel.status.content
        time.sleep(0.5)
    assert "**fit #1** added to the presets" in panel.status.content and "held out" in panel.status.content
    assert panel.preset.options[-1] == "fit #1"
    fitted = panel.presets["fit #1"]
    panel.preset.value = "fit #1"                                          # fires on_update, as the GUI would
    assert session.wait_idle().params == fitted
    assert (session.export_dir.glob("fit-*/params.toml"))
    panel.preset.value = "paper"
    assert session.wait_idle().params == Params()
