"""Where a batch's workers run: a local process pool, or Ray actors.

Both engines take the same ``Task`` list and yield the same events, in
whatever order inputs finish: ``Outcome`` when an input is done, ``Frames``
while a worker is detecting. The driver orders the results itself, so which
engine ran them does not change any output.

Stopping (Ctrl-C, SIGTERM): ``close(interrupted=True)`` asks the running
inputs to stop (pool workers get SIGTERM, Ray tasks are cancelled), which
unwinds their atomic writes (temporary files removed), then ends the workers.
"""

from __future__ import annotations

import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Protocol

from .work import Outcome, Task, Worker, WorkerConfig

POLL_S = 0.2
STOP_GRACE_S = 5.0


@dataclass(frozen=True)
class Frames:
    """Frames detected so far in input ``index``."""

    index: int
    done: int


class Engine(Protocol):
    name: str
    workers: int

    def run(self, tasks: list[Task]) -> Iterator[Outcome | Frames]: ...

    def close(self, interrupted: bool = False) -> None: ...


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


# --- local: a process pool -------------------------------------------------------------

_worker: Worker | None = None
_busy = False


class _Stop(BaseException):
    """SIGTERM inside a busy pool worker: unwind (atomic writes clean up), then exit."""


def _on_sigterm(signum, frame):
    if _busy:
        raise _Stop()
    os._exit(128 + signum)


def _init_pool_worker(config: WorkerConfig, frames) -> None:
    global _worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the driver decides
    signal.signal(signal.SIGTERM, _on_sigterm)
    _worker = Worker(config, report=lambda index, done: frames.put((index, done)))


def _process_in_pool(task: Task) -> Outcome:
    global _busy
    _busy = True
    try:
        return _worker.process(task)
    except _Stop:
        os._exit(128 + signal.SIGTERM)
    finally:
        _busy = False


class LocalEngine:
    """``concurrent.futures.ProcessPoolExecutor``, one worker per core by default.
    Workers are *spawned*: forking a process whose onnxruntime/OpenCV thread
    pools already run is not safe."""

    name = "local"

    def __init__(self, config: WorkerConfig, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        self.workers = workers
        ctx = multiprocessing.get_context("spawn")
        self.frames = ctx.Queue()
        self.pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_pool_worker,
                                        initargs=(config, self.frames))

    def run(self, tasks: list[Task]) -> Iterator[Outcome | Frames]:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool
        pending = {self.pool.submit(_process_in_pool, t): t for t in tasks}
        while pending:
            done, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            yield from self._drain_frames()
            for future in done:
                task = pending.pop(future)
                try:
                    yield future.result()
                except BrokenProcessPool as exc:
                    yield Outcome(task.index, "failed",
                                  error=f"{task.input}: the worker process died ({exc or 'killed'})")

    def _drain_frames(self) -> Iterator[Frames]:
        import queue
        while True:
            try:
                index, done = self.frames.get_nowait()
            except queue.Empty:
                return
            yield Frames(index, done)

    def close(self, interrupted: bool = False) -> None:
        if interrupted:
            # ProcessPoolExecutor has no public way to stop running work (3.14 adds one)
            processes = list(getattr(self.pool, "_processes", {}).values())
            for p in processes:
                if p.is_alive():
                    p.terminate()
            for p in processes:
                p.join(STOP_GRACE_S)
                if p.is_alive():
                    p.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.frames.close()


# --- Ray: actors holding their models ------------------------------------------------------

class RayWorker:
    """A Ray actor: one ``Worker`` (models loaded once), fed one task at a time."""

    def __init__(self, config: WorkerConfig, board):
        self.worker = Worker(config, report=lambda index, done: board.report.remote(index, done))

    def process(self, task: Task) -> Outcome:
        return self.worker.process(task)


class FrameBoard:
    """A Ray actor collecting the workers' frame counts for the driver's progress bar."""

    def __init__(self):
        self.frames: dict[int, int] = {}

    def report(self, index: int, done: int) -> None:
        self.frames[index] = max(done, self.frames.get(index, 0))

    def take(self) -> dict[int, int]:
        out, self.frames = self.frames, {}
        return out


