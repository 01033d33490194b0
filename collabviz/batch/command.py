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
from contextlib import contextmanager
from pathlib import Path

from pipeline import params as params_mod
from pipeline.atomic import atomic_path, write_text_atomic

from ..errors import UserError
from .aggregate import InputRecord, sentence_rows, summary_doc, write_failures, write_parquet, write_summary
from .work import Outcome, Task, WorkerConfig, is_media, params_hash

RESULT, RECORDING, META = "result.json", "result.rrd", "batch.json"
AGGREGATES = ("sentences.parquet", "summary.md", "summary.json", "failures.json")
EXIT_FAILED, EXIT_INTERRUPTED = 1, 130


def add_commands(sub) -> None:
    from ..detect_cli import add_detector_arguments
    p = sub.add_parser("batch", help="many inputs (videos, image folders, clips, detections files, @list.txt) "
                       "→ a result each, sentences.parquet, a summary with the plan library; local or on Ray")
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

def expand_inputs(items: list[str]) -> list[str]:
    """Paths in the order given; ``@list.txt`` expands to its lines (relative to the
    list's folder; blank lines and ``#`` comments skipped); repeats dropped; a bundled
    sample clip's name (``c-hold-pot-for-stir``) means that clip."""
    out: list[str] = []
    for item in items:
        if item.startswith("@"):
            listing = Path(item[1:])
            try:
                lines = listing.read_text(encoding="utf-8").splitlines()
            except OSError as exc:
                raise UserError(f"{listing}: cannot read input list ({exc.strerror or exc})") from None
            out += [locate(ln.strip(), listing.parent) for ln in lines
                    if ln.strip() and not ln.strip().startswith("#")]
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
    return unique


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
    """DIR/<name>/ per input: the video's or clip folder's name, made unique by -2, -3, ..."""
    names, used = [], set()
    for item in inputs:
        path = Path(os.path.abspath(item))
        base = path.name if path.is_dir() else path.parent.name if path.name == "detections.json" else path.stem
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", base).strip("._") or "input"
        name, n = base, 1
        while name in used:
            n += 1
            name = f"{base}-{n}"
        used.add(name)
        names.append(name)
    return names


def check_out(out: Path, inputs: list[str], names: list[str]) -> None:
    """Refuse an output folder whose writing would land in or on an input: a clip
    folder that is also DIR/<name>/, say (``--out .`` beside plain videos is fine)."""
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: --out must be a folder, and this is a file")
    root = Path(os.path.realpath(out))
    written = [root / n for n in names] + [root / f for f in AGGREGATES]
    for item in inputs:
        path = Path(os.path.realpath(item))
        for target in written:
            if path == target or target in path.parents or path == root:
                raise UserError(f"{item}: --out {out} would write into this input ({target.name}); "
                                f"give another output folder")


