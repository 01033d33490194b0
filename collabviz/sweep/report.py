"""A sweep in words: what fixes and breaks which clip, the report lines, the Markdown."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .bands import describe, format_value, intervals
from .evaluator import TRUTH_FILES, CONTACT, SENTENCES
from .grid import ContactPoint, Point, Sweep


# --- fixes and breaks ------------------------------------------------------

@dataclass(frozen=True)
class Change:
    """A clip wrong at the base values and the values that fix it, and which
    clips correct at the base those values break."""

    clip: str
    fixed_by: tuple[dict, ...]
    breaks: dict[str, int]   # clip -> at how many of the fixing values it breaks


def changes(s: Sweep) -> list[Change]:
    """Per clip wrong at the base (sentences; a contact score has no right or wrong)."""
    base = s.base_point
    if base is None or s.objective != SENTENCES:
        return []
    out = []
    for clip, ok in base.clips.items():
        if ok:
            continue
        fixing = [p for p in s.points if p.clips[clip]]
        broken: dict[str, int] = {}
        for p in fixing:
            for other, was in base.clips.items():
                if was and not p.clips[other]:
                    broken[other] = broken.get(other, 0) + 1
        out.append(Change(clip, tuple(p.values for p in fixing), broken))
    return out


# --- output -----------------------------------------------------------------

def _groups_of_points(s: Sweep) -> list[tuple[list, tuple]]:
    """Consecutive points (one-parameter sweeps) with the same outcome merged."""
    out: list[tuple[list, tuple]] = []
    for p in s.points:
        key = p.outcome
        if out and out[-1][1] == key and len(s.axes) == 1:
            out[-1][0].append(p)
        else:
            out.append(([p], key))
    return out


def _values_text(s: Sweep, pts: list[Point]) -> str:
    if len(s.axes) == 1:
        a = s.axes[0].name
        lo, hi = pts[0].values[a], pts[-1].values[a]
        return format_value(lo) if lo == hi else f"{format_value(lo)} – {format_value(hi)}"
    return ", ".join(f"{k}={format_value(v)}" for k, v in pts[0].values.items())


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f}%"


def _wrong_text(wrong: list[str], total: int) -> str:
    return "-" if not wrong else "all" if len(wrong) == total > 1 else ", ".join(wrong)


def objective_line(s: Sweep) -> str:
    """What the sweep scored, and which clips it left out."""
    if s.objective == SENTENCES:
        text = "objective: sentences (truth.json): clips correct, then sentence precision and recall"
    else:
        text = ("objective: contact (contact.json), as eval's contact block: balanced accuracy, then F1"
                + ("" if s.chosen else "; no clip has sentence truth (truth.json)"))
    if s.not_scored:
        shown = ", ".join(s.not_scored[:8]) + (f" and {len(s.not_scored) - 8} more" if len(s.not_scored) > 8 else "")
        text += f"; not scored, without {TRUTH_FILES[s.objective]}: {shown}"
    return text


def _where(s: Sweep, pts: Sequence) -> str:
    """The values of some points: ``k1 = 3–7, 12`` on one axis, a list on a grid."""
    if len(s.axes) == 1:
        a = s.axes[0].name
        return f"{a} = " + describe(intervals([p.values[a] for p in s.points], [p in pts for p in s.points]))
    shown = "; ".join(_values_text(s, [p]) for p in pts[:8])
    return shown + (f" (and {len(pts) - 8} more)" if len(pts) > 8 else "")


def _params_text(values: dict) -> str:
    return ", ".join(f"{k} = {format_value(v)}" for k, v in values.items())


def report_lines(s: Sweep) -> list[str]:
    names = " × ".join(a.name for a in s.axes)
    n_clips = len(s.clip_sets)
    lines = [f"sweep of {names}: {len(s.points)} point(s) × {n_clips} clip(s) in {s.seconds:.2f} s",
             objective_line(s), ""]
    base = s.base_point
    base_key = None if base is None else base.values
    width = max([len(_values_text(s, g)) for g, _ in _groups_of_points(s)] + [12])
    contact = s.objective == CONTACT
    lines.append(f"{'values':<{width}}  " + ("balanced  recall  specificity     F1  onset err  offset err"
                                             if contact else "correct  precision  recall  wrong clips"))
    for pts, _ in _groups_of_points(s):
        p = pts[0]
        mark = "  <- base" if base_key is not None and any(q.values == base_key for q in pts) else ""
        if contact:
            b = p.block
            lines.append(f"{_values_text(s, pts):<{width}}  {_f3(b['balanced_accuracy']):>8}  {_f3(b['recall']):>6}  "
                         f"{_f3(b['specificity']):>11}  {_f3(b['f1']):>5}  {_num(b['onset_error']):>9}  "
                         f"{_num(b['offset_error']):>10}{mark}")
            continue
        wrong = [c for c, ok in p.clips.items() if not ok]
        lines.append(f"{_values_text(s, pts):<{width}}  {p.correct:>3}/{p.total:<3}  {_pct(p.precision):>9}  "
                     f"{_pct(p.recall):>6}  {_wrong_text(wrong, p.total)}{mark}")
    lines.append("")
    best = s.best()
    if contact:
        lines += _contact_summary(s, base, best)
        return lines
    if base is not None:
        lines.append(f"base ({_params_text(base.values)}): {base.correct}/{base.total} correct")
    if best:
        if len(s.axes) == 1:
            lines.append(f"best: {_where(s, best)}: {best[0].correct}/{best[0].total} correct, "
                         f"precision {_pct(best[0].precision)}, recall {_pct(best[0].recall)}")
        else:
            lines.append(f"best ({best[0].correct}/{best[0].total} correct): {_where(s, best)}")
    for c in changes(s):
        if not c.fixed_by:
            lines.append(f"{c.clip}: wrong at the base and at every value swept")
            continue
        fixing = [p for p in s.points if p.values in c.fixed_by]
        where = _where(s, fixing) if len(s.axes) == 1 else f"{len(c.fixed_by)} of {len(s.points)} points"
        broken = (", ".join(f"{k} ({n} of {len(c.fixed_by)})" if n < len(c.fixed_by) else k
                            for k, n in c.breaks.items()) or "nothing")
        lines.append(f"{c.clip}: fixed by {where}; those values break {broken}")
    return lines


def _contact_summary(s: Sweep, base: ContactPoint | None, best: list[ContactPoint]) -> list[str]:
    """The base, the best values, and the clips the best values make worse than the base."""
    lines = []

    def scores(p: ContactPoint) -> str:
        b = p.block
        return (f"balanced accuracy {_f3(b['balanced_accuracy'])}, recall {_f3(b['recall'])}, "
                f"specificity {_f3(b['specificity'])}, F1 {_f3(b['f1'])}")
    if base is not None:
        lines.append(f"base ({_params_text(base.values)}): {scores(base)}")
    if not best:
        return lines
    lines.append(f"best: {_where(s, best)}: {scores(best[0])}")
    if base is not None and best[0] is not base:
        before, after = base.clips, best[0].clips
        ba = {c: (before[c]["balanced_accuracy"], after[c]["balanced_accuracy"]) for c in before}
        known = {c: v for c, v in ba.items() if None not in v}
        worse = sorted((c for c, (x, y) in known.items() if y < x), key=lambda c: known[c][1] - known[c][0])
        better = [c for c, (x, y) in known.items() if y > x]
        shown = ", ".join(f"{c} ({_f3(known[c][0])} -> {_f3(known[c][1])})" for c in worse[:5])
        more = f" and {len(worse) - 5} more" if len(worse) > 5 else ""
        lines.append(f"at {_params_text(best[0].values)}, against the base: balanced accuracy up on "
                     f"{len(better)} clip(s), down on {len(worse)}" + (f": {shown}{more}" if worse else ""))
    return lines


def _f3(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:g}"


def markdown(s: Sweep) -> str:
    names = [a.name for a in s.axes]
    rows = [f"# collabviz sweep: {' × '.join(names)}", "", "```", *report_lines(s), "```", ""]
    if s.objective == CONTACT:
        rows += ["| " + " | ".join(names) + " | balanced accuracy | recall | specificity | F1 | onset err | "
                 "offset err |", "|" + "---|" * (len(names) + 6)]
        for p in s.points:
            b = p.block
            rows.append("| " + " | ".join(format_value(p.values[n]) for n in names)
                        + f" | {_f3(b['balanced_accuracy'])} | {_f3(b['recall'])} | {_f3(b['specificity'])} | "
                        f"{_f3(b['f1'])} | {_num(b['onset_error'])} | {_num(b['offset_error'])} |")
        return "\n".join(rows) + "\n"
    rows += ["| " + " | ".join(names) + " | correct | precision | recall | wrong clips |",
             "|" + "---|" * (len(names) + 4)]
    for p in s.points:
        wrong = ", ".join(c for c, ok in p.clips.items() if not ok) or "—"
        rows.append("| " + " | ".join(format_value(p.values[n]) for n in names)
                    + f" | {p.correct}/{p.total} | {_pct(p.precision)} | {_pct(p.recall)} | {wrong} |")
    return "\n".join(rows) + "\n"