def code_root() -> str:
    """The folder this collabviz is imported from: workers of a Ray instance
    started here import the same code (a cluster's nodes have collabviz installed)."""
    return str(Path(__file__).resolve().parent.parent.parent)


def reachable(address: str, timeout: float = 5.0) -> None:
    """A ``host:port`` that accepts no connection is one line now, not Ray's
    minutes of retries; other forms (``auto``, ``ray://``) are left to Ray."""
    import socket
    from ..errors import UserError
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "/" in address:
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise UserError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
                        f"start one with `ray start --head`") from None


class RayEngine:
    """``--address`` joins a running cluster (``ray start --head`` prints it);
    without, a local Ray instance is started on 127.0.0.1 and stopped at the end.
    Each worker is an actor reserving ``threads`` CPUs (the per-task CPU request)."""

    name = "ray"

    def __init__(self, config: WorkerConfig, workers: int | None, address: str | None, threads: int,
                 most: int | None = None):
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports over the network
        if not address:
            # Ray's single-machine mode: every Ray service binds 127.0.0.1 and the node's
            # address is not probed through an outside host (read when ray is imported)
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        try:
            import ray
        except ImportError:
            from ..errors import UserError
            raise UserError("--engine ray needs Ray: pip install 'collabviz[ray]'") from None
        self.ray = ray
        env = {"env_vars": {"PYTHONPATH": os.pathsep.join(
            p for p in (code_root(), os.environ.get("PYTHONPATH")) if p)}}
        common = dict(include_dashboard=False, runtime_env=env, logging_level="warning",
                      configure_logging=True, log_to_driver=True)
        if address:
            reachable(address)
            ray.init(address=address, **common)
        else:
            ray.init(num_cpus=max(cores(), (workers or 1) * threads), **common)
        self.started = not address
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers or max(1, cpus // threads), most or cpus)  # no idle actors
        if self.workers * threads > cpus:
            print(f"collabviz: warning: {self.workers} workers × {threads} CPUs exceeds the cluster's "
                  f"{cpus} CPUs; some workers will wait for others", file=sys.stderr)
        self.board = ray.remote(num_cpus=0)(FrameBoard).remote()
        self.config = config
        self._actor = ray.remote(RayWorker).options(num_cpus=threads)
        self.actors = [self._actor.remote(config, self.board) for _ in range(self.workers)]
        self.inflight: dict = {}

    def run(self, tasks: list[Task]) -> Iterator[Outcome | Frames]:
        ray = self.ray
        queue = list(reversed(tasks))
        idle = list(self.actors)
        while queue or self.inflight:
            while queue and idle:
                actor, task = idle.pop(), queue.pop()
                self.inflight[actor.process.remote(task)] = (actor, task)
            done, _ = ray.wait(list(self.inflight), num_returns=1, timeout=POLL_S)
            for index, frames in ray.get(self.board.take.remote()).items():
                yield Frames(index, frames)
            for ref in done:
                actor, task = self.inflight.pop(ref)
                try:
                    outcome = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                    outcome = Outcome(task.index, "failed", error=f"{task.input}: Ray worker failed: {first}")
                    if isinstance(exc, ray.exceptions.RayActorError):  # died: a new one takes its place
                        self.actors.remove(actor)
                        actor = self._actor.remote(self.config, self.board)
                        self.actors.append(actor)
                idle.append(actor)
                yield outcome

    def close(self, interrupted: bool = False) -> None:
        ray = self.ray
        try:
            if interrupted and self.inflight:
                for ref in self.inflight:
                    ray.cancel(ref)  # KeyboardInterrupt inside the task: atomic writes unwind
                ray.wait(list(self.inflight), num_returns=len(self.inflight), timeout=STOP_GRACE_S)
            for actor in self.actors:
                ray.kill(actor)
            ray.kill(self.board)
        finally:
            ray.shutdown()
