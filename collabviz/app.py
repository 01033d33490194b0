"""``collabviz tune``'s running parts as one object: viewer, panel server, session,
panel, bands and page, started in order and stopped in reverse by one ``ExitStack``.

Each part is registered for its teardown the moment it has started, so a start
that fails part-way (a port taken, a viewer that does not come up, a bad clip)
stops exactly what had started, in reverse, and raises: no viewer child process,
band worker or thread is left behind. ``App.close`` runs the same stack: the
teardown is written once.

The order is chosen for the teardown: the page and the bands go first (they
call into the session from their own threads), then the panel's fit runner,
then the session's worker (which calls into the panel's GUI), then the viser
server it draws on, last the viewer the session sends to.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .access import Access
from .clip import open_clip
from .samples import DEMO_CLIP, bundled_clips

if TYPE_CHECKING:
    from .bands import BandsPanel
    from .panel import Panel
    from .session import TuningSession
    from .viewer import RerunWebViewer
    from .window import WindowServer


def clip_choices(clip: Path | None) -> dict[str, Path]:
    clips = bundled_clips()
    if clip is not None:
        clips[clip_name(clip)] = clip
    return clips


def clip_name(clip: Path) -> str:
    return clip.name if clip.is_dir() else clip.stem


def panel_gate(access: Access):
    """viser's requests through ``access``: its page and scripts need the right Host; its
    WebSocket (which changes parameters and writes files) the secret and the page's own origin."""
    def gate(target: str, headers: dict[str, str], websocket: bool):
        refusal = access.refusal(host=headers.get("host"), origin=headers.get("origin"), target=target,
                                 needs_token=websocket, changes_state=websocket)
        return None if refusal is None else (refusal.status, refusal.reason)
    return gate


@dataclass
class App:
    """Everything ``start`` started; ``close()`` stops it all, in reverse (idempotent)."""

    access: Access
    host: str
    server: Any                      # viser.ViserServer: the panel's
    session: TuningSession
    panel: Panel
    bands: BandsPanel
    viewer: RerunWebViewer | None
    page: WindowServer | None        # None: the panel alone (``with_page=False``)
    _stack: ExitStack

    @property
    def panel_url(self) -> str:
        return self.access.panel_url(self.host, self.server.get_port())

    @property
    def url(self) -> str:
        """The address to open (it carries the secret): the window, or the panel alone."""
        return self.page.url if self.page is not None else self.panel_url

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> "App":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start(clip: Path | None, host: str = "127.0.0.1", port: int = 8080, with_viewer: bool = True,
          with_page: bool = True, detector_args=None, access: Access | None = None) -> App:
    """Viewer, session, viser panel and the window's page (on ``port``; the panel then on a
    free port), all answering only ``access``'s secret (a new one when not given: ``App.url``
    has it). ``with_page=False``: the panel alone, on ``port``."""
    from .bands import add_bands
    from .compat.viser import guarded_server
    from .panel import Panel
    from .session import TuningSession
    from .viewer import RerunWebViewer, free_port
    from .window import Window, WindowServer
    clips = clip_choices(clip)
    if not clips:
        from .errors import UserError
        raise UserError("no clips to tune: give a clip directory or detections file")
    first = clip_name(clip) if clip is not None else DEMO_CLIP
    if first not in clips:
        first = sorted(clips)[0]
    opened = open_clip(clips[first], detector_args)  # fail fast (or detect a video once) before any server starts
    access = access or Access.new(host)
    frames = opened.detections.num_frames   # the viewer's memory is sized from the clip the panel opens with
    video_bytes = opened.video.stat().st_size if opened.video is not None else 0  # its asset: the file's bytes
    with ExitStack() as stack:
        viewer = stack.enter_context(RerunWebViewer.for_clip(frames, video_bytes, host=host)) if with_viewer else None
        server = guarded_server(host, free_port(host) if with_page else port, panel_gate(access))
        stack.callback(server.stop)
        session = TuningSession(clips, viewer.grpc_url if viewer else None,
                                **({"recording_budget": viewer.recording_budget} if viewer else {}))
        stack.callback(session.close)
        panel = Panel(server, session, first, viewer.web_url if viewer else None)
        stack.callback(panel.close)
        bands = add_bands(server.gui, panel.controls, panel.clip, session)  # in their own process
        stack.callback(bands.close)
        session.on_outcome = panel.show
        session.on_progress = panel.progress
        page = None
        if with_page:
            window = Window(access.panel_url(host, server.get_port()), viewer.grpc_url if viewer else None,
                            f"http://{host}:{viewer.web_port}" if viewer else None)
            page = WindowServer(window, host, port, access).start()
            stack.callback(page.stop)
            panel.attach(window)
        panel.changed()
        app = App(access, host, server, session, panel, bands, viewer, page, stack.pop_all())
    return app
