"""``collabviz eval DIR``: the pipeline against each clip's truth.

A clip is correct when its generated sentences equal the expected ones as a
set, an action slot matching any of the expected sentence's allowed
actions. Totals as Yang et al. Table 4 reports them: object and action
accuracy over the expected sentences' slots, each expected sentence aligned
with the generated sentence of the same form and hands that agrees with it
most (an expected sentence with no such counterpart counts all its slots
wrong); plus sentence precision and recall.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.atomic import write_text_atomic
from pipeline.sentences import kind_of, slots
from pipeline.types import COLLABORATIONS, is_hand_token

from .truth import FILENAME, Expected, Truth, Verdict, as_truth, load_truth

ClipScore = Verdict  # its name before collabviz/truth.py

#: what a set of clips is scored on: sentences against truth.json, or hand-frame contact
#: against contact.json (eval reports both; sweep and fit optimise one)
OBJECTIVES = ("sentences", "contact")


def action_slot(tokens: list[str]) -> int | None:
    found = slots(tokens, "action")
    return found[0] if found else None


def object_slots(tokens: list[str]) -> list[int]:
    return slots(tokens, "tool_label", "target_label")


def skeleton(tokens: list[str]) -> tuple:
    """A sentence's form and hands: what two sentences must share to be compared slot by slot."""
    return (kind_of(tokens), tuple(t for t in tokens if is_hand_token(t) or t in COLLABORATIONS))


def allowed_actions(expected: Expected) -> set[str]:
    slot = action_slot(list(expected.tokens))
    return set(expected.actions or ([expected.tokens[slot]] if slot is not None else []))


def matches(expected: Expected, generated: list[str]) -> bool:
    tokens = list(expected.tokens)
    if len(tokens) != len(generated):
        return False
    slot = action_slot(tokens)
    allowed = allowed_actions(expected)
    return all(g in allowed if i == slot else g == t
               for i, (t, g) in enumerate(zip(tokens, generated)))


def score_clip(truth: Truth | dict, result) -> Verdict:
    truth = as_truth(truth)
    generated = [list(s.tokens) for s in result.sentences]
    unmatched = list(range(len(generated)))
    missing = []
    for e in truth.expected:
        hit = next((i for i in unmatched if matches(e, generated[i])), None)
        if hit is None:
            missing.append(list(e.tokens))
        else:
            unmatched.remove(hit)
    obj_ok = obj_all = act_ok = act_all = 0
    for e in truth.expected:
        tokens = list(e.tokens)
        same_form = [g for g in generated if skeleton(g) == skeleton(tokens)]
        best = max(same_form, key=lambda g: sum(a == b for a, b in zip(tokens, g)), default=None)
        slots = object_slots(tokens)
        obj_all += len(slots)
        if best is not None:
            obj_ok += sum(best[i] == tokens[i] for i in slots)
        slot = action_slot(tokens)
        if slot is not None:
            act_all += 1
            act_ok += best is not None and best[slot] in allowed_actions(e)
    probs = [{a: round(float(p), 3) for a, p in zip(result.actions.actions, s.action_probs)}
             if s.action_probs is not None else {} for s in result.sentences]
    return Verdict(truth, generated, missing, [generated[i] for i in unmatched],
                   (obj_ok, obj_all), (act_ok, act_all), probs)


def clip_dirs(root: Path) -> list[Path]:
    from .contact_eval import FILE as CONTACT
    return sorted(p.parent for p in root.rglob("detections.json")
                  if (p.parent / FILENAME).exists() or (p.parent / CONTACT).exists())


def evaluate(root: Path, params, model=None) -> dict:
    import pipeline
    from . import contact_eval
    scores, contact = [], []
    for d in clip_dirs(root):
        result = pipeline.run(pipeline.load_detections(d / "detections.json"), params, model)
        if (d / FILENAME).exists():
            scores.append(score_clip(load_truth(d / FILENAME), result))
        contact += [c for c in [contact_eval.score_dir(d, result)] if c is not None]
    report = summarise(scores, params)
    if contact:
        report["contact"] = contact_eval.summarise(contact)
    return report


def _ratio(a: int, b: int) -> float | None:
    return round(a / b, 4) if b else None


def summarise(scores: list[Verdict], params) -> dict:
    n_gen = sum(len(s.generated) for s in scores)
    n_exp = sum(len(s.truth.expected) for s in scores)
    matched_gen = n_gen - sum(len(s.extra) for s in scores)
    matched_exp = n_exp - sum(len(s.missing) for s in scores)
    return {
        "total": len(scores), "correct": sum(s.correct for s in scores),
        "sentence_precision": _ratio(matched_gen, n_gen),
        "sentence_recall": _ratio(matched_exp, n_exp),
        "object_accuracy": _ratio(sum(s.objects[0] for s in scores), sum(s.objects[1] for s in scores)),
        "action_accuracy": _ratio(sum(s.actions[0] for s in scores), sum(s.actions[1] for s in scores)),
        "params": params.to_dict(),
        "clips": [{"name": s.truth.clip, "category": s.truth.category, "caption": s.caption,
                   "correct": s.correct, "failure_expected": s.truth.failure,
                   "expected": s.expected,
                   "allowed_actions": [list(e.actions) for e in s.truth.expected],
                   "generated": s.generated, "missing": s.missing, "extra": s.extra,
                   "action_probs": s.action_probs} for s in scores],
    }


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f}%"


