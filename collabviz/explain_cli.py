"""``collabviz explain CLIP [--sentence N] [--json]``: why each sentence exists, why a missing one does not.

The terminal form of ``pipeline.explain``: for each sentence the chain of
evidence (links, K1/K2, q1/q2, labels, eq. (1), tree), for each sentence the
clip's truth expects but the run lacks, the stage that rejected it and by how much.
"""

from __future__ import annotations

import json

from pipeline import params as params_mod

from .errors import UserError


def add_commands(sub) -> None:
    p = sub.add_parser("explain", help="why each sentence of a clip exists, and why an expected one is missing")
    p.add_argument("clip", help="a clip directory or detections file (a truth.json beside it adds the missing ones)")
    p.add_argument("--sentence", type=int, metavar="N", help="only sentence N (1-based, as `collabviz run` numbers them)")
    p.add_argument("--json", action="store_true",
                   help='print {"sentences": [{index, tokens, start, end, evidence}], "missing": [...]}')
    p.add_argument("--params", metavar="P.toml", help="parameter file (see `collabviz params`)")
    params_mod.add_arguments(p)
    p.set_defaults(handler=cmd_explain)


def cmd_explain(args) -> int:
    import pipeline
    from pipeline.explain import explain, text
    from .clip import open_clip, verdict
    clip = open_clip(args.clip)
    result = pipeline.run(clip.detections, params_mod.from_arguments(args))
    truth = verdict(clip, result)
    expl = explain(result, truth.missing if truth else (), truth.extra if truth else ())
    if args.sentence is not None and not 1 <= args.sentence <= len(expl.sentences):
        raise UserError(f"{args.clip}: --sentence {args.sentence}: the run has {len(expl.sentences)} sentence(s)")
    if args.json:
        doc = expl.to_dict()
        if args.sentence is not None:
            doc = {"sentences": [doc["sentences"][args.sentence - 1]], "missing": doc["missing"]}
        print(json.dumps(doc, indent=1, ensure_ascii=False))
    else:
        print(text(expl, args.sentence), end="")
    return 0
