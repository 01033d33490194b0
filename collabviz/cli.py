"""The ``collabviz`` command.

Each subcommand imports what it needs when it runs, so ``collabviz --help``
and the light commands start fast. User errors (bad files, bad values) are
one line each on stderr and exit 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import sys

from pipeline import params as params_mod

from .errors import EXIT_INTERNAL, EXIT_USAGE, classify, load_action_model


MAX_PROBLEMS = 20  # a file wrong in every frame: the first lines say what is wrong


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        status = args.handler(args) or 0
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        if not _stdout_closed():
            if args.debug:
                raise
            print(f"collabviz: {_user_lines(OSError('broken pipe'))[0]}", file=sys.stderr)
            return 1
        _quiet_stdout()  # `collabviz ... | head -1`: the reader has all it wanted
        return 0
    except Exception as exc:  # noqa: BLE001 - the one place errors become messages
        if args.debug:
            raise
        for line in _user_lines(exc):
            print(f"collabviz: {line}", file=sys.stderr)
        return classify(exc)[1]


def _stdout_closed() -> bool:
    """Whether standard output is a pipe nobody reads any more."""
    import select
    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(event & (select.POLLERR | select.POLLHUP) for _, event in poll.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def _quiet_stdout() -> None:
    """Point standard output at /dev/null so the interpreter's final flush of what
    is still buffered does not raise again on the way out."""
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


def _user_lines(exc: Exception) -> list[str]:
    """``errors.classify``'s lines, at most ``MAX_PROBLEMS`` of them (a file wrong in
    every frame), an internal error pointing at ``--debug``."""
    lines, status = classify(exc)
    if len(lines) > MAX_PROBLEMS:
        first = lines[0].split(": ", 1)[0]
        lines = lines[:MAX_PROBLEMS] + [f"{first}: ... and {len(lines) - MAX_PROBLEMS} more problems"]
    if status == EXIT_INTERNAL:
        lines = [f"{lines[0]} (run with --debug for the traceback)"]
    return lines


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="collabviz", description="Interactive visual debugging for collaborative "
        "manipulation-action pipelines (detections → pairs → sentences → trees → commands).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run the pipeline on a clip: print sentences, trees, commands; "
                       "record every stage for Rerun")
    p.add_argument("clip", help="a detections JSON file or a clip directory holding detections.json")
    p.add_argument("--params", metavar="P.toml", help="parameter file (see `collabviz params`)")
    p.add_argument("--json", metavar="OUT.json", help="also write the full result (collabviz.result v1); "
                   "- for standard output")
    p.add_argument("--rrd", metavar="OUT.rrd", help="write the Rerun recording (headless); - for standard output")
    p.add_argument("--quiet", action="store_true", help="print only what was written")
    p.add_argument("--actions-table", metavar="TABLE.json", help="action table instead of the shipped one")
    params_mod.add_arguments(p)
    from .detect_cli import add_detector_arguments
    add_detector_arguments(p)
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser("parse", help="parse one visual sentence and print its tree and commands")
    p.add_argument("tokens", nargs="+", metavar="TOKEN")
    from pipeline.grammars import REGISTRY
    p.add_argument("--grammar", choices=tuple(REGISTRY), default="collab",
                   help="; ".join(f"{g.name}: {g.summary}" for g in REGISTRY.values()))
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=cmd_parse)

    p = sub.add_parser("params", help="print the default parameters as TOML (a starting file)")
    params_mod.add_arguments(p)
    p.add_argument("--params", metavar="P.toml", help="start from this file instead of the defaults")
    p.set_defaults(handler=cmd_params)

    p = sub.add_parser("bench", help="time every stage on synthetic clips")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="small cases only (for smoke tests)")
    p.add_argument("--memory", type=int, default=0, metavar="N",
                   help="also measure resident memory over N changes on the 18,000-frame clip")
    p.add_argument("--batch", action="store_true", help="also `batch` scaling, 1 vs 2 workers, local and Ray "
                   "(about a minute)")
    p.add_argument("--fit", action="store_true", help="also `fit`'s search, 200 trials on 1 vs 2 workers "
                   "(the Something-Else videos of ../shared; a few minutes)")
    p.add_argument("--hour", action="store_true",
                   help="only the hour: a 108,000-frame clip against the 18,000-frame one (change, open, "
                   "memory; a few minutes)")
    p.add_argument("--import", dest="imports", action="store_true",
                   help="also `import openpose` of 18,000 frames against opening their v1 file")
    p.set_defaults(handler=cmd_bench)

    for extra in _extensions():
        extra(sub)
    return parser


def _extensions():
    """Subcommands that live in their own modules."""
    from . import (batch, detect_cli, evaluate, explain_cli, fit_cli, importers, language_cli, schema_cli,
                   sweep_cli, tune)
    from .scenes import generate
    return [language_cli.add_commands, generate.add_commands, evaluate.add_commands, tune.add_commands,
            detect_cli.add_commands, batch.add_commands, sweep_cli.add_commands, importers.add_commands,
            explain_cli.add_commands, fit_cli.add_commands, schema_cli.add_commands]


def cmd_run(args) -> int:
    import pipeline
    from .clip import input_files, open_clip, verdict
    from .detect_cli import detector_inputs
    from .outputs import describe, is_stdout, refuse_clashes, write_output
    from .report import print_result
    outputs = {"--json": args.json, "--rrd": args.rrd}
    named = {"clip": args.clip, "parameter file": args.params, "action table": args.actions_table,
             **detector_inputs(args)}
    refuse_clashes(outputs, named)  # before any detection runs
    clip = open_clip(args.clip, args)
    refuse_clashes(outputs, {**named, **input_files(clip)})
    params = params_mod.from_arguments(args)
    result = pipeline.run(clip.detections, params, load_action_model(args.actions_table))
    truth = verdict(clip, result)
    to_stdout = is_stdout(args.json) or is_stdout(args.rrd)
    report = sys.stderr if to_stdout else sys.stdout  # standard output carries the data
    if not (args.quiet or to_stdout):
        print_result(result)
        if truth is not None:
            print(f"\ntruth: {'correct' if truth.correct else 'INCORRECT'} ({truth.caption})")
    if args.json:
        write_output(args.json, result.to_json(indent=1))
        if describe(args.json):
            print(describe(args.json), file=report)
    if args.rrd:
        from .recording import rrd_bytes
        write_output(args.rrd, rrd_bytes(result, clip.video, truth))
        if describe(args.rrd):
            print(describe(args.rrd), file=report)
    return 0


def cmd_parse(args) -> int:
    from pipeline.grammars import get
    from .report import print_parse
    grammar = get(args.grammar)
    result = grammar.parse(args.tokens, grammar.bare_lexicon(args.tokens))
    if args.json:
        print(json.dumps({"tokens": args.tokens, "grammar": result.grammar, "tree": result.bracketed,
                          "log_prob": result.log_prob, "commands": list(result.commands)}))
    else:
        print_parse(result)
    return 0


def cmd_params(args) -> int:
    print(params_mod.from_arguments(args).to_toml(), end="")
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench
    return run_bench(as_json=args.json, quick=args.quick, batch=args.batch, memory=args.memory, fit=args.fit,
                     imports=args.imports, hour=args.hour)


if __name__ == "__main__":
    sys.exit(main())
