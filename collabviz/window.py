"""One window: the Rerun viewer, the sentences with their evidence, and the tuning panel.

``collabviz tune`` serves this page on 127.0.0.1 (stdlib ``http.server`` in a
thread). It places side by side, with draggable dividers:

* the Rerun web viewer, started in the page from the viewer's own JS and wasm
  (proxied from the ``rerun --serve-web`` child, so always the version of the
  server; nothing from outside the machine) and driven through its Viewer
  Control API: choosing a sentence moves the viewer's time cursor;
* the results: every sentence a button (a scrollable list, usable with
  hundreds), wrong ones marked, missing ones with their nearest miss, the
  chosen sentence's chain of evidence and tree (``pipeline.explain``);
  previous/next sentence and previous/next frame where a link was made or
  dropped;
* the viser panel (one control per ``Params`` field) in an iframe.

The page learns of new runs and of focus changes through server-sent events;
every choice goes through ``Window.focus`` so the viser panel, the page and
the viewer agree.
"""

from __future__ import annotations

import json
import queue
import socket
import threading
import urllib.request
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline import markup
from pipeline.explain import Explanation, explain, link_changes, markdown, miss_markdown

from .access import TOKEN_HEADER, Access

if TYPE_CHECKING:
    from .session import Outcome

STATIC = Path(__file__).resolve().parent / "static"
VIEWER_ASSETS = ("re_viewer.js", "re_viewer_bg.wasm")


@dataclass(frozen=True)
class Focus:
    generation: int
    sentence: int | None      # 1-based index into the run's sentences
    missing: int | None       # 1-based index into the missing sentences
    frame: int | None
    html: str
    markdown: str
    tokens: tuple[str, ...] = ()   # the chosen sentence's, to find it again in the next run

    def to_dict(self) -> dict[str, Any]:
        return {"generation": self.generation, "sentence": self.sentence, "missing": self.missing,
                "frame": self.frame, "html": self.html}


