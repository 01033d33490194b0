"""``collabviz lm build`` and ``collabviz actions``: the eq. (1) action model."""

from __future__ import annotations

import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from .errors import UserError, load_action_model, require_extra


def add_commands(sub) -> None:
    lm = sub.add_parser("lm", help="the corpus-guided action model")
    lm_sub = lm.add_subparsers(dest="lm_command", metavar="ACTION", required=True)
    p = lm_sub.add_parser("build", help="build P(Action | Object1, Object2) from text files")
    p.add_argument("--corpus", nargs="+", required=True, metavar="PATH",
                   help="plain or gzipped files, one sentence per line")
    p.add_argument("--out", required=True, metavar="TABLE.json")
    p.set_defaults(handler=cmd_lm_build)

    p = sub.add_parser("actions", help="eq. (1): the action distribution for a tool and an object")
    p.add_argument("tool", help="a label (knife) or beliefs (knife=0.8,spoon=0.2)")
    p.add_argument("object", help="a label or beliefs")
    p.add_argument("--top", type=int, default=10, metavar="N")
    p.add_argument("--json", action="store_true")
    p.add_argument("--actions-table", metavar="TABLE.json")
    p.set_defaults(handler=cmd_actions)


def cmd_lm_build(args) -> int:
    from pipeline.language import build_from_files
    from .outputs import is_stdout, refuse_clashes, write_output
    require_extra("lemminflect", "corpus", "lm build needs lemminflect")
    for path in args.corpus:
        if not Path(path).is_file():
            raise UserError(f"{path}: no such corpus file")
    refuse_clashes({"--out": args.out}, {"corpus": args.corpus})
    start = time.perf_counter()
    command = "collabviz lm build --corpus " + " ".join(
        shlex.quote(Path(p).name) for p in args.corpus) + " --out " + shlex.quote(Path(args.out).name)
    table = build_from_files(args.corpus, command=command)
    write_output(args.out, json.dumps(table, separators=(",", ":")) + "\n")
    prov = table["provenance"]
    print(f"{prov['sentences']} sentences, {prov['trigrams']} trigrams, "
          f"{prov['observed_pairs']} object pairs with evidence -> {'standard output' if is_stdout(args.out) else args.out} "
          f"({time.perf_counter() - start:.1f} s)", file=sys.stderr if is_stdout(args.out) else sys.stdout)
    return 0


def parse_beliefs(spec: str, objects: tuple[str, ...]) -> np.ndarray:
    """``knife`` or ``knife=0.8,spoon=0.2`` → a normalised vector over ``objects``."""
    from pipeline.actions import canonical
    vec = np.zeros(len(objects))
    for part in spec.split(","):
        name, _, value = part.partition("=")
        key = canonical(name)
        if key not in objects:
            raise UserError(f"{name!r}: not an object of the action table "
                            f"(known: {', '.join(objects)})")
        try:
            weight = float(value) if value else 1.0
        except ValueError:
            raise UserError(f"{part!r}: expected label=probability") from None
        if not (weight >= 0 and math.isfinite(weight)):
            raise UserError(f"{part!r}: probabilities must be finite and non-negative")
        vec[objects.index(key)] += weight
    vec = vec / vec.max() if vec.max() > 0 else vec  # 1e308 + 1e308 must not overflow the sum
    if vec.sum() <= 0:
        raise UserError(f"{spec!r}: beliefs sum to zero")
    return vec / vec.sum()


def cmd_actions(args) -> int:
    model = load_action_model(args.actions_table)
    aligned = model.aligned(model.objects)
    first = parse_beliefs(args.tool, model.objects)
    second = parse_beliefs(args.object, model.objects)
    probs = aligned.predict(first, second)
    evidence = aligned.evidence(first, second)
    order = np.argsort(-probs, kind="stable")[: max(args.top, 1)]
    if args.json:
        out = {model.actions[i]: round(float(probs[i]), 6) for i in np.argsort(-probs, kind="stable")}
        out["backoff"] = bool(evidence < 0.5)
        out["evidence"] = round(evidence, 6)
        print(json.dumps(out))
        return 0
    pairs = np.einsum("i,j->ij", first, second)
    count = int((pairs * model.counts).sum().round())
    print(f"P(action | {args.tool}, {args.object})   corpus evidence {evidence:.0%}"
          f"{' (back-off)' if evidence < 0.5 else ''}, ~{count} trigrams")
    for i in order:
        print(f"  {model.actions[i]:<9} {probs[i]:.3f}  {'#' * int(round(probs[i] * 40))}")
    sys.stdout.flush()
    return 0
