"""The state behind the tuning panel: cached clips, the newest request, the
newest outcome, and one worker thread.

Requests are debounced, the worker always takes the newest, and an outcome
that a newer request has overtaken is dropped, never shown. The GUI
(``panel.py``) only calls ``request`` and shows what ``on_outcome`` hands it.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import pipeline
from pipeline import Params

from .clip import ClipInput, open_clip, verdict

if TYPE_CHECKING:
    from .truth import Verdict


@dataclass(frozen=True)
class Outcome:
    generation: int
    clip: str
    params: Params
    result: pipeline.Result
    truth: Verdict | None
    latency_s: float          # request → recording sent


class TuningSession:
    def __init__(self, clips: dict[str, Path], grpc_url: str | None = None,
                 export_dir: Path = Path("collabviz-exports"), debounce_s: float = 0.03,
                 on_outcome: Callable[[Outcome, Outcome | None], None] | None = None):
        self.clip_paths = clips
        self.grpc_url = grpc_url
        self.export_dir = Path(export_dir)
        self.debounce_s = debounce_s
        self.on_outcome = on_outcome
        self.model = pipeline.ActionModel.default()
        self._clips: dict[str, ClipInput] = {}
        self._lock = threading.Condition()
        self._pending: tuple[int, str, Params, float] | None = None
        self._generation = 0
        self._busy = False
        self._closed = False
        self.latest: Outcome | None = None
        self.runs = 0
        self._worker = threading.Thread(target=self._loop, name="collabviz-tune", daemon=True)
        self._worker.start()

    def clip(self, name: str) -> ClipInput:
        if name not in self._clips:  # detections load once per clip, then every re-run is cached
            self._clips[name] = open_clip(self.clip_paths[name])
        return self._clips[name]

    def request(self, clip: str, params: Params) -> int:
        with self._lock:
            self._generation += 1
            self._pending = (self._generation, clip, params, time.perf_counter())
            self._lock.notify_all()
            return self._generation

    def wait_idle(self, timeout: float = 10.0) -> Outcome | None:
        """Block until every request so far has been run (tests, scripts)."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("the tuning session did not settle")
                self._lock.wait(left)
            return self.latest

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._lock.notify_all()
        self._worker.join(timeout=5)

    def _loop(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                # debounce: let a burst of changes settle, then take the newest
                while True:
                    seen = self._pending[0]
                    self._lock.wait(self.debounce_s)
                    if self._closed:
                        return
                    if self._pending[0] == seen:
                        break
                generation, clip, params, asked = self._pending
                self._pending = None
                self._busy = True
            try:
                outcome = self._run(generation, clip, params, asked)
            except Exception as exc:  # noqa: BLE001 - a failed run is reported, the server lives on
                outcome = exc
            with self._lock:
                self._busy = False
                stale = self._pending is not None  # a newer change is waiting: it wins
                previous = self.latest
                if isinstance(outcome, Outcome) and not stale:
                    self.latest = outcome
                self._lock.notify_all()
            if self.on_outcome is not None and not stale:
                self.on_outcome(outcome, previous)

    def _run(self, generation: int, clip_name: str, params: Params, asked: float) -> Outcome:
        from .recording import blueprint, log_result, new_recording
        clip = self.clip(clip_name)
        result = pipeline.run(clip.detections, params, self.model)
        truth = verdict(clip, result)
        with self._lock:
            overtaken = self._pending is not None  # a newer change waits: its run will send instead
        if self.grpc_url is not None and not overtaken:
            rec = new_recording(f"{clip_name} #{generation}")
            rec.connect_grpc(self.grpc_url, default_blueprint=blueprint(result, truth))
            log_result(rec, result, clip.video, truth)
            rec.flush(timeout_sec=10)
            rec.disconnect()
        self.runs += not overtaken
        return Outcome(generation, clip_name, params, result, truth, time.perf_counter() - asked)

    def export(self) -> Path:
        from .recording import write_rrd
        outcome = self.latest
        if outcome is None:
            raise RuntimeError("nothing has run yet")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.export_dir / f"{outcome.clip}-{stamp}-{outcome.generation}.rrd"
        return write_rrd(outcome.result, path, self.clip(outcome.clip).video, outcome.truth)

    def save_params(self) -> Path:
        outcome = self.latest
        params = outcome.params if outcome else Params()
        path = self.export_dir / "params.toml"
        params.save_toml(path)
        return path