class Window:
    """The page's state: the newest outcome, its explanation, the focus; and the listeners."""

    def __init__(self, panel_url: str, grpc_url: str | None = None, viewer_web: str | None = None):
        self.panel_url, self.grpc_url, self.viewer_web = panel_url, grpc_url, viewer_web
        self.outcome: Outcome | None = None
        self.explanation: Explanation | None = None
        self.current: Focus | None = None
        self._lock = threading.Lock()
        self._listeners: list[queue.Queue] = []
        self.on_focus: list = []          # callables(Focus): the viser panel shows the explanation too
        self._assets: dict[str, bytes] = {}
        self._newest = 0

    # --- state ---------------------------------------------------------------
    def show(self, outcome: Outcome) -> None:
        """A new run: explained in a thread of its own (the session's worker goes on with the
        next change), then shown; a run overtaken meanwhile is dropped."""
        with self._lock:
            self._newest = outcome.generation
        threading.Thread(target=self._explain, args=(outcome,), name="collabviz-explain", daemon=True).start()

    def _explain(self, outcome: Outcome) -> None:
        truth = outcome.truth
        expl = explain(outcome.result, truth.missing if truth else (), truth.extra if truth else ())
        with self._lock:
            if outcome.generation != self._newest:
                return
            previous = self.current
            self.outcome, self.explanation = outcome, expl
            self.current = None
        self._broadcast("results", {"generation": outcome.generation})
        if previous is not None and previous.tokens:
            same = [s.index for s in expl.sentences if s.tokens == previous.tokens]
            if same:
                self.focus({"sentence": same[0]})

    def state(self) -> dict[str, Any]:
        with self._lock:
            outcome, expl, current = self.outcome, self.explanation, self.current
        if outcome is None or expl is None:
            return {"generation": 0, "header_html": "<p>running…</p>", "sentences": [], "missing": [],
                    "focus": None}
        from .views.style import sentence_colour
        people = [s.hands[0].person for s in outcome.result.sentences]
        return {
            "generation": outcome.generation,
            "header_html": header_html(outcome),
            "sentences": [{"index": s.index, "text": s.text, "start": s.start, "end": s.end, "wrong": s.wrong,
                           "colour": "#%02x%02x%02x" % sentence_colour(people[s.index - 1], s.wrong)}
                          for s in expl.sentences],
            "missing": [{"index": i, "text": m.text, "stage": m.stage} for i, m in enumerate(expl.missing, 1)],
            "focus": current.to_dict() if current else None,
        }

    def focus(self, request: dict[str, Any]) -> Focus | None:
        """Choose a sentence (``{"sentence": n}``), a missing one (``{"missing": n}``), or step:
        ``{"step": "next-sentence" | "previous-sentence" | "next-change" | "previous-change",
        "frame": the viewer's current frame (optional)}``."""
        with self._lock:
            outcome, expl, current = self.outcome, self.explanation, self.current
        if outcome is None or expl is None:
            return None
        n_sent = len(expl.sentences)
        frame_now = request.get("frame", current.frame if current else None)
        frame_now = None if frame_now is None else whole(frame_now, "frame")
        sentence = missing = frame = None
        step = request.get("step")
        if "sentence" in request:
            sentence = whole(request["sentence"], "sentence")
        elif "missing" in request:
            missing = whole(request["missing"], "missing")
        elif step in ("next-sentence", "previous-sentence"):
            if not n_sent:
                return None
            at = current.sentence if current and current.sentence else 0
            sentence = (at % n_sent) + 1 if step == "next-sentence" else ((at - 2) % n_sent) + 1
        elif step in ("next-change", "previous-change"):
            changes = expl.change_frames.tolist()
            if not changes:
                return None
            now = -1 if frame_now is None else int(frame_now)
            later = [f for f in changes if f > now] if step == "next-change" else [f for f in changes if f < now]
            if not later:
                return current
            frame = later[0] if step == "next-change" else later[-1]
            # the cursor moves, the choice stays: the user chose that sentence, not this frame
            sentence = current.sentence if current else None
            missing = current.missing if current and sentence is None else None
        else:
            raise ValueError(f"unknown focus request {request!r}")
        if sentence is not None and not 1 <= sentence <= n_sent:
            raise ValueError(f"no sentence {sentence} (the run has {n_sent})")
        if missing is not None and not 1 <= missing <= len(expl.missing):
            raise ValueError(f"no missing sentence {missing}")
        stepped = frame is not None   # a link-change step: the frame's changes lead the evidence
        if sentence is not None:
            s = expl.sentences[sentence - 1]
            frame = s.start if frame is None else frame
            md = markdown(s)
            body = explanation_html(s, outcome.result.sentences[sentence - 1])
        elif missing is not None:
            m = expl.missing[missing - 1]
            frame = (m.frames[0] if m.frames else None) if frame is None else frame
            md, body = miss_markdown(m), miss_html(m)
        else:
            md, body = "", ""
        if stepped:
            changes = link_changes(outcome.result, frame)
            md = "\n".join([f"frame {frame}: " + markup.text("; ".join(changes)), "", md]).strip()
            body = change_html(frame, changes) + body
        tokens = expl.sentences[sentence - 1].tokens if sentence is not None else ()
        chosen = Focus(outcome.generation, sentence, missing, frame, body, md, tokens)
        with self._lock:
            if self.outcome is not outcome:   # a newer run arrived meanwhile: its list is shown instead
                return None
            self.current = chosen
        for listener in list(self.on_focus):
            listener(chosen)
        self._broadcast("focus", chosen.to_dict())
        return chosen

    def highlight(self, store_id: str, generation: int, sentence: int) -> bool:
        """Draw sentence ``sentence``'s hands and objects in the viewer's recording ``store_id``
        (as the viewer names it: ``Recording:<app>:<recording id>``), a stream of its own."""
        with self._lock:
            outcome = self.outcome
        kind, _, rest = store_id.partition(":")
        app, _, recording_id = rest.partition(":")
        if (outcome is None or outcome.generation != generation or self.grpc_url is None
                or kind != "Recording" or not recording_id or not 1 <= sentence <= len(outcome.result.sentences)):
            return False
        import rerun as rr
        from .views.focus import log_focus
        rec = rr.RecordingStream(app, recording_id=recording_id, send_properties=False)
        rec.set_log_time_enabled(False)
        rec.connect_grpc(self.grpc_url)
        try:
            log_focus(rec, outcome.result, sentence)
            rec.flush(timeout_sec=10)
        finally:
            rec.disconnect()
        return True

    # --- events ----------------------------------------------------------------
    def subscribe(self) -> queue.Queue:
        q: queue.Queue = queue.Queue()
        with self._lock:
            self._listeners.append(q)
        return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            if q in self._listeners:
                self._listeners.remove(q)

    def _broadcast(self, event: str, data: dict) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for q in listeners:
            q.put((event, data))

    # --- the viewer's files ----------------------------------------------------
    def viewer_asset(self, name: str) -> bytes:
        """The web viewer's JS/wasm, fetched once from the rerun child on loopback."""
        if name not in self._assets:
            if self.viewer_web is None:
                raise FileNotFoundError(name)
            with urllib.request.urlopen(f"{self.viewer_web}/{name}", timeout=30) as r:
                self._assets[name] = r.read()
        return self._assets[name]


