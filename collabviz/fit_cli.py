"""``collabviz fit``: its arguments here, its work in ``fit.py`` (Optuna is imported only when it runs)."""

from __future__ import annotations

from pathlib import Path

from pipeline import params as params_mod

from .errors import UserError
from .evaluate import OBJECTIVES


def add_commands(sub) -> None:
    p = sub.add_parser("fit", help="fit the parameters to labelled clips, with a cross-validated estimate")
    p.add_argument("targets", metavar="DIR", nargs="+",
                   help="clip folders, or folders of them (with truth.json and/or contact.json)")
    p.add_argument("--objective", choices=OBJECTIVES, default="sentences",
                   help="clips whose sentences match truth.json, or the balanced accuracy of hand-frame "
                        "contact against contact.json (default sentences)")
    p.add_argument("--min-recall", type=float, metavar="R",
                   help="contact: a setting whose contact recall is below R ranks below every one that reaches it")
    p.add_argument("--param", dest="names", action="append", default=[], metavar="NAME",
                   help="search only this parameter (repeat; default: every parameter of pipeline.Params)")
    p.add_argument("--preset", choices=list(params_mod.PRESETS), default="paper",
                   help="the starting settings, tried first (default paper)")
    p.add_argument("--params", metavar="P.toml", help="start from these settings instead of a preset")
    p.add_argument("--trials", type=int, default=200, help="settings tried per search (default 200)")
    p.add_argument("--folds", type=int, default=5, help="cross-validation folds over clips (default 5)")
    p.add_argument("--seed", type=int, default=0, help="the sampler's and the folds' seed (default 0)")
    p.add_argument("--engine", choices=("local", "ray"), default="local", help="worker processes here, or Ray")
    p.add_argument("--address", metavar="ADDR", help="with --engine ray: a Ray cluster (default: start one here)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", metavar="FIT_DIR", required=True, help="params.toml, fit.json, fit.md and fit.png go here")
    p.set_defaults(handler=cmd_fit)


#: trials per search at most (five folds and the final search: six times this)
MAX_TRIALS = 100_000
#: what a fit writes in FIT_DIR: an existing folder holding anything else is not a fit's
FIT_FILES = frozenset({"params.toml", "fit.json", "fit.md", "fit.png"})


def refuse_foreign_out(out: Path) -> None:
    """FIT_DIR is new, empty, or an earlier fit's (its files and a fit.json): a fit never
    overwrites a params.toml it did not write (``--out .`` in a project)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise UserError(f"--out {out}: not a folder")
    names = {p.name for p in out.iterdir()}
    others = sorted(names - FIT_FILES)
    if others or (names and "fit.json" not in names):
        what = ", ".join(others[:3]) if others else ", ".join(sorted(names))
        raise UserError(f"--out {out}: holds files a fit did not write ({what}); choose an empty or new folder")


def cmd_fit(args) -> int:
    import os

    from .fit import fit
    from .samples import resolve
    targets = [resolve(t) for t in args.targets]
    for given, target in zip(args.targets, targets):
        if not Path(target).is_dir():
            raise UserError(f"{given}: not a clip folder or a folder of them")
    if not 1 <= args.trials <= MAX_TRIALS:
        raise UserError(f"--trials {args.trials}: expected 1 to {MAX_TRIALS}")
    if not 1 <= args.workers <= max(os.cpu_count() or 1, 1) * 4:
        raise UserError(f"--workers {args.workers}: expected 1 to {(os.cpu_count() or 1) * 4}")
    if args.min_recall is not None and not 0 <= args.min_recall <= 1:
        raise UserError(f"--min-recall {args.min_recall}: expected 0 to 1")
    if args.min_recall is not None and args.objective != "contact":
        raise UserError("--min-recall goes with --objective contact")
    base = None
    if args.params:
        from pipeline import Params
        base = Params.load_toml(args.params)
    out = Path(args.out)
    refuse_foreign_out(out)
    try:
        report = fit([Path(t) for t in targets], args.objective, out, names=args.names, preset=args.preset, base=base,
                     trials=args.trials, folds=args.folds, seed=args.seed, min_recall=args.min_recall,
                     engine=args.engine, workers=args.workers, address=args.address)
    except KeyboardInterrupt:
        import sys
        print(f"\nfit interrupted: the best setting so far is in {out}/params.toml", file=sys.stderr)
        return 130
    from .fit import _cv_text, _fmt
    import sys
    print("", file=sys.stderr)
    print(f"fitted ({report['status']}): in sample {_fmt(report['objective'], report.get('in_sample'))}; "
          f"held out {_cv_text(report.get('cv'))}")
    print(f"{report['preset']}: in sample {_fmt(report['objective'], report['baseline']['in_sample'])}; "
          f"held out {_cv_text(report['baseline'].get('cv'))}")
    print(f"wrote {out}/params.toml, fit.json, fit.md, fit.png")
    return 0
