"""Where a batch's workers run: a local process pool, or Ray actors.

Both engines take the same ``Task`` list and yield the same events, in
whatever order inputs finish: ``Outcome`` when an input is done, ``Frames``
while a worker is detecting. The driver orders the results itself, so which
engine ran them does not change any output.

Stopping (Ctrl-C, SIGTERM): ``close(interrupted=True)`` asks the running
inputs to stop (pool workers get SIGTERM, Ray tasks are cancelled), which
unwinds their atomic writes (temporary files removed), then ends the workers.
A worker that dies on its own (OOM, a native crash, SIGKILL) costs only the
input it held: that input is tried once more in a fresh worker, then failed.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Protocol

from .work import Outcome, Task, Worker, WorkerConfig, one_line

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


# --- local: a pool of spawned processes ------------------------------------------------

_busy = False
RETRIES = 1  # a dead worker's input is tried once more in a fresh worker, then failed


class _Stop(BaseException):
    """SIGTERM inside a busy pool worker: unwind (atomic writes clean up), then exit."""


def _on_sigterm(signum, frame):
    if _busy:
        raise _Stop()
    os._exit(128 + signum)


def _pool_main(config: WorkerConfig, conn, parent: int) -> None:
    """A pool worker: models loaded once, then one task at a time from ``conn``
    (``None`` or end of file: stop), each answered with ("done", Outcome);
    ("frames", index, done) while detecting."""
    global _busy
    from ..viewer import set_death_signal
    # SIGTERM when the driver dies, however it dies (SIGKILL included), so this worker
    # does not run the queue alone; off Linux, the pipe's end of file stops an idle one
    set_death_signal(signal.SIGTERM, parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the driver decides
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        worker = Worker(config, report=lambda index, done: conn.send(("frames", index, done)))
    except Exception as exc:  # noqa: BLE001 - reported to the driver, which stops the batch
        conn.send(("broken", f"a batch worker could not start: {one_line(exc, 'batch')}"))
        return
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        _busy = True
        try:
            outcome = worker.process(task)
        except _Stop:
            os._exit(128 + signal.SIGTERM)
        finally:
            _busy = False
        conn.send(("done", outcome))


def how_it_died(exitcode: int | None) -> str:
    """A dead worker's end in words: the signal (SIGKILL: likely the kernel's OOM killer)."""
    if exitcode is None or exitcode >= 0:
        return f"exit status {exitcode}"
    try:
        name = signal.Signals(-exitcode).name
    except ValueError:
        name = f"signal {-exitcode}"
    return f"killed by {name}" + (" (out of memory?)" if -exitcode == signal.SIGKILL else "")


class _Slot:
    """The driver's handle on one pool worker and the task it is running."""

    def __init__(self, ctx, config: WorkerConfig):
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_pool_main, args=(config, child, os.getpid()), daemon=True,
                                   name="collabviz-batch-worker")
        self.process.start()
        child.close()  # only the worker holds its end: its death is an end of file here
        self.task: Task | None = None

    def stop(self, wait: float) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.process.join(wait)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()