def previous_key(folder: Path, rrd: bool) -> str | None:
    """The key of a finished result in ``folder`` (its batch.json is written last)."""
    try:
        meta = json.loads((folder / META).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (folder / RESULT).is_file() or (rrd and not (folder / RECORDING).is_file()):
        return None
    return meta.get("key") if isinstance(meta, dict) else None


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

    def __init__(self, inputs: int, frame_totals: list[int], stream=sys.stderr, enabled: bool = True):
        self.inputs, self.totals = inputs, frame_totals
        self.done = [0] * len(frame_totals)
        self.finished = self.failed = self.detected = 0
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


@contextmanager
def interrupts_as_keyboard_interrupt():
    """SIGTERM (and SIGINT, even if inherited as ignored) → KeyboardInterrupt in the
    driver, so both stop the workers the same way."""
    def stop(signum, frame):
        raise KeyboardInterrupt
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


# --- the command ---------------------------------------------------------------------------

def make_engine(args, config: WorkerConfig, workers: int | None, threads: int, tasks: list[Task]):
    if args.engine == "ray":
        from .engines import RayEngine
        return RayEngine(config, workers, args.address, threads, most=len(tasks))
    from .engines import LocalEngine
    return LocalEngine(config, workers)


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
    check_out(out, inputs, names)
    params = params_mod.from_arguments(args)
    settings = settings_from(args)
    # the rule set the parameters start from (``--preset``, where params.add_arguments has it)
    preset = getattr(args, "preset", None) or ("paper" if hasattr(args, "preset") else None)
    phash = params_hash(params)
    tasks = [Task(i, item, name, previous_key(out / name, args.rrd))
             for i, (item, name) in enumerate(zip(inputs, names))]

    if args.engine == "ray":
        threads = args.threads or 1
        workers = args.workers
    else:
        workers = min(args.workers or cores(), len(tasks))
        threads = args.threads or max(1, cores() // workers)
    config = WorkerConfig(settings, params, args.actions_table, args.rrd, threads)
    progress = Progress(len(tasks), [frames_to_detect(Path(t.input), settings) if t.previous_key is None else 0
                                     for t in tasks], enabled=not args.quiet)
    records: list[InputRecord | None] = [None] * len(tasks)
    rows: list[list[dict] | None] = [None] * len(tasks)
    started = time.perf_counter()
    engine = None
    with interrupts_as_keyboard_interrupt():
        try:
            if args.engine == "ray" and not args.quiet:
                print(f"batch: {'joining the Ray cluster at ' + args.address if args.address else 'starting Ray'}"
                      f" ...", file=sys.stderr, flush=True)
            engine = make_engine(args, config, workers, threads, tasks)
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
           "threads": threads, "seconds": round(seconds, 3), "params_hash": phash, "preset": preset,
           "params": params.to_dict()}
    if args.engine == "ray" and args.address:
        run["address"] = args.address
    final = [r for r in records if r is not None]
    write_parquet(out / "sentences.parquet", all_rows)
    write_summary(out, summary_doc(final, all_rows, run))
    write_failures(out, final)
    failed = [r for r in final if r.status == "failed"]
    for r in failed:
        print(f"collabviz: batch: {r.error}", file=sys.stderr)
    ran = sum(r.status == "ok" for r in final)
    print(f"batch: {len(final)} inputs: {ran} run, {len(final) - ran - len(failed)} already done, "
          f"{len(failed)} failed; {len(all_rows)} sentences in {seconds:.1f} s")
    print(f"wrote {out / 'sentences.parquet'}, summary.md, summary.json, failures.json")
    return EXIT_FAILED if failed else 0


def finish(out: Path, task: Task, o: Outcome, phash: str, preset: str | None) -> tuple[InputRecord, list[dict]]:
    """Write a finished input's files (batch.json last: it marks the result complete)
    and make its rows; a skipped input's come from the files already there."""
    folder = out / task.name
    record = InputRecord(task.index, task.input, task.name, o.status, error=o.error, seconds=o.seconds)
    if o.status == "failed":
        return record, []
    if o.status == "skipped":
        meta = json.loads((folder / META).read_text(encoding="utf-8"))
        result = json.loads((folder / RESULT).read_text(encoding="utf-8"))
        for name in ("clip", "fps", "frames", "correct", "detected"):
            setattr(record, name, meta.get(name))
        record.detected = False
        record.seconds = meta.get("seconds", 0.0)
    else:
        result = json.loads(o.result_json)
        write_text_atomic(folder / RESULT, o.result_json)
        if o.rrd is not None:
            with atomic_path(folder / RECORDING) as tmp:
                tmp.write_bytes(o.rrd)
        record.clip, record.fps, record.frames = o.clip, o.fps, o.frames
        record.detected, record.correct = o.detected, o.correct
    kinds: dict[str, int] = {}
    for s in result["sentences"]:
        kinds[s["kind"]] = kinds.get(s["kind"], 0) + 1
    record.sentences, record.kinds = len(result["sentences"]), kinds
    if o.status == "ok":
        meta = {"format": "collabviz.batch.input", "version": 1, "key": o.key, "input": task.input,
                "name": task.name, "clip": o.clip, "fps": o.fps, "frames": o.frames, "detected": o.detected,
                "correct": o.correct, "sentences": record.sentences, "seconds": round(o.seconds, 3),
                "timings": o.timings, "params_hash": phash, "preset": preset}
        write_text_atomic(folder / META, json.dumps(meta, indent=1))
    return record, sentence_rows(result, record, phash, preset)
