"""Who may use collabviz's local servers: only the person who started them.

Any web page open in the user's browser can reach 127.0.0.1, and DNS
rebinding makes a foreign page same-origin with a loopback port. So, as
Jupyter does, every run of ``collabviz tune`` makes a secret and prints it in
the one URL to open, and both servers (the window's page, the viser panel's
WebSocket) ask ``Access.refusal`` before they answer:

* ``Host`` must name this machine's loopback (or the ``--host`` given): a
  rebound name (``evil.example:8080``) is refused, which stops DNS rebinding.
  With ``--allow-remote`` any Host is accepted — the secret still guards.
* The secret: ``?token=`` in the URL, or the cookie the page sets from it
  (``HttpOnly``, ``SameSite=Strict``: never sent by another site's request).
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
from http.cookies import CookieError, SimpleCookie
from urllib.parse import parse_qs, quote, urlsplit

#: the query parameter and the cookie's name prefix that carry the secret
TOKEN_PARAM = "token"
COOKIE_PREFIX = "collabviz-token-"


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

    def refusal(self, *, host: str | None, origin: str | None, target: str, cookie: str | None = None,
                port: int | None = None, needs_token: bool = True, changes_state: bool = False) -> Refusal | None:
        """None when the request may go on; else why not. ``target`` is the request's path
        and query; ``cookie`` its Cookie header; ``port`` the server's own (the cookie's name)."""
        if not self.host_ok(host):
            return Refusal(403, f"Host {host!r} is not this machine's loopback address: "
                                "open the address collabviz printed")
        if changes_state and not self.same_origin(origin, host):
            return Refusal(403, f"refused a request from origin {origin!r}: only collabviz's own page may "
                                "change the panel")
        if needs_token and not (self.token_ok(token_in(target)) or self.token_ok(cookie_token(cookie, port))):
            return Refusal(403, "this needs the secret in the address collabviz printed "
                                "(…/?token=…); open that address")
        return None

    # --- addresses ---------------------------------------------------------------
    def cookie_name(self, port: int) -> str:
        return f"{COOKIE_PREFIX}{port}"

    def set_cookie(self, port: int) -> str:
        return f"{self.cookie_name(port)}={self.token}; HttpOnly; SameSite=Strict; Path=/"

    def page_url(self, host: str, port: int) -> str:
        return f"http://{_bracketed(host)}:{port}/?{TOKEN_PARAM}={self.token}"

    def panel_url(self, host: str, port: int) -> str:
        """viser's page, told to open its WebSocket with the secret (viser's ``?websocket=``)."""
        base = f"{_bracketed(host)}:{port}"
        return f"http://{base}/?websocket={quote(f'ws://{base}/?{TOKEN_PARAM}={self.token}', safe='')}"


def token_in(target: str) -> str | None:
    values = parse_qs(urlsplit(target).query).get(TOKEN_PARAM)
    return values[0] if values else None


def cookie_token(cookie: str | None, port: int | None) -> str | None:
    if not cookie or port is None:
        return None
    try:
        jar = SimpleCookie(cookie)
    except CookieError:
        return None
    morsel = jar.get(f"{COOKIE_PREFIX}{port}")
    return morsel.value if morsel else None


def _bracketed(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


__all__ = ["Access", "Refusal", "cookie_token", "host_name", "is_loopback", "token_in"]
