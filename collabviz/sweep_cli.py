"""``collabviz sweep``: its arguments here, its work in the ``collabviz.sweep`` package (loaded
only when the command runs: every other command's start skips it)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pipeline import params as params_mod

from .errors import UserError
from .evaluate import OBJECTIVES


def add_commands(sub) -> None:
    p = sub.add_parser("sweep", help="sweep one parameter (or the grid of two) over every clip with truth")
    p.add_argument("target", metavar="DIR|CLIP",
                   help="a clip directory with truth.json or contact.json, or a directory of them")
    p.add_argument("--param", dest="axes", action=_NewAxis, metavar="NAME", default=[],
                   help="a parameter to sweep (pipeline.Params; twice for a grid)")
    p.add_argument("--values", action=_AxisOption, metavar="V1,V2,...",
                   help="the values of the preceding --param")
    p.add_argument("--range", action=_AxisOption, metavar="LO:HI:N",
                   help="N evenly spaced values of the preceding --param (default: its slider's range)")
    p.add_argument("--objective", choices=OBJECTIVES,
                   help="what to score: the clips' sentence truth (truth.json) or contact truth (contact.json), "
                        "as eval's contact block (default: sentences when any clip has them, else contact)")
    p.add_argument("--params", metavar="P.toml", help="the fixed parameters (default: the defaults)")
    p.add_argument("--json", action="store_true", help="print the sweep as JSON")
    p.add_argument("--out", metavar="DIR", help="write sweep.json, sweep.md and sweep.png here")
    params_mod.add_arguments(p, title="fixed pipeline parameters (override --params)")
    p.set_defaults(handler=cmd_sweep)


class _NewAxis(argparse.Action):
    """``--param NAME``: start a new axis; ``--values``/``--range`` after it belong to it."""

    def __call__(self, parser, namespace, value, option_string=None):
        setattr(namespace, self.dest, [*(getattr(namespace, self.dest) or []), {"name": value}])


class _AxisOption(argparse.Action):
    def __call__(self, parser, namespace, value, option_string=None):
        axes = getattr(namespace, "axes", None) or []
        if not axes:
            parser.error(f"{option_string} must follow a --param NAME")
        key = option_string.lstrip("-")
        if key in axes[-1]:
            parser.error(f"--param {axes[-1]['name']}: {option_string} given twice")
        axes[-1][key] = value


def cmd_sweep(args) -> int:
    from pipeline.atomic import write_text_atomic
    from .samples import resolve
    from .sweep import axis, field, load_clips, markdown, plot_png, report_lines, sweep
    if not args.axes:
        raise UserError("sweep: give at least one --param NAME")
    if len(args.axes) > 2:
        raise UserError("sweep: at most two --param (one parameter, or the grid of two)")
    base = params_mod.from_arguments(args)
    target = resolve(args.target)
    if not target.exists():
        raise UserError(f"{target}: no such file or directory")
    for spec in args.axes:  # names first: a typo fails before any clip loads
        field(spec["name"])
    evaluators = load_clips(target)
    frames = max(ev.frames for ev in evaluators)
    axes = [axis(spec["name"], spec.get("values"), spec.get("range"), frames) for spec in args.axes]
    result = sweep(evaluators, axes, base, objective=args.objective)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        print("\n".join(report_lines(result)))
    if args.out:
        out = Path(args.out)
        write_text_atomic(out / "sweep.json", json.dumps(result.to_json(), indent=1) + "\n")
        write_text_atomic(out / "sweep.md", markdown(result))
        plot_png(result, out / "sweep.png")
        if not args.json:
            print(f"wrote {out / 'sweep.png'}, {out / 'sweep.json'} and {out / 'sweep.md'}")
    return 0
