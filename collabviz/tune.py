"""``collabviz tune CLIP`` / ``collabviz demo``: tune parameters live.

A viser panel (127.0.0.1) with one control per ``pipeline.Params`` field,
generated from the dataclass, and the Rerun web viewer beside it (a child
process, also on 127.0.0.1), in one window (``window.py``). Every change re-runs the pipeline from cached
detections and sends a *new* recording to the viewer.

This module is the command only: its arguments, the address check, and waiting
for Ctrl-C. ``app.start`` starts the parts (``session.TuningSession`` holds the
state and the worker thread; ``panel.Panel`` is the GUI) and ``App.close`` stops them.
"""

from __future__ import annotations

import time
from pathlib import Path

from .access import Access, is_loopback, open_in_browser
from .samples import DEMO_CLIP, resolve, sample_clips_dir

SAMPLE_CLIPS = sample_clips_dir() or Path(__file__).resolve().parent.parent / "sample_clips"


def add_commands(sub) -> None:
    for name, help_text in (("tune", "a live tuning panel (viser) with the Rerun viewer beside it"),
                            ("demo", "the tuning panel on sample clip (l), the bowl that only looks held")):
        p = sub.add_parser(name, help=help_text)
        if name == "tune":
            p.add_argument("clip", help="a clip directory, detections file, or video (its cached detections)")
        p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1; "
                       "any other needs --allow-remote)")
        p.add_argument("--allow-remote", action="store_true",
                       help="allow a --host other than loopback: anyone who has the printed address (it "
                            "carries this run's secret) can use the panel, whose buttons write files; the "
                            "Rerun viewer's data port has no secret")
        p.add_argument("--port", default="8080", help="panel port, 1-65535 (default 8080)")
        p.add_argument("--no-browser", action="store_true", help="do not open a browser")
        if name == "tune":
            from .detect_cli import add_detector_arguments
            add_detector_arguments(p)
        p.set_defaults(handler=cmd_tune)


def _stop_on_sigterm() -> None:
    import signal

    def interrupt(*_):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)


def checked_address(host: str, port: str, allow_remote: bool) -> tuple[str, int]:
    """The address to serve on, or UserError before anything starts."""
    from .errors import UserError, warn
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 1 <= number <= 65535:
        raise UserError(f"--port {port}: expected a port number from 1 to 65535")
    if not is_loopback(host):
        if not allow_remote:
            raise UserError(f"--host {host}: not a loopback address; the panel's buttons write files, so "
                            f"serving it to other machines needs --allow-remote")
        warn(f"SERVING ON {host}: anyone with the printed address (it carries this run's secret) can change "
             f"parameters and write export files through the panel; anyone who can reach this machine "
             f"can read the Rerun viewer's data port")
    if not port_free(host, number):
        raise UserError(f"--port {number}: {host}:{number} is in use or cannot be bound; choose another port")
    return host, number


def port_free(host: str, port: int) -> bool:
    """Whether a server could listen on ``host:port`` now (viser would otherwise
    quietly move to another port than the one asked for)."""
    import socket
    try:
        infos = socket.getaddrinfo(host.strip("[]"), port, type=socket.SOCK_STREAM)
    except OSError:
        return False
    for family, kind, proto, _, address in infos[:1]:
        with socket.socket(family, kind, proto) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(address)
            except OSError:
                return False
    return True


def cmd_tune(args) -> int:
    _stop_on_sigterm()
    host, port = checked_address(args.host, args.port, args.allow_remote)
    from .app import start
    clip = resolve(args.clip) if getattr(args, "clip", None) else SAMPLE_CLIPS / DEMO_CLIP
    running = start(clip, host=host, port=port, access=Access.new(host, args.allow_remote),
                    detector_args=args if getattr(args, "clip", None) else None)
    print(f"collabviz: open {running.url}", flush=True)
    print("(the address carries this run's secret; Ctrl-C stops the panel and the viewer)", flush=True)
    if not args.no_browser:
        open_in_browser(running.url)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        running.close()
    return 0
