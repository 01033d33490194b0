"""The ``collabviz`` command.

Each subcommand imports what it needs when it runs, so ``collabviz --help``
and the light commands start fast. User errors (bad files, bad values) are
one line each on stderr and exit 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pipeline import params as params_mod

from .errors import EXIT_USAGE, UserError, load_action_model


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return args.handler(args) or 0
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place errors become messages
        if args.debug:
            raise
        for line in _user_lines(exc):
            print(f"collabviz: {line}", file=sys.stderr)
        return EXIT_USAGE if _is_user_error(exc) else 1


def _is_user_error(exc: Exception) -> bool:
    from pipeline import ActionTableError, DetectionsError, ParamsError, ParseError
    from pipeline.perception.detect import InputError
    from pipeline.perception.models import ModelError
    return isinstance(exc, (UserError, DetectionsError, ParamsError, ParseError, ActionTableError, OSError,
                            InputError, ModelError))


def _user_lines(exc: Exception) -> list[str]:
    from pipeline import DetectionsError
    if isinstance(exc, DetectionsError):
        return exc.problems
    if isinstance(exc, UserError):
        return list(exc.lines)
    if isinstance(exc, OSError) and exc.filename:
        return [f"{exc.filename}: {exc.strerror or exc}"]
    if _is_user_error(exc):
        return [str(exc)]
    return [f"internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)"]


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
    p.add_argument("--json", metavar="OUT.json", help="also write the full result (collabviz.result v1)")
    p.add_argument("--rrd", metavar="OUT.rrd", help="write the Rerun recording (headless)")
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
    p.set_defaults(handler=cmd_bench)

    for extra in _extensions():
        extra(sub)
    return parser


def _extensions():
    """Subcommands that live in their own modules."""
    from . import batch, detect_cli, evaluate, importers, language_cli, sweep, tune
    from .scenes import generate
    return [language_cli.add_commands, generate.add_commands, evaluate.add_commands, tune.add_commands,
            detect_cli.add_commands, batch.add_commands, sweep.add_commands, importers.add_commands]


def cmd_run(args) -> int:
    import pipeline
    from .clip import open_clip, verdict
    from .report import print_result
    clip = open_clip(args.clip, args)
    params = params_mod.from_arguments(args)
    result = pipeline.run(clip.detections, params, load_action_model(args.actions_table))
    truth = verdict(clip, result)
    if not args.quiet:
        print_result(result)
        if truth is not None:
            print(f"\ntruth: {'correct' if truth.correct else 'INCORRECT'} ({truth.caption})")
    if args.json:
        result.save_json(args.json)
        print(f"wrote {args.json}")
    if args.rrd:
        from .recording import write_rrd
        write_rrd(result, Path(args.rrd), clip.video, truth)
        print(f"wrote {args.rrd}")
    return 0


def cmd_parse(args) -> int:
    from pipeline.grammar import get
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
    return run_bench(as_json=args.json, quick=args.quick, batch=args.batch, memory=args.memory)


if __name__ == "__main__":
    sys.exit(main())
