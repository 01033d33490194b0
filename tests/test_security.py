"""The local servers answer only their user (issue 24): the real page server, the real
viser panel, a real browser. Any web page can reach 127.0.0.1; DNS rebinding makes it
same-origin; so a secret, the Host and the Origin are checked on every request."""

import http.client
import json
import shutil
import socket

import pytest

from collabviz.access import Access
from collabviz.app import start
from collabviz.window import MAX_BODY

from conftest import ROOT, launch_chromium, page_request, playwright_or_skip, window_running

CLIP_L = ROOT / "sample_clips" / "l-not-touching-the-bowl"


@pytest.fixture(scope="module")
def running():
    with window_running(CLIP_L, with_viewer=False) as run:
        yield run


def raw(port: int, method: str, path: str, headers: dict[str, str], body: bytes = b"") -> tuple[int, bytes, dict]:
    """One request with exactly these headers (http.client would add its own Host)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for k, v in headers.items():
        conn.putheader(k, v)
    conn.endheaders(body or None)
    r = conn.getresponse()
    out = r.status, r.read(), dict(r.getheaders())
    conn.close()
    return out


def page_headers(run, **extra):
    port = run.page.port
    return {"Host": f"127.0.0.1:{port}", **extra}


# --- the page server ---------------------------------------------------------------

def test_the_printed_address_carries_a_secret_the_page_sends_back_never_a_cookie(running):
    port, token = running.page.port, running.page.access.token
    assert running.url == f"http://127.0.0.1:{port}/?token={token}" and len(token) >= 32
    status, body, headers = raw(port, "GET", f"/?token={token}", page_headers(running))
    assert status == 200 and "Set-Cookie" not in headers and token.encode() not in body
    assert headers["Referrer-Policy"] == "no-referrer"
    for how in ({"X-Collabviz-Token": token}, None):
        path = "/state.json" if how else f"/state.json?token={token}"
        status, body, _ = raw(port, "GET", path, page_headers(running, **(how or {})))
        assert status == 200 and json.loads(body)["generation"] >= 1
    js = raw(port, "GET", "/window.js", page_headers(running))[1].decode()
    assert "sessionStorage" in js and "X-Collabviz-Token" in js and "document.cookie" not in js


@pytest.mark.parametrize("path", ["/", "/window.js"])
def test_only_the_pages_static_shell_is_served_without_the_secret(running, path):
    from collabviz.window import STATIC
    status, body, _ = raw(running.page.port, "GET", path, page_headers(running))
    shipped = (STATIC / ("window.js" if path.endswith(".js") else "window.html")).read_bytes()
    assert status == 200 and body == shipped          # the files as shipped: no state, no secret in them


@pytest.mark.parametrize("path", ["/state.json", "/config.json", "/events", "/rerun/re_viewer.js", "/nothing"])
def test_without_the_secret_nothing_is_served(running, path):
    port = running.page.port
    for headers in (page_headers(running), page_headers(running, **{"X-Collabviz-Token": "guess"}),
                    page_headers(running, Cookie=f"collabviz-token-{port}={running.page.access.token}")):
        status, body, _ = raw(port, "GET", path, headers)
        assert status == 403 and b"secret" in body
    status, _, _ = raw(port, "GET", path + "?token=wrong", page_headers(running))
    assert status == 403


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8080", "127.0.0.1.evil.example", "", "10.0.0.1"])
def test_a_foreign_host_is_refused_even_with_the_secret(running, host):
    """DNS rebinding: a page at evil.example whose name now points to 127.0.0.1."""
    token = running.page.access.token
    for path in (f"/state.json?token={token}", f"/config.json?token={token}"):
        status, body, _ = raw(running.page.port, "GET", path, {"Host": host} if host else {})
        assert status == 403 and b"Host" in body


def test_posts_from_another_origin_are_refused(running):
    port, token = running.page.port, running.page.access.token
    body = json.dumps({"sentence": 1}).encode()
    for origin in ("http://evil.example", f"http://localhost:{port + 1}", "null", None):
        headers = page_headers(running, **{"Content-Type": "application/json", "Content-Length": str(len(body))})
        if origin:
            headers["Origin"] = origin
        status, _, _ = raw(port, "POST", f"/focus?token={token}", headers, body)
        assert status == 403, origin
    # a cross-site "simple" request (text/plain, no preflight) with the right origin still is no JSON request
    headers = page_headers(running, **{"Content-Type": "text/plain", "Content-Length": str(len(body)),
                                       "Origin": f"http://127.0.0.1:{port}"})
    assert raw(port, "POST", f"/focus?token={token}", headers, body)[0] == 400
    assert json.loads(page_request(running, "focus", {"sentence": 1}))["sentence"] == 1   # the page's own


@pytest.mark.parametrize("body", [b"[1]", b"1", b'"x"', b'{"sentence": Infinity}', b'{"sentence": NaN}',
                                  b"[" * 30_000 + b"]" * 30_000, b"\xff\xfe", b'{"sentence": 1e999}',
                                  b'{"sentence": "1"', b'{"step": [1]}', b'{"sentence": true}'])
def test_bad_bodies_get_400_and_the_server_lives(running, body):
    port, token = running.page.port, running.page.access.token
    headers = page_headers(running, **{"Content-Type": "application/json", "Content-Length": str(len(body)),
                                       "Origin": f"http://127.0.0.1:{port}"})
    status, answer, _ = raw(port, "POST", f"/focus?token={token}", headers, body)
    assert status == 400 and "error" in json.loads(answer) or b"Content-Length" in answer
    assert json.loads(page_request(running, "state.json"))["generation"] >= 1


@pytest.mark.parametrize("length", [str(MAX_BODY + 1), "100000000", "-1", "abc", ""])
def test_a_body_too_large_or_of_no_length_is_refused_unread(running, length):
    port, token = running.page.port, running.page.access.token
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall((f"POST /focus?token={token} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                   f"Origin: http://127.0.0.1:{port}\r\nContent-Type: application/json\r\n"
                   + (f"Content-Length: {length}\r\n" if length else "") + "\r\n").encode())
        answer = s.recv(4096)
    assert answer.startswith(b"HTTP/1.1 400")
    assert json.loads(page_request(running, "state.json"))["generation"] >= 1


def test_idle_connections_cannot_lock_the_page_out():
    """Idle sockets beyond the bound are told 503 and closed at once (the process's files
    stay few), and a silent connection is dropped after the request timeout."""
    from collabviz.window import Window, WindowServer
    page = WindowServer(Window("http://127.0.0.1:9/"), max_connections=8, timeout=1.0).start()
    idle = []
    try:
        for _ in range(40):
            idle.append(socket.create_connection(("127.0.0.1", page.port), timeout=10))
        refused = 0
        for s in idle[8:]:
            s.settimeout(5)
            refused += s.recv(64).startswith(b"HTTP/1.1 503")
        assert refused == 32                       # every one over the bound told so and closed
        for s in idle[:8]:                         # the 8 held ones: dropped after the timeout
            s.settimeout(5)
            assert s.recv(64) == b""
        status, body, _ = raw(page.port, "GET", f"/state.json?token={page.access.token}",
                              {"Host": f"127.0.0.1:{page.port}"})
        assert status == 200 and json.loads(body)["generation"] == 0
    finally:
        for s in idle:
            s.close()
        page.stop()


# --- the viser panel -----------------------------------------------------------------

def viser_port(run) -> int:
    return run.server.get_port()


def ws_connect(port: int, path: str, origin: str | None):
    import viser
    from websockets.sync.client import connect
    return connect(f"ws://127.0.0.1:{port}{path}", subprotocols=[f"viser-v{viser.__version__}"],
                   origin=origin, open_timeout=10)


def test_the_panels_websocket_needs_the_secret_and_its_own_origin(running):
    from websockets.exceptions import InvalidStatus
    port, token = viser_port(running), running.page.access.token
    own = f"http://127.0.0.1:{port}"
    for path, origin in ((f"/?token={token}", "http://evil.example"), (f"/?token={token}", None),
                         ("/", own), ("/?token=guess", own), (f"/?token={token}", f"http://127.0.0.1:{port + 1}")):
        with pytest.raises(InvalidStatus) as refused:
            ws_connect(port, path, origin)
        assert refused.value.response.status_code == 403, (path, origin)
    with ws_connect(port, f"/?token={token}", own) as ws:    # the panel's own page, as the iframe opens it
        assert ws.subprotocol.startswith("viser-v")


def test_the_panels_page_refuses_a_foreign_host(running):
    port = viser_port(running)
    assert raw(port, "GET", "/", {"Host": "evil.example"})[0] == 403
    status, body, _ = raw(port, "GET", "/", {"Host": f"127.0.0.1:{port}"})
    assert status == 200 and b"<html" in body.lower()       # viser's client itself is no secret


def test_the_clip_picker_refuses_a_name_not_in_it(running):
    """A client can send any value for a dropdown (viser does not check it against the options)."""
    panel, session = running.panel, running.session
    before = session.wait_idle()
    panel.clip.value = "../../../etc/evil"
    assert "refused" in panel.status.content and "no clip named" in panel.status.content
    assert session.wait_idle() is before
    panel.clip.value = CLIP_L.name
    session.wait_idle()


def test_exports_are_bounded_per_session(running, tmp_path, monkeypatch):
    import collabviz.session as session_mod
    session = running.session
    monkeypatch.setattr(session_mod, "MAX_WRITES", 2)
    monkeypatch.setattr(session, "export_dir", tmp_path)
    monkeypatch.setattr(session, "writes", {})
    session.wait_idle()
    session.save_params(), session.save_params()
    with pytest.raises(RuntimeError, match="already this session"):
        session.save_params()


def test_a_panel_that_could_not_be_guarded_is_not_served(monkeypatch):
    """Fail closed: a viser that no longer starts its server through websockets' ``serve``
    (the one place compat/viser.py hooks) gets no panel, not an unguarded one."""
    import viser
    import websockets.asyncio.server as ws_server
    import collabviz.compat.viser as compat
    from collabviz.viewer import free_port
    real, original_init = ws_server.serve, viser.ViserServer.__init__

    def changed_viser(self, *args, **kwargs):
        ws_server.serve = real            # starts its server without passing through the hook
        original_init(self, *args, **kwargs)
    monkeypatch.setattr(viser.ViserServer, "__init__", changed_viser)
    with pytest.raises(compat.CompatError, match="refusing"):
        compat.guarded_server("127.0.0.1", free_port(), lambda *a: None)
    assert ws_server.serve is real


# --- what a data file says cannot run in the page ---------------------------------------

# Each sets its frame's title: the page and viser's panel are of different origins (ports),
# so a script can only reach its own frame (and a srcdoc iframe its parent).
PAYLOADS = {
    "label": "a`<iframe srcdoc=\"<script>parent.document.title='XSS label'</script>\"></iframe>`b",
    "label2": "<img src=x onerror=\"document.title='XSS label2'\">",
    "caption": "<img src=x onerror=\"document.title='XSS caption'\">`x`",
    "truth": "`<img src=x onerror=\"document.title='XSS truth'\">`",
    "clip": "c`<img src=x onerror=\"document.title='XSS clip'\">`",
}


def evil_clip(tmp_path):
    """Clip (l) with script in its labels, its truth, its caption and its folder's name."""
    src = CLIP_L
    clip = tmp_path / PAYLOADS["clip"]
    clip.mkdir()
    det = json.loads((src / "detections.json").read_text())
    det["labels"] = [PAYLOADS["label"] if x == "bowl" else PAYLOADS["label2"] if x == "spoon" else x
                     for x in det["labels"]]
    det["clip"]["name"] = PAYLOADS["clip"]
    del det["clip"]["video"]
    (clip / "detections.json").write_text(json.dumps(det))
    truth = json.loads((src / "truth.json").read_text())
    truth.update(clip=PAYLOADS["clip"], caption=PAYLOADS["caption"], failure=PAYLOADS["caption"])
    truth["expected"] = [{"tokens": ["RH_P1", PAYLOADS["truth"], "Stir", "pot"], "actions": ["Stir"]}]
    (clip / "truth.json").write_text(json.dumps(truth))
    return clip


