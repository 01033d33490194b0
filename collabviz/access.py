"""Who may use collabviz's local servers: only the person who started them.

Any web page open in the user's browser can reach 127.0.0.1, and DNS
rebinding makes a foreign page same-origin with a loopback port. So, as
Jupyter does, every run of ``collabviz tune`` makes a secret and prints it in
the one URL to open, and both servers (the window's page, the viser panel's
WebSocket) ask ``Access.refusal`` before they answer:

* ``Host`` must name this machine's loopback (or the ``--host`` given): a
  rebound name (``evil.example:8080``) is refused, which stops DNS rebinding.
  With ``--allow-remote`` any Host is accepted — the secret still guards.
* The secret: ``?token=`` in the URL, or the ``X-Collabviz-Token`` header the
  page's script sends with every request. No cookie: cookies ignore ports, so
  one would reach every other server on 127.0.0.1 the user browses to. The page
  keeps the secret in its tab's ``sessionStorage`` (per origin, per tab). Only
  the page's static shell (its HTML and script, the same for every run) is
  served without it.
* Anything that changes state — a POST, a WebSocket (viser's panel changes
  parameters and writes files) — must come from the page's own origin: the
  ``Origin`` header must be present and equal ``http://`` + ``Host``.

A refusal is an HTTP status and one line saying what to do.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qs, quote, urlsplit

#: the query parameter and the request header that carry the secret
TOKEN_PARAM = "token"
TOKEN_HEADER = "X-Collabviz-Token"


def is_loopback(host: str) -> bool:
    """``localhost``, ``127.0.0.0/8`` or ``::1`` (brackets allowed); a name other than
    localhost is not resolved here, so it is not known to be loopback."""
    host = host.strip().lower()
    if host in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def host_name(host_header: str) -> str:
    """The name part of a ``Host`` header (``[::1]:8080`` → ``[::1]``, ``a:80`` → ``a``)."""
    host_header = host_header.strip().lower()
    if host_header.startswith("["):
        return host_header[:host_header.find("]") + 1] if "]" in host_header else host_header
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


@dataclass(frozen=True)
class Refusal:
    status: int
    reason: str


@dataclass(frozen=True)
class Access:
    """This run's secret and the host names its servers answer to."""

    token: str
    served_host: str = "127.0.0.1"     # what ``--host`` said
    any_host: bool = False             # ``--allow-remote``: every Host header accepted

    @classmethod
    def new(cls, host: str = "127.0.0.1", allow_remote: bool = False) -> "Access":
        return cls(secrets.token_urlsafe(24), host, allow_remote)

    # --- the checks --------------------------------------------------------------
    def host_ok(self, host_header: str | None) -> bool:
        if not host_header:
            return False
        if self.any_host:
            return True
        name = host_name(host_header)
        return is_loopback(name) or name == self.served_host.lower() or name == f"[{self.served_host.lower()}]"

    def token_ok(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(candidate.encode(), self.token.encode())

    @staticmethod
    def same_origin(origin: str | None, host_header: str | None) -> bool:
        return bool(origin and host_header) and origin.strip().lower() == f"http://{host_header.strip().lower()}"

    def refusal(self, *, host: str | None, origin: str | None, target: str, header: str | None = None,
                needs_token: bool = True, changes_state: bool = False) -> Refusal | None:
        """None when the request may go on; else why not. ``target`` is the request's path
        and query; ``header`` its ``X-Collabviz-Token``."""
        if not self.host_ok(host):
            return Refusal(403, f"Host {host!r} is not this machine's loopback address: "
                                "open the address collabviz printed")
        if changes_state and not self.same_origin(origin, host):
            return Refusal(403, f"refused a request from origin {origin!r}: only collabviz's own page may "
                                "change the panel")
        if needs_token and not (self.token_ok(token_in(target)) or self.token_ok(header)):
            return Refusal(403, "this needs the secret in the address collabviz printed "
                                "(…/?token=…); open that address")
        return None

    # --- addresses ---------------------------------------------------------------
    def page_url(self, host: str, port: int) -> str:
        return f"http://{_bracketed(host)}:{port}/?{TOKEN_PARAM}={self.token}"

    def panel_url(self, host: str, port: int) -> str:
        """viser's page, told to open its WebSocket with the secret (viser's ``?websocket=``)."""
        base = f"{_bracketed(host)}:{port}"
        return f"http://{base}/?websocket={quote(f'ws://{base}/?{TOKEN_PARAM}={self.token}', safe='')}"


def open_in_browser(url: str) -> Path:
    """Open ``url`` in the user's browser without putting it on a command line: the
    browser is started with ``xdg-open URL`` or ``firefox URL``, which any user of the
    machine can read in ``/proc/*/cmdline`` — and ``url`` carries the secret. As Jupyter
    does, the browser opens a file only this user can read (mode 0600) that redirects to
    ``url``; it is removed when this process ends. Returns the file."""
    import atexit
    import html
    import os
    import shutil
    import tempfile
    import webbrowser
    folder = tempfile.mkdtemp(prefix="collabviz-open-")   # mode 0700
    page = Path(folder) / "open.html"
    fd = os.open(page, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        target = html.escape(url, quote=True)
        out.write(f'<!doctype html><meta charset="utf-8"><meta http-equiv="refresh" content="0;url={target}">'
                  f'<a href="{target}">collabviz</a>\n')
    atexit.register(shutil.rmtree, folder, True)
    webbrowser.open(page.as_uri())
    return page


def token_in(target: str) -> str | None:
    values = parse_qs(urlsplit(target).query).get(TOKEN_PARAM)
    return values[0] if values else None


def _bracketed(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


__all__ = ["Access", "Refusal", "host_name", "is_loopback", "open_in_browser", "token_in"]