# --- HTML fragments --------------------------------------------------------------

def header_html(outcome: Outcome) -> str:
    r, truth = outcome.result, outcome.truth
    parts = []
    if truth is not None:
        mark = "<b style='color:#1e7b34'>correct</b>" if truth.correct else "<b style='color:#b3261e'>INCORRECT</b>"
        parts.append(f"<p>{mark} against truth.json — {markup.text(truth.caption)}</p>")
    parts.append(f"<p>{markup.text(outcome.clip)}, run #{outcome.generation}: {len(r.sentences)} sentence(s); "
                 "choose one to see its frames and evidence</p>")
    return "".join(parts)


def explanation_html(expl, sentence) -> str:
    rows = []
    for e in expl.evidence:
        cls = "pass" if e.passed else "fail"
        frames = f"{e.frames[0]}–{e.frames[1]}" if e.frames else ""
        rows.append(f"<tr class='{cls}'><td>{'✓' if e.passed else '✗'} {markup.text(e.stage)}</td>"
                    f"<td>{frames}</td><td>{markup.text(e.detail)}</td></tr>")
    out = [f"<h3>[{expl.index}] {markup.html_code(expl.text)}</h3>",
           f"<p>frames {expl.start}–{expl.end}{' — <b>not in the truth</b>' if expl.wrong else ''}</p>"]
    if expl.cause:
        out.append(f"<div class='cause'>{markup.text(expl.cause)}</div>")
    out.append("<table><tr><th>stage</th><th>frames</th><th>evidence</th></tr>" + "".join(rows) + "</table>")
    if sentence.parse is not None:
        out.append(f"<p><b>tree</b> ({markup.text(sentence.parse.grammar)}, log p = {sentence.parse.log_prob:.3f})</p>"
                   f"<pre>{markup.text(_pretty_tree(sentence.parse.tree) or sentence.parse.bracketed, keep_lines=True)}</pre>")
        out.append("<p><b>commands</b></p><pre>" + markup.text("\n".join(sentence.parse.commands), keep_lines=True) + "</pre>")
    return "".join(out)


def _pretty_tree(tree) -> str:
    try:
        return tree.pformat(margin=60)
    except AttributeError:
        return ""


def change_html(frame: int, changes: list[str]) -> str:
    items = "".join(f"<li>{markup.text(c)}</li>" for c in changes)
    return f"<div class='change'><b>frame {frame}</b>: a link was made or dropped<ul>{items}</ul></div>"


def miss_html(m) -> str:
    where = f" (frames {m.frames[0]}–{m.frames[1]})" if m.frames else ""
    return (f"<h3>missing {markup.html_code(m.text)}</h3>"
            f"<p>rejected at <b>{markup.text(m.stage)}</b>{where}:</p><div class='cause'>{markup.text(m.detail)}</div>")


# --- the HTTP server -------------------------------------------------------------