class LocalEngine:
    """A pool of spawned worker processes, one per core by default. Spawned, not
    forked: forking a process whose onnxruntime/OpenCV thread pools already run is
    not safe. The driver hands each worker one task at a time, so it always knows
    which input a worker that died (OOM, a native crash, SIGKILL) was running:
    only that input is retried in a fresh worker, then failed."""

    name = "local"

    def __init__(self, config: WorkerConfig, workers: int):
        import multiprocessing
        self.workers, self.config, self.threads = workers, config, config.threads
        self.ctx = multiprocessing.get_context("spawn")
        self.slots = [_Slot(self.ctx, config) for _ in range(workers)]

    def run(self, tasks: list[Task]) -> Iterator[Outcome | Frames]:
        from collections import deque
        from multiprocessing.connection import wait
        queue, deaths = deque(tasks), {t.index: 0 for t in tasks}
        while queue or any(s.task for s in self.slots):
            for slot in self.slots:
                if slot.task is None and queue:
                    slot.task = queue.popleft()
                    try:
                        slot.conn.send(slot.task)
                    except OSError:  # it died idle: a fresh one takes the task
                        task = slot.task
                        self._replace(slot)
                        slot.task = task
                        slot.conn.send(task)
            busy = [s for s in self.slots if s.task is not None]
            ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy], timeout=POLL_S))
            for slot in busy:
                if slot.conn not in ready and slot.process.sentinel not in ready:
                    continue
                message = self._receive(slot)
                if message is None:  # the worker died: its input only
                    task, slot.task = slot.task, None
                    deaths[task.index] += 1
                    how = how_it_died(slot.process.exitcode)
                    self._replace(slot)
                    if deaths[task.index] <= RETRIES:
                        queue.appendleft(task)
                    else:
                        yield Outcome(task.index, "failed", error=f"{task.input}: the worker process died "
                                      f"on this input {deaths[task.index]} times ({how}); it was not finished")
                elif message[0] == "frames":
                    yield Frames(message[1], message[2])
                elif message[0] == "done":
                    slot.task = None
                    yield message[1]
                else:
                    raise RuntimeError(message[1])

    def _receive(self, slot: _Slot):
        """The worker's next message, or None when it has died (its sentinel fired, or
        its end of the pipe closed, and nothing it sent is left to read)."""
        try:
            if slot.conn.poll():
                return slot.conn.recv()
        except (EOFError, OSError):
            pass
        slot.process.join()
        return None

    def _replace(self, slot: _Slot) -> None:
        slot.conn.close()
        fresh = _Slot(self.ctx, self.config)
        slot.conn, slot.process, slot.task = fresh.conn, fresh.process, None

    def close(self, interrupted: bool = False) -> None:
        if interrupted:  # SIGTERM unwinds a busy worker's atomic writes
            for slot in self.slots:
                if slot.process.is_alive():
                    slot.process.terminate()
        for slot in self.slots:
            slot.stop(STOP_GRACE_S)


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


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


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
            p for p in (code_root(), os.environ.get("PYTHONPATH")) if p),
            # where detection caches go (--cache): the nodes of a running cluster get it from here
            **{k: os.environ[k] for k in ("COLLABVIZ_CACHE", "XDG_CACHE_HOME") if k in os.environ}}}
        common = dict(include_dashboard=False, runtime_env=env, logging_level="warning",
                      configure_logging=True, log_to_driver=True)
        if address:
            reachable(address)
            ray.init(address=address, **common)
        else:
            ray.init(num_cpus=max(cores(), (workers or 1) * threads), **common)
        self.started = not address
        cpus = int(ray.cluster_resources().get("CPU", 1))
        if threads > cpus:  # an actor asking more CPUs than there are would wait for ever
            from ..errors import warn
            warn(f"--threads {threads} is more than the cluster's {cpus} CPUs; using {cpus}")
            threads = cpus
            config = dataclasses.replace(config, threads=threads)
        self.workers = min(workers or max(1, cpus // threads), most or cpus)  # no idle actors
        if self.workers * threads > cpus:
            print(f"collabviz: warning: {self.workers} workers × {threads} CPUs exceeds the cluster's "
                  f"{cpus} CPUs; some workers will wait for others", file=sys.stderr)
        self.board = ray.remote(num_cpus=0)(FrameBoard).remote()
        self.config, self.threads = config, threads
        self._actor = ray.remote(RayWorker).options(num_cpus=threads)
        self.actors = [self._actor.remote(config, self.board) for _ in range(self.workers)]
        self.inflight: dict = {}

    def run(self, tasks: list[Task]) -> Iterator[Outcome | Frames]:
        ray = self.ray
        queue = list(reversed(tasks))
        idle = list(self.actors)
        deaths = {t.index: 0 for t in tasks}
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
                except ray.exceptions.RayActorError as exc:  # died: a new one takes its place
                    self.actors.remove(actor)
                    actor = self._actor.remote(self.config, self.board)
                    self.actors.append(actor)
                    deaths[task.index] += 1
                    if deaths[task.index] <= RETRIES:     # as the local pool does: once more, then failed
                        queue.append(task)
                        outcome = None
                    else:
                        outcome = Outcome(task.index, "failed", error=f"{task.input}: the Ray worker died on "
                                          f"this input {deaths[task.index]} times ({_first_line(exc)})")
                except ray.exceptions.RayError as exc:
                    outcome = Outcome(task.index, "failed",
                                      error=f"{task.input}: Ray worker failed: {_first_line(exc)}")
                idle.append(actor)
                if outcome is not None:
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