def test_script_in_every_text_field_does_not_run_in_the_real_browser(tmp_path):
    playwright = playwright_or_skip()
    clip = evil_clip(tmp_path)
    run = start(clip, port=0, with_viewer=False, access=Access.new())
    try:
        run.session.export_dir = tmp_path / "exports"
        outcome = run.session.wait_idle(30)
        texts = " ".join(" ".join(s.tokens) for s in outcome.result.sentences)
        assert PAYLOADS["label"] in texts or PAYLOADS["label2"] in texts   # the labels reach the sentences
        with playwright.sync_playwright() as p:
            browser = launch_chromium(p)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(run.url)
            page.locator("button.sentence").first.wait_for(timeout=60_000)
            panel = page.frame_locator("#panel")
            panel.get_by_text("k1", exact=True).wait_for(timeout=120_000)
            for n in range(1, len(outcome.result.sentences) + 1):           # every explanation, page and panel
                page.locator(f"button.sentence[data-index='{n}']").click()
                page.wait_for_timeout(300)
            for button in page.locator("button.sentence.missing").all():
                button.click()
                page.wait_for_timeout(300)
            run.panel.clip.value = PAYLOADS["clip"] + "<b>"                # an error that names the clip
            run.panel._report(run.panel.export)                           # a status naming the file
            page.wait_for_timeout(1500)
            frames = page.frames
            fired = [f.evaluate("() => document.title") for f in frames]
            assert len(frames) >= 2
            shown = page.locator("#results").inner_text()
            assert "<img src=x" in shown or "iframe srcdoc" in shown        # shown as text, not dropped
            page.screenshot(path=str(_artifacts() / "xss-payloads.png"))
            browser.close()
        assert not [title for title in fired if "XSS" in title], fired
    finally:
        run.close()
        shutil.rmtree(tmp_path / "exports", ignore_errors=True)