#: served without the secret: the page's static shell, the same for every run (no state in it)
PUBLIC = frozenset({"/", "/index.html", "/window.js"})
#: the largest request body accepted (a focus or highlight request is ~100 bytes)
MAX_BODY = 64 * 1024
#: requests served at once; one over it is answered 503 and closed, so idle
#: sockets cannot use up the process's files and lock out page and panel
MAX_CONNECTIONS = 64
#: of which event streams (each holds its connection for as long as the page is open)
MAX_EVENT_STREAMS = 16
#: seconds a connection may stay silent (a request line, headers, a body, keep-alive)
REQUEST_TIMEOUT = 15.0
#: seconds from a request's first byte to its answer starting: a client that drips its
#: headers a byte at a time, each within the timeout, is cut off here
REQUEST_DEADLINE = 30.0


class BadRequest(ValueError):
    pass


def _no_constants(name: str):
    raise BadRequest(f"{name} is not a number JSON allows")


def whole(value: Any, name: str) -> int:
    """A request's index or frame: a JSON integer (not true, 1.5 or "1")."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise BadRequest(f"{name}: expected a whole number, got {value!r}"[:200])
    return value


def request_json(raw: bytes) -> dict[str, Any]:
    """A request body: a JSON object, strict (no NaN/Infinity); anything else is a BadRequest."""
    try:
        value = json.loads(raw or b"{}", parse_constant=_no_constants)
    except (ValueError, RecursionError) as exc:
        raise BadRequest(f"the body is not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise BadRequest("the body must be a JSON object")
    return value


class _Handler(BaseHTTPRequestHandler):
    window: Window  # set on the subclass
    access: Access  # likewise
    protocol_version = "HTTP/1.1"
    timeout = REQUEST_TIMEOUT
    deadline = REQUEST_DEADLINE
    _timer: threading.Timer | None = None

    def log_message(self, *_args) -> None:  # quiet
        pass

    def handle_one_request(self) -> None:
        """One request, cut off if it is not read (line, headers, body) within ``deadline``."""
        self._timer = threading.Timer(self.deadline, self._cut_off)
        self._timer.daemon = True
        self._timer.start()
        try:
            super().handle_one_request()
        finally:
            self._timer.cancel()

    def _cut_off(self) -> None:
        try:
            self.connection.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass

    def send_response(self, code: int, message: str | None = None) -> None:
        if self._timer is not None:   # the request is read: answering (an event stream) may take long
            self._timer.cancel()
        super().send_response(code, message)

    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store" if ctype.startswith(("application/json", "text/html")) else "max-age=3600")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")   # the secret stays out of other sites' logs
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _refused(self, changes_state: bool) -> bool:
        """Answer a request ``access`` refuses (403 and the reason); True when refused. The
        page's static shell needs no secret (its script reads it from the address)."""
        refusal = self.access.refusal(host=self.headers.get("Host"), origin=self.headers.get("Origin"),
                                      target=self.path, header=self.headers.get(TOKEN_HEADER),
                                      needs_token=self.path.split("?", 1)[0] not in PUBLIC,
                                      changes_state=changes_state)
        if refusal is None:
            return False
        self.close_connection = True
        self._send(refusal.status, (refusal.reason + "\n").encode(), "text/plain; charset=utf-8",
                   {"Connection": "close"})
        return True

    def do_GET(self) -> None:  # noqa: N802
        if self._refused(changes_state=False):
            return
        path = self.path.split("?", 1)[0]
        w = self.window
        if path in ("/", "/index.html"):
            self._send(200, (STATIC / "window.html").read_bytes(), "text/html; charset=utf-8")
        elif path == "/window.js":
            self._send(200, (STATIC / "window.js").read_bytes(), "text/javascript; charset=utf-8")
        elif path == "/config.json":
            self._send(200, json.dumps({"panel_url": w.panel_url, "grpc_url": w.grpc_url}).encode(),
                       "application/json")
        elif path == "/state.json":
            self._send(200, json.dumps(w.state()).encode(), "application/json")
        elif path.startswith("/rerun/") and path[len("/rerun/"):] in VIEWER_ASSETS:
            name = path[len("/rerun/"):]
            try:
                body = w.viewer_asset(name)
            except OSError as exc:
                self._send(502, f"the Rerun viewer's {name} is not available: {exc}".encode(), "text/plain")
                return
            self._send(200, body, "application/wasm" if name.endswith(".wasm") else "text/javascript")
        elif path == "/events":
            self._events()
        else:
            self._send(404, b"not found", "text/plain")

    def do_POST(self) -> None:  # noqa: N802
        if self._refused(changes_state=True):
            return
        path = self.path.split("?", 1)[0]
        if path not in ("/focus", "/highlight"):
            self._send(404, b"not found", "text/plain")
            return
        try:
            request = request_json(self._body())
            if path == "/highlight":
                answer = self.window.highlight(str(request["store_id"]), whole(request["generation"], "generation"),
                                               whole(request["sentence"], "sentence"))
            else:
                chosen = self.window.focus(request)
                answer = chosen.to_dict() if chosen else None
        except (ValueError, TypeError, KeyError, OverflowError) as exc:
            self._send(400, json.dumps({"error": str(exc)}).encode(), "application/json")
            return
        self._send(200, json.dumps(answer).encode(), "application/json")

    def _body(self) -> bytes:
        """The request's body: a JSON ``Content-Type``, a ``Content-Length`` from 0 to MAX_BODY."""
        if self.headers.get("Content-Type", "").split(";")[0].strip().lower() != "application/json":
            self.close_connection = True
            raise BadRequest("expected Content-Type: application/json")
        length = self.headers.get("Content-Length", "")
        if not length.isdigit() or int(length) > MAX_BODY:
            self.close_connection = True   # what follows on the connection cannot be found
            raise BadRequest(f"expected a Content-Length from 0 to {MAX_BODY}, got {length!r}")
        return self.rfile.read(int(length))

    def _events(self) -> None:
        if not self.server.streams.acquire(blocking=False):  # type: ignore[attr-defined]
            self.close_connection = True
            self._send(503, b"too many open pages\n", "text/plain", {"Connection": "close"})
            return
        try:
            self._stream_events()
        finally:
            self.server.streams.release()  # type: ignore[attr-defined]

    def _stream_events(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        q = self.window.subscribe()
        try:
            self.wfile.write(b": connected\n\n")
            self.wfile.flush()
            while not self.server.closing:  # type: ignore[attr-defined]
                try:
                    event, data = q.get(timeout=1.0)
                except queue.Empty:
                    self.wfile.write(b": keep-alive\n\n")
                else:
                    self.wfile.write(f"event: {event}\ndata: {json.dumps(data)}\n\n".encode())
                self.wfile.flush()
        except OSError:   # the page went away (broken pipe, reset, a send timed out)
            pass
        finally:
            self.window.unsubscribe(q)
            self.close_connection = True


class _BoundedServer(ThreadingHTTPServer):
    """A thread per connection, at most MAX_CONNECTIONS at once: one more is told 503 and closed."""

    daemon_threads = True
    request_queue_size = 128   # a burst is accepted (and answered 503 past the bound), not left to time out

    def __init__(self, address, handler, max_connections: int = MAX_CONNECTIONS):
        super().__init__(address, handler)
        self.closing = False
        self.slots = threading.BoundedSemaphore(max_connections)
        self.streams = threading.BoundedSemaphore(MAX_EVENT_STREAMS)

    def process_request(self, request, client_address):
        if not self.slots.acquire(blocking=False):
            try:
                request.sendall(b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
            except OSError:
                pass
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self.slots.release()
            raise

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            self.slots.release()


class WindowServer:
    """``Window`` over HTTP on loopback, in a daemon thread; only ``access``'s holder is answered."""

    def __init__(self, window: Window, host: str = "127.0.0.1", port: int = 0, access: Access | None = None,
                 max_connections: int = MAX_CONNECTIONS, timeout: float = REQUEST_TIMEOUT,
                 deadline: float = REQUEST_DEADLINE):
        self.access = access or Access.new(host)
        handler = type("Handler", (_Handler,), {"window": window, "access": self.access, "timeout": timeout,
                                                 "deadline": deadline})
        self.window = window
        self.httpd = _BoundedServer((host, port), handler, max_connections)
        self.host = host
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="collabviz-window", daemon=True)

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def url(self) -> str:
        """The address to open: it carries the secret."""
        return self.access.page_url(self.host, self.port)

    def start(self) -> "WindowServer":
        self._thread.start()
        return self

    def stop(self) -> None:
        self.httpd.closing = True
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=5)