NO_SENTENCE_TRUTH = "sentences: not scored, no clip has sentence truth (truth.json)"


def markdown(report: dict) -> str:
    if not report["total"]:  # only contact truth: its block (contact_eval.markdown) is the report
        return "\n".join(["# collabviz eval", "", NO_SENTENCE_TRUTH, ""])
    lines = ["# collabviz eval", "",
             f"**{report['correct']} / {report['total']} clips correct** — sentence precision "
             f"{_pct(report['sentence_precision'])}, recall {_pct(report['sentence_recall'])}, "
             f"object accuracy {_pct(report['object_accuracy'])}, action accuracy "
             f"{_pct(report['action_accuracy'])}", "",
             "| clip | category | caption | expected | generated | correct |", "|---|---|---|---|---|---|"]
    for c in report["clips"]:
        exp = "<br>".join(" ".join(t) for t in c["expected"])
        gen = "<br>".join(" ".join(t) for t in c["generated"]) or "—"
        lines.append(f"| {c['name']} | {c['category']} | {c['caption']} | {exp} | {gen} | "
                     f"{'yes' if c['correct'] else '**no**'} |")
    lines.append("")
    return "\n".join(lines)


def print_report(report: dict) -> None:
    for c in report["clips"]:
        mark = "ok  " if c["correct"] else "FAIL"
        print(f"{mark} {c['name']:<32} {c['category']}")
        print(f"     {c['caption']}")
        for tokens, allowed in zip(c["expected"], c["allowed_actions"]):
            alt = f"   (actions: {'/'.join(allowed)})" if len(allowed) > 1 else ""
            print(f"     expected   {' '.join(tokens)}{alt}")
        for tokens in c["generated"]:
            print(f"     generated  {' '.join(tokens)}{'   <- extra' if tokens in c['extra'] else ''}")
        for tokens in c["missing"]:
            print(f"     missing    {' '.join(tokens)}")
        if not c["correct"] and c["failure_expected"]:
            print(f"     (a known failure: {c['failure_expected']})")
    if not report["total"]:
        print(NO_SENTENCE_TRUTH)
        return
    print(f"\n{report['correct']}/{report['total']} clips correct; sentence precision "
          f"{_pct(report['sentence_precision'])}, recall {_pct(report['sentence_recall'])}; "
          f"object accuracy {_pct(report['object_accuracy'])}, action accuracy "
          f"{_pct(report['action_accuracy'])}")


def add_commands(sub) -> None:
    from pipeline import params as params_mod
    p = sub.add_parser("eval", help="score the pipeline on clip directories holding truth.json and/or contact.json")
    p.add_argument("dir", help="directory searched for clip folders (detections.json + truth.json or contact.json)")
    p.add_argument("--out", metavar="DIR", help="write eval.md and eval.json here")
    p.add_argument("--params", metavar="P.toml")
    p.add_argument("--json", action="store_true", help="print the JSON report")
    params_mod.add_arguments(p)
    p.set_defaults(handler=cmd_eval)


def cmd_eval(args) -> int:
    from pipeline import params as params_mod
    from .errors import UserError
    from .samples import resolve
    root = resolve(args.dir)
    if not root.is_dir():
        raise UserError(f"{root}: not a directory")
    if not clip_dirs(root):
        raise UserError(f"{root}: no clip directories (detections.json + truth.json or contact.json) below it")
    if args.out:
        from .contact_eval import FILE as CONTACT
        from .outputs import refuse_clashes
        out = Path(args.out)
        clips = clip_dirs(root)
        refuse_clashes({"--out (eval.json)": out / "eval.json", "--out (eval.md)": out / "eval.md"},
                       {"detections": [d / "detections.json" for d in clips],
                        "truth file": [d / FILENAME for d in clips],
                        "contact truth": [d / CONTACT for d in clips], "parameter file": args.params})
    report = evaluate(root, params_mod.from_arguments(args))
    from . import contact_eval
    if args.json:
        print(json.dumps(report))
    else:
        print_report(report)
        if "contact" in report:
            print(contact_eval.headline(report["contact"]))
    if args.out:
        out = Path(args.out)
        write_text_atomic(out / "eval.json", json.dumps(report, indent=1) + "\n")
        write_text_atomic(out / "eval.md", markdown(report) + (
            "\n" + contact_eval.markdown(report["contact"]) if "contact" in report else ""))
        if not args.json:
            print(f"wrote {out / 'eval.md'} and {out / 'eval.json'}")
    return 0
