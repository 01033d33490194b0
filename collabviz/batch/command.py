"""``collabviz batch``: the driver. Expands the inputs, skips finished ones,
hands the rest to an engine, writes each result as it arrives, then the
aggregates. Only this process writes into ``--out``; every file atomically."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path

from pipeline import params as params_mod
from ..errors import UserError, load_action_model
from . import store
from .aggregate import InputRecord, partial_line, sentence_rows, summary_doc, write_failures, write_parquet, write_summary
from .work import Outcome, Task, WorkerConfig, is_media, params_hash

EXIT_FAILED, EXIT_PARTIAL, EXIT_INTERRUPTED = 1, 3, 130


def add_commands(sub) -> None:
    from ..detect_cli import add_detector_arguments
    p = sub.add_parser("batch", help="many inputs (videos, image folders, clips, detections files, @list.txt) "
                       "→ a result each, sentences.parquet, a summary with the plan library; local or on Ray",
                       epilog="exit status: 0 every input has a whole result; 1 some input failed (failures.json "
                       "names it); 2 bad arguments or --out refused; 3 none failed but a video ended early "
                       "(truncated: its result covers only the frames decoded; failures.json lists it as "
                       "partial); 130 interrupted (finished inputs kept). --out is a new or empty folder, one "
                       "a batch wrote (it holds .collabviz-batch), or one holding none of the names a batch "
                       "writes.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="video, image folder, clip folder, detections file, or @list.txt (one path a line)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (DIR/<name>/result.json, "
                   "DIR/sentences.parquet, DIR/summary.md, DIR/summary.json, DIR/failures.json)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: Ray actors (pip install "
                        "'collabviz[ray]')")
    p.add_argument("--address", metavar="ADDR", help="Ray cluster to join (as `ray start --head` prints it); "
                   "default: start a local Ray instance")
    p.add_argument("--workers", type=int, metavar="N", help="workers (default: one per core; on Ray, the "
                   "cluster's CPUs / --threads)")
    p.add_argument("--threads", type=int, metavar="N", help="inference threads per worker, also each Ray "
                   "worker's CPU request (default: cores / workers locally, 1 on Ray)")
    p.add_argument("--params", metavar="P.toml", help="parameter file (see `collabviz params`)")
    p.add_argument("--rrd", action="store_true", help="also write DIR/<name>/result.rrd")
    p.add_argument("--actions-table", metavar="TABLE.json", help="action table instead of the shipped one")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    params_mod.add_arguments(p)
    add_detector_arguments(p)
    p.set_defaults(handler=cmd_batch)


# --- inputs ------------------------------------------------------------------------------

MAX_LIST_BYTES = 16 << 20   # an @list of paths; more is not a list
MAX_NAME = 100              # DIR/<name>/ stays well inside the file system's 255 bytes


def expand_inputs(items: list[str]) -> list[str]:
    """Paths in the order given; ``@list.txt`` expands to its lines (relative to the
    list's folder; blank lines and ``#`` comments skipped); repeats dropped; a bundled
    sample clip's name (``c-hold-pot-for-stir``) means that clip. A list or an input
    that is no regular file or folder (a FIFO, ``/dev/zero``) is refused before
    anything reads it: it would hang or never end."""
    out: list[str] = []
    for item in items:
        if item.startswith("@"):
            listing = Path(item[1:])
            out += [locate(ln, listing.parent) for ln in read_list(listing)]
        else:
            out.append(locate(item))
    seen, unique = set(), []
    for item in out:
        key = os.path.abspath(item)  # symlinks stay apart: each has its own detection cache
        if key not in seen:
            seen.add(key)
            unique.append(item)
    if not unique:
        raise UserError("batch: no inputs (the lists given are empty)")
    for item in unique:
        refuse_special(Path(item), "input")
    return unique


def refuse_special(path: Path, what: str) -> None:
    """One line for a path that exists but is neither a regular file nor a folder
    (``inputfile.not_a_regular_file``: the one rule for what a read would hang on)."""
    from pipeline.inputfile import not_a_regular_file
    try:
        problem = not_a_regular_file(path)
    except OSError:
        return  # missing: the input fails with the loader's words
    if problem is not None:
        raise UserError(f"{path}: {problem.split(';')[0]} or folder; a batch {what} must be one")


def read_list(listing: Path) -> list[str]:
    """The paths of an ``@list`` file, one a line."""
    refuse_special(listing, "input list")
    try:
        with open(listing, "rb") as fh:
            data = fh.read(MAX_LIST_BYTES + 1)
    except OSError as exc:
        raise UserError(f"{listing}: cannot read input list ({exc.strerror or exc})") from None
    if len(data) > MAX_LIST_BYTES:
        raise UserError(f"{listing}: input list larger than {MAX_LIST_BYTES >> 20} MiB; not a list of paths")
    lines = []
    for n, raw in enumerate(data.splitlines(), 1):
        try:
            line = raw.decode("utf-8").strip()
        except UnicodeDecodeError:
            raise UserError(f"{listing}: line {n}: not UTF-8 text; an input list holds one path a line") from None
        if "\0" in line or not line.isprintable():
            raise UserError(f"{listing}: line {n}: control or NUL characters; an input list holds one path "
                            f"a line") from None
        if line and not line.startswith("#"):
            lines.append(line)
    return lines


def locate(item: str, folder: Path | None = None) -> str:
    """An input as given (relative to ``folder``, its list's folder), or else the bundled
    sample clip it names (``samples.resolve``, as every command taking a clip does)."""
    from ..samples import resolve
    path = Path(item) if folder is None or Path(item).is_absolute() else folder / item
    if path.exists():
        return str(path)
    bundled = resolve(item)
    return str(bundled) if bundled != Path(item) else str(path)


def input_names(inputs: list[str]) -> list[str]:
    """DIR/<name>/ per input: the video's or clip folder's name, made unique by -2,
    -3, ... (ignoring case), never one of the batch's own names (``summary``,
    ``sentences.parquet``: ``store.RESERVED``), long ones cut and told apart by a hash."""
    from .store import RESERVED
    import hashlib
    names, used = [], {n.casefold() for n in RESERVED}
    for item in inputs:
        path = Path(os.path.abspath(item))
        base = path.name if os.path.isdir(path) else path.parent.name if path.name == "detections.json" else path.stem
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", base).strip("._") or "input"
        if len(base) > MAX_NAME:
            base = base[:MAX_NAME - 9] + "-" + hashlib.sha1(base.encode()).hexdigest()[:8]
        name, n = base, 1
        while name.casefold() in used:
            n += 1
            name = f"{base}-{n}"
        used.add(name.casefold())
        names.append(name)
    return names


def frames_to_detect(path: Path, settings) -> int:
    """For the progress bar: frames a video or image folder will take."""
    from pipeline.perception.detect import IMAGE_SUFFIXES, quiet_ffmpeg
    quiet_ffmpeg()
    if not path.exists() or not is_media(path) or not (settings.objects or settings.poses):
        return 0
    if path.is_dir():
        n = sum(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir())
    elif path.suffix.lower() in IMAGE_SUFFIXES:
        n = 1
    else:
        from ..detect_cli import frame_count
        n = frame_count(path) or 0
    return min(n, settings.max_frames) if settings.max_frames else n


# --- progress ------------------------------------------------------------------------------

class Progress:
    """One line on stderr over inputs and frames; redrawn in place on a terminal,
    otherwise a line per finished input (and every few seconds while detecting)."""

    def __init__(self, inputs: int, frame_totals: list[int], stream=None, enabled: bool = True):
        self.inputs, self.totals = inputs, frame_totals
        self.done = [0] * len(frame_totals)
        self.finished = self.failed = self.detected = 0
        stream = stream or sys.stderr  # the one of now, not of import time
        self.stream, self.enabled, self.tty = stream, enabled, stream.isatty()
        self.start = time.monotonic()
        self.last_draw = 0.0

    def frames(self, index: int, done: int) -> None:
        grown = max(0, min(done, self.totals[index] or done) - self.done[index])
        self.done[index] += grown
        self.detected += grown
        self.draw()

    def finish(self, index: int, outcome: Outcome) -> None:
        if outcome.detected:
            self.detected += max(0, self.totals[index] - self.done[index])
        self.done[index] = self.totals[index]
        self.finished += 1
        self.failed += outcome.status == "failed"
        self.draw(force=True)

    def line(self) -> str:
        width = max(10, min(30, shutil.get_terminal_size((80, 20)).columns - 60))
        filled = int(width * self.finished / max(self.inputs, 1))
        elapsed = max(time.monotonic() - self.start, 1e-9)
        failed = f", {self.failed} failed" if self.failed else ""
        frames = f" · {sum(self.done)}/{sum(self.totals)} frames" if sum(self.totals) else ""
        rate = f" · {self.detected / elapsed:.1f} frames/s" if self.detected else ""
        return (f"batch [{'#' * filled}{'.' * (width - filled)}] {self.finished}/{self.inputs} inputs{failed}"
                f"{frames}{rate}")

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last_draw < (0.1 if self.tty else 5.0) and not force:
            return
        self.last_draw = now
        print(self.line() + ("\x1b[K" if self.tty else ""), end="\r" if self.tty else "\n",  # K: erase the rest
              file=self.stream, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=self.stream)


class Interrupts:
    """SIGTERM (and SIGINT, even if inherited as ignored) → KeyboardInterrupt in the
    driver, so both stop the workers the same way. ``arm`` again after starting Ray:
    ``ray.init`` installs its own SIGTERM handler (a C++ stack dump and exit 1)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __enter__(self):
        self.old = {s: signal.getsignal(s) for s in self.SIGNALS}
        self.arm()
        return self

    def arm(self) -> None:
        for s in self.SIGNALS:
            signal.signal(s, self._stop)

    @staticmethod
    def _stop(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        for s, handler in self.old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


# --- the command ---------------------------------------------------------------------------

def at_most(flag: str, value: int | None, cores: int | None) -> int | None:
    """``--workers``/``--threads`` beyond the cores only oversubscribe them (2000
    inference threads stall the machine): capped, with one line saying so."""
    if value is None or cores is None or value <= cores:
        return value
    from ..errors import warn
    warn(f"{flag} {value} is more than the {cores} cores here; using {cores}")
    return cores


def make_engine(args, config: WorkerConfig, workers: int | None, threads: int, tasks: list[Task]):
    if args.engine == "ray":
        from .engines import RayEngine
        return RayEngine(config, workers, args.address, threads, most=len(tasks))
    from .engines import LocalEngine
    return LocalEngine(config, workers)


def default_layout(engine: str, workers: int | None, threads: int | None, cores: int,
                   inputs: int) -> tuple[int | None, int]:
    """(workers, inference threads per worker) where the flags leave them open: one
    single-threaded worker per core, at most one per input (``None`` workers on Ray:
    its engine fills the cluster's CPUs). One thread each because processes scale
    better than onnxruntime's threads (``collabviz bench --batch`` measures the
    default against one worker on one thread). Only one input left: its worker
    gets every core. ``collabviz bench`` reads the same pick."""
    if engine == "ray":
        return workers, threads or 1
    workers = min(workers or cores, inputs)
    return workers, threads or max(1, cores // workers)


def cmd_batch(args) -> int:
    from ..detect_cli import settings_from
    from .engines import cores
    if args.address and args.engine != "ray":
        raise UserError("--address is for --engine ray")
    for flag in ("workers", "threads"):
        if getattr(args, flag) is not None and getattr(args, flag) < 1:
            raise UserError(f"--{flag} must be at least 1")
    out = Path(args.out)
    inputs = expand_inputs(args.inputs)
    names = input_names(inputs)
    store.check_out(out, inputs, names)
    params = params_mod.from_arguments(args)
    settings = settings_from(args)
    load_action_model(args.actions_table)  # a bad table is one line now, not a worker that cannot start
    # the rule set the parameters start from (``--preset``, where params.add_arguments has it)
    preset = getattr(args, "preset", None) or ("paper" if hasattr(args, "preset") else None)
    phash = params_hash(params)
    store.claim(out, names)
    previous = [store.finished(out / name, args.rrd) for name in names]
    tasks = [Task(i, item, name, meta["key"] if meta else None)
             for i, (item, name, meta) in enumerate(zip(inputs, names, previous))]

    # this machine's cores bound both, except on a Ray cluster (RayEngine checks its CPUs)
    here = cores() if args.address is None else None
    workers, threads = at_most("--workers", args.workers, here), at_most("--threads", args.threads, here)
    workers, threads = default_layout(args.engine, workers, threads, cores(), len(tasks))
    config = WorkerConfig(settings, params, args.actions_table, args.rrd, threads)
    progress = Progress(len(tasks), [frames_to_detect(Path(t.input), settings) if t.previous_key is None else 0
                                     for t in tasks], enabled=not args.quiet)
    records: list[InputRecord | None] = [None] * len(tasks)
    rows: list[list[dict] | None] = [None] * len(tasks)
    started = time.perf_counter()
    engine = None
    with Interrupts() as interrupts:
        try:
            if args.engine == "ray" and not args.quiet:
                print(f"batch: {'joining the Ray cluster at ' + args.address if args.address else 'starting Ray'}"
                      f" ...", file=sys.stderr, flush=True)
            engine = make_engine(args, config, workers, threads, tasks)
            interrupts.arm()
            progress.start = time.monotonic()  # the rate counts from when the workers can work
            for event in engine.run(tasks):
                if isinstance(event, Outcome):
                    task = tasks[event.index]
                    records[event.index], rows[event.index] = finish(out, task, event, phash, preset)
                    progress.finish(event.index, event)
                else:
                    progress.frames(event.index, event.done)
        except KeyboardInterrupt:
            progress.close()
            if engine is not None:
                engine.close(interrupted=True)
                engine = None
            done = sum(r is not None for r in records)
            print(f"collabviz: batch interrupted: {done} of {len(tasks)} inputs finished and kept; "
                  f"run the same command again to go on", file=sys.stderr)
            return EXIT_INTERRUPTED
        finally:
            if engine is not None:
                engine.close()
    progress.close()

    seconds = time.perf_counter() - started
    all_rows = [r for per_input in rows for r in (per_input or [])]
    run = {"engine": args.engine, "workers": getattr(engine, "workers", workers) if engine else workers,
           "threads": getattr(engine, "threads", threads) if engine else threads, "seconds": round(seconds, 3),
           "params_hash": phash, "preset": preset, "params": params.to_dict()}
    if args.engine == "ray" and args.address:
        run["address"] = args.address
    final = [r for r in records if r is not None]
    store.mark(out)
    write_parquet(out / "sentences.parquet", all_rows)
    write_summary(out, summary_doc(final, all_rows, run))
    write_failures(out, final)
    failed = [r for r in final if r.status == "failed"]
    partial = [r for r in final if r.partial]
    for r in failed:
        print(f"collabviz: batch: {r.error}", file=sys.stderr)
    for r in partial:
        print(f"collabviz: batch: warning: {partial_line(r)}", file=sys.stderr)
    ran = sum(r.status == "ok" for r in final)
    print(f"batch: {len(final)} inputs: {ran} run, {len(final) - ran - len(failed)} already done, "
          f"{len(failed)} failed" + (f", {len(partial)} partial" if partial else "")
          + f"; {len(all_rows)} sentences in {seconds:.1f} s")
    print(f"wrote {out / 'sentences.parquet'}, summary.md, summary.json, failures.json")
    return EXIT_FAILED if failed else EXIT_PARTIAL if partial else 0


def finish(out: Path, task: Task, o: Outcome, phash: str, preset: str | None) -> tuple[InputRecord, list[dict]]:
    """Write a finished input's files (``store``: batch.json last, naming their
    digests) and make its rows; a skipped input's come from the files already
    there; a failed input's old result is retired."""
    folder = out / task.name
    store.mark(out)
    record = InputRecord(task.index, task.input, task.name, o.status, error=o.error, seconds=o.seconds)
    if o.status == "failed":
        store.retire(folder, {"status": "failed", "input": task.input, "name": task.name, "error": o.error})
        return record, []
    if o.status == "skipped":
        meta = store.finished(folder, False) or {}
        result = store.read_result(folder)
        for name in ("clip", "fps", "frames", "correct", "partial"):
            setattr(record, name, meta.get(name))
        record.seconds = meta.get("seconds", 0.0)
    else:
        result = json.loads(o.result_json)
        record.clip, record.fps, record.frames = o.clip, o.fps, o.frames
        record.detected, record.correct, record.partial = o.detected, o.correct, o.partial
    kinds: dict[str, int] = {}
    for s in result["sentences"]:
        kinds[s["kind"]] = kinds.get(s["kind"], 0) + 1
    record.sentences, record.kinds = len(result["sentences"]), kinds
    if o.status == "ok":
        store.write_result(folder, o.result_json, o.rrd, {
            "key": o.key, "input": task.input, "name": task.name, "clip": o.clip, "fps": o.fps,
            "frames": o.frames, "detected": o.detected, "correct": o.correct, "partial": o.partial,
            "sentences": record.sentences, "seconds": round(o.seconds, 3), "timings": o.timings,
            "params_hash": phash, "preset": preset})
    return record, sentence_rows(result, record, phash, preset)
