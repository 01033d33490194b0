"""``collabviz tune CLIP`` / ``collabviz demo``: tune parameters live.

A viser panel (127.0.0.1) with one control per ``pipeline.Params`` field,
generated from the dataclass, and the Rerun web viewer beside it (a child
process, also on 127.0.0.1). Every change re-runs the pipeline from cached
detections and sends a *new* recording to the viewer.

``session.TuningSession`` holds the state and the worker thread;
``panel.Panel`` is the GUI. This module starts and stops them.
"""

from __future__ import annotations

import time
import webbrowser
from pathlib import Path
from typing import Callable

from .clip import open_clip

SAMPLE_CLIPS = Path(__file__).resolve().parent.parent / "sample_clips"
DEMO_CLIP = "l-not-touching-the-bowl"


def clip_choices(clip: Path | None) -> dict[str, Path]:
    clips = {p.name: p for p in sorted(SAMPLE_CLIPS.iterdir()) if (p / "detections.json").exists()} \
        if SAMPLE_CLIPS.is_dir() else {}
    if clip is not None:
        clips[clip_name(clip)] = clip
    return clips


def clip_name(clip: Path) -> str:
    return clip.name if clip.is_dir() else clip.stem


def serve(clip: Path | None, host: str = "127.0.0.1", port: int = 8080, open_browser: bool = True,
          with_viewer: bool = True, ready: Callable[[str], None] | None = None, detector_args=None):
    """Start viewer, session and panel; returns (server, panel, session, viewer). Caller stops them."""
    import viser
    from .panel import Panel
    from .session import TuningSession
    from .viewer import RerunWebViewer
    clips = clip_choices(clip)
    if not clips:
        from .errors import UserError
        raise UserError("no clips to tune: give a clip directory or detections file")
    start = clip_name(clip) if clip is not None else DEMO_CLIP
    if start not in clips:
        start = sorted(clips)[0]
    open_clip(clips[start], detector_args)  # fail fast (or detect a video once) before any server starts
    viewer = RerunWebViewer(host=host).start() if with_viewer else None
    try:
        session = TuningSession(clips, viewer.grpc_url if viewer else None)
        server = viser.ViserServer(host=host, port=port, verbose=False)
        panel = Panel(server, session, start, viewer.web_url if viewer else None)
        session.on_outcome = panel.show
        session.on_progress = panel.progress
        panel.changed()
    except BaseException:
        if viewer:
            viewer.stop()
        raise
    url = f"http://{host}:{server.get_port()}"
    if ready:
        ready(url)
    if open_browser:
        webbrowser.open(url)
    return server, panel, session, viewer


def add_commands(sub) -> None:
    for name, help_text in (("tune", "a live tuning panel (viser) with the Rerun viewer beside it"),
                            ("demo", "the tuning panel on sample clip (l), the bowl that only looks held")):
        p = sub.add_parser(name, help=help_text)
        if name == "tune":
            p.add_argument("clip", help="a clip directory, detections file, or video (its cached detections)")
        p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
        p.add_argument("--port", type=int, default=8080, help="panel port (default 8080)")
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


def cmd_tune(args) -> int:
    _stop_on_sigterm()
    clip = Path(args.clip) if getattr(args, "clip", None) else SAMPLE_CLIPS / DEMO_CLIP
    server, panel, session, viewer = serve(
        clip, host=args.host, port=args.port, open_browser=not args.no_browser,
        ready=lambda url: print(f"collabviz panel: {url}", flush=True),
        detector_args=args if getattr(args, "clip", None) else None)
    if viewer is not None:
        print(f"Rerun viewer:    {viewer.web_url}", flush=True)
    print("Ctrl-C stops the panel and the viewer.", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
        server.stop()
        if viewer is not None:
            viewer.stop()
    return 0