def _artifacts():
    path = ROOT / "test-artifacts"
    path.mkdir(exist_ok=True)
    return path


def test_the_browser_is_opened_without_the_secret_on_a_command_line(monkeypatch):
    """``xdg-open URL`` shows URL to every user in /proc/*/cmdline: open a private file instead."""
    import os
    import stat
    import webbrowser
    from collabviz.access import open_in_browser
    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda url: opened.append(url))
    url = "http://127.0.0.1:8080/?token=s3cret"
    page = open_in_browser(url)
    assert opened == [page.as_uri()] and "s3cret" not in opened[0]
    assert stat.S_IMODE(os.stat(page).st_mode) == 0o600 and stat.S_IMODE(os.stat(page.parent).st_mode) == 0o700
    assert f'content="0;url={url}"' in page.read_text()


def test_a_request_dripped_a_byte_at_a_time_is_cut_off():
    """Each byte within the silence timeout, the whole never done: the deadline ends it."""
    from collabviz.window import Window, WindowServer
    page = WindowServer(Window("http://127.0.0.1:9/"), timeout=5.0, deadline=1.5).start()
    try:
        with socket.create_connection(("127.0.0.1", page.port), timeout=10) as s:
            start = __import__("time").monotonic()
            closed = False
            for byte in b"GET /state.json HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"x" * 100:
                try:
                    s.sendall(bytes([byte]))
                except OSError:
                    closed = True
                    break
                s.settimeout(0.3)
                try:
                    if s.recv(1) == b"":
                        closed = True
                        break
                except TimeoutError:
                    pass
            assert closed and __import__("time").monotonic() - start < 6
    finally:
        page.stop()
