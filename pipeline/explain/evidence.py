"""A generated sentence walked back through the stages that made it.

For each stage the evidence shows the numbers the stage decided with, read
from its record (``context``), and ``passed`` is the stage's comparison of
exactly those numbers. A sentence of the pipeline therefore shows every stage
passing; if one does not, the pipeline and its record disagree, and the
explanation says where.
"""

from __future__ import annotations

from typing import Iterator, Sequence

import numpy as np

from .. import cues as cue_registry
from .. import runs
from ..sentences import Sentence
from ..types import HAND_OWNER_RULE_TEXT, HAND_OWNER_RULES, SentenceKind
from .context import STILL, Context, at_least, at_most
from .model import Evidence


def holds(ctx: Context, s: Sentence) -> list[tuple[int, int]]:
    """(hand slot, object slot) of each kept round 1 link the sentence rests on, from its parts."""
    actor = ctx.hand_slot(s.actor)
    tool, target = ctx.slot_of_track(s.tool), ctx.slot_of_track(s.target)
    if s.kind is SentenceKind.HANDOVER:
        return [(actor, target), (ctx.hand_slot(s.partner), target)]
    if s.kind is SentenceKind.ONE_HAND:
        return [(actor, tool)]
    return [(actor, tool), (ctx.hand_slot(s.partner), target)]  # Holding, two hands: the partner holds the target


def sentence_evidence(ctx: Context, s: Sentence) -> Iterator[Evidence]:
    span = np.arange(s.start, s.end + 1)
    held = holds(ctx, s)
    tool, target = ctx.slot_of_track(s.tool), ctx.slot_of_track(s.target)
    yield from owner_evidence(ctx, list(dict.fromkeys(h for h, _ in held)), span)
    for h, t in held:
        yield from hand_object_evidence(ctx, h, t, span)
    if tool is not None:
        yield from tool_object_evidence(ctx, held, tool, target, span)
    yield interaction_evidence(ctx, s, held, span)
    yield construction_evidence(ctx, s)
    yield from label_evidence(ctx, ((tool, s.tool_label), (target, s.target_label)))
    if s.action_probs is not None:
        order = np.argsort(-s.action_probs, kind="stable")[:3]
        top = ctx.aligned.actions[int(order[0])]
        dist = ", ".join(f"{ctx.aligned.actions[i]} {s.action_probs[i]:.2f}" for i in order)
        yield Evidence("eq1", f"P(action | {ctx.label(tool)}, {ctx.label(target)}): {dist}"
                       + ("" if top == s.action else f" — but the sentence says {s.action}"), top == s.action,
                       object=f"{ctx.obj(tool)}→{ctx.obj(target)}")
    if s.parse is not None:
        yield Evidence("tree", f"{s.parse.grammar}, log p = {s.parse.log_prob:.3f}: {s.parse.bracketed}",
                       bool(np.isfinite(s.parse.log_prob)))
    else:
        yield Evidence("tree", f"no parse: {s.parse_error or 'the grammar derives no tree'}", False)


def owner_evidence(ctx: Context, hands: Sequence[int], span: np.ndarray) -> Iterator[Evidence]:
    """Which rule gave each hand its person and side, as the detector stored it
    (``Detections.hand_assigned``, decided by ``perception.owners``; nothing when
    the detections do not say)."""
    assigned = ctx.det.hand_assigned
    if assigned is None:
        return
    for h in hands:
        seen = ctx.det.hand_present[span, h]
        codes = assigned[span[seen], h]
        said = codes[~np.isnan(codes)].astype(int)
        if not len(said):
            continue
        counts = np.bincount(said, minlength=len(HAND_OWNER_RULES))
        rules = "; ".join(f"{HAND_OWNER_RULES[i]} ({HAND_OWNER_RULE_TEXT[HAND_OWNER_RULES[i]]}) in "
                          f"{counts[i]} frame(s)" for i in np.argsort(-counts, kind="stable") if counts[i])
        unsaid = f"; not said in {int(seen.sum()) - len(said)}" if int(seen.sum()) > len(said) else ""
        yield Evidence("detections", f"{ctx.hand_tokens[h]}: person and side by {rules}{unsaid}",
                       bool(seen.any()), ctx.hand_tokens[h], frames=(int(span[0]), int(span[-1])))


def _in(frames: np.ndarray, span: np.ndarray) -> np.ndarray:
    return (frames >= span[0]) & (frames <= span[-1])


def _refusals(rnd, verdict: np.ndarray) -> str:
    """The cues that refused some of a link's frames, by name and count."""
    refused = verdict[verdict >= 0]
    if not len(refused):
        return ""
    names = [f"{rnd.cues[i]} in {int(np.sum(refused == i))}" for i in np.unique(refused)]
    return "; refused by " + ", ".join(names)


def hand_object_evidence(ctx: Context, h: int, t: int, span: np.ndarray) -> Iterator[Evidence]:
    """Round 1 (hand h, object t) over ``span``: the distances and cue verdicts at the
    kept frames, then the runs K1 compared, then the motion warning."""
    rnd, hand, name = ctx.round1, ctx.hand_tokens[h], ctx.obj(t)
    link = rnd.link(h, t)
    at = _in(link.frames, span) & (ctx.p.kept_object[link.frames, h] == t)
    kept = link.frames[at]
    if not len(kept):
        yield Evidence("hand_object", f"{hand}–{name} has no kept link in frames {span[0]}–{span[-1]}",
                       False, hand, name)
        return
    d, verdict, chosen = link.distance[at], link.verdict[at], link.chosen[at]
    dmax, thr = float(np.nanmax(d)) if np.isfinite(d).any() else np.inf, ctx.threshold(rnd)
    admitted = int(np.sum(verdict == cue_registry.ADMITTED))
    first, last = int(kept[0]), int(kept[-1])
    how = (f"boxes overlap in {int(np.sum(d == 0))} of {len(kept)} frames" if ctx.params.distance == "gap"
           else f"centre distance up to {dmax:.3f}")
    passed = dmax <= thr and admitted == len(kept) and bool(chosen.all())
    yield Evidence("hand_object",
                   f"{hand}–{name} linked in {len(kept)} frames ({first}–{last}), distance ≤ "
                   f"{dmax:.3f} {at_most(dmax, thr)} {thr:g} × diagonal; every active cue admitted it in "
                   f"{admitted} of {len(kept)} frames{_refusals(rnd, verdict)}; {how}{ctx.cue_text(h, kept)}",
                   passed, hand, name, (first, last), dmax, thr)
    yield _k_evidence("K1", f"{hand}–{name}", rnd.chosen[:, h] == t, ctx.p.kept_object[:, h] == t,
                      rnd.run[:, h], ctx.k(rnd), span, hand, name)
    moved = ctx.moved(t, kept)
    still = moved < STILL
    yield Evidence("motion",
                   (f"{name} never moved while linked to {hand} (its centre stays within {moved:.3f} × diagonal): "
                    "the boxes overlap in the image, but nothing shows a grasp — a cue, not a filter of the papers")
                   if still else f"{name} moved up to {moved:.3f} × diagonal while linked to {hand}",
                   not still, hand, name, (first, last), threshold=STILL)


def _k_evidence(stage: str, pair: str, chosen: np.ndarray, kept: np.ndarray, run: np.ndarray, k: int,
                span: np.ndarray, hand: str, name: str) -> Evidence:
    """A K filter over ``span``: the runs it kept (each at least K long) and the shorter ones it dropped,
    as the lengths the stage counted (``Round.run``)."""
    window = np.zeros(len(chosen), dtype=bool)
    window[span] = True
    kept_runs = [int(run[a]) for a, _ in runs.spans(chosen & kept & window)]
    dropped = [int(run[a]) for a, _ in runs.spans(chosen & ~kept & window)]
    shortest = min(kept_runs, default=0)
    note = f"; {len(dropped)} shorter run(s) dropped ({', '.join(map(str, dropped[:5]))} frames)" if dropped else ""
    hit = np.flatnonzero(chosen & kept & window)
    frames = (int(hit[0]), int(hit[-1])) if len(hit) else None
    return Evidence(stage, f"{pair}: shortest kept run {shortest} frames {at_least(shortest, k)} {stage} = {k}{note}",
                    bool(kept_runs) and shortest >= k, hand, name, frames, threshold=k)


def tool_object_evidence(ctx: Context, held: Sequence[tuple[int, int]], tool: int, target: int,
                         span: np.ndarray) -> Iterator[Evidence]:
    """Round 2: the tool's kept link to the acted-on object, from the hand that
    holds either one (for two hands, whichever was seen acting on the other)."""
    rnd, found = ctx.round2, False
    for h, anchor in held:
        other = target if anchor == tool else tool if anchor == target else None
        if other is None:
            continue
        link = rnd.link(h, other, anchor)
        at = _in(link.frames, span) & (ctx.p.kept_object[link.frames, h] == anchor) \
            & (ctx.p.kept_target[link.frames, h] == other)
        frames = link.frames[at]
        if not len(frames):
            continue
        found = True
        d, verdict = link.distance[at], link.verdict[at]
        dmax, thr = float(np.nanmax(d)) if np.isfinite(d).any() else np.inf, ctx.threshold(rnd)
        admitted = int(np.sum(verdict == cue_registry.ADMITTED))
        hand, pair = ctx.hand_tokens[h], f"{ctx.obj(anchor)}–{ctx.obj(other)}"
        yield Evidence("tool_object",
                       f"{pair} (tool of {hand}) linked in {len(frames)} frames ({frames[0]}–{frames[-1]}), "
                       f"distance ≤ {dmax:.3f} {at_most(dmax, thr)} {thr:g} × diagonal; every active cue admitted "
                       f"it in {admitted} of {len(frames)} frames{_refusals(rnd, verdict)}",
                       dmax <= thr and admitted == len(frames) and bool(link.chosen[at].all()),
                       hand, pair, (int(frames[0]), int(frames[-1])), dmax, thr)
        holding = ctx.p.kept_object[:, h] == anchor
        yield _k_evidence("K2", pair, holding & (rnd.chosen[:, h] == other),
                          holding & (ctx.p.kept_target[:, h] == other), rnd.run[:, h], ctx.k(rnd), span, hand, pair)
    if not found:
        yield Evidence("tool_object", f"no kept link between {ctx.obj(tool)} and {ctx.obj(target)} "
                       f"in frames {span[0]}–{span[-1]}", False, None, f"{ctx.obj(tool)}–{ctx.obj(target)}")


def interaction_evidence(ctx: Context, s: Sentence, held: Sequence[tuple[int, int]], span: np.ndarray) -> Evidence:
    """Alg. 2's run: the frames its mask marked for these hands and objects, and
    the longest run it compared with q1, q2 or (one hand) K2."""
    first, last = int(span[0]), int(span[-1])
    window = np.zeros(ctx.det.num_frames, dtype=bool)
    window[span] = True
    if s.kind is SentenceKind.ONE_HAND:
        (h, tool), target = held[0], ctx.slot_of_track(s.target)
        rec = ctx.found.free
        free = (rec.free(h, tool, target) if rec is not None else np.zeros_like(window)) & window
        longest = int(rec.run[free, h].max(initial=0)) if rec is not None else 0
        k = ctx.params.k2
        return Evidence("K2", f"{ctx.hand_tokens[h]} acted with {ctx.obj(tool)} on {ctx.obj(target)} while no "
                        f"hand held {ctx.obj(target)}: {int(free.sum())} frames, longest run "
                        f"{longest} {at_least(longest, k)} K2 = {k} (one-hand rule)", longest >= k,
                        ctx.hand_tokens[h], ctx.obj(target), (first, last), threshold=k)
    slot = dict(held)
    a, b = (h for h, _ in held)
    what = {"holding": "one held what the other acted on", "handover": "both held the same object",
            "two_hands": "one hand's object acted on the other's"}[s.kind.value]
    who = f"{ctx.hand_tokens[a]}+{ctx.hand_tokens[b]}"
    two_persons = s.kind in (SentenceKind.HOLDING, SentenceKind.HANDOVER)
    name, q = ctx.q(two_persons)
    rec = ctx.found.between(a, b)
    if rec is None:
        return Evidence(name, f"{ctx.hand_tokens[a]} & {ctx.hand_tokens[b]} were never examined together",
                        False, who, None, (first, last))
    mask = rec.through(slot[rec.hands[0]], slot[rec.hands[1]]) & window
    longest = int(rec.run[mask].max(initial=0))
    kind = "" if rec.two_persons == two_persons else \
        f" — but Alg. 2 examined them as {'two persons' if rec.two_persons else 'one person'}"
    return Evidence(name, f"{ctx.hand_tokens[a]} & {ctx.hand_tokens[b]}: {what} for {int(mask.sum())} "
                    f"frames, longest run {longest} {at_least(longest, q)} {name} = {q}{kind}",
                    longest >= q and not kind, who, None, (first, last), threshold=q)


def construction_evidence(ctx: Context, s: Sentence) -> Evidence:
    """Sentence construction's own record of the interaction this sentence tells."""
    mine = [t for t in ctx.told if t.outcome == "told" and same_sentence(t.sentence, s)]
    rivals = [t for t in ctx.told if t.outcome == "outranked" and t.by is not None and same_sentence(t.by, s)]
    covered = [t for t in ctx.told if t.outcome == "covered" and t.by is not None and same_sentence(t.by, s)]
    if not mine:
        return Evidence("sentences", "sentence construction has no record of telling this sentence", False)
    it = mine[0].interaction
    notes = [mine[0].rule] if mine[0].rule else []
    longest_rival = max((t.interaction.frames for t in rivals), default=0)
    if rivals:
        notes.append(f"the longest-lasting of {len(rivals) + 1} hand combinations ({it.frames} frames "
                     f"{at_least(it.frames, longest_rival)} {longest_rival})")
    if covered:
        notes.append(f"tells {len(covered)} one-hand action(s) too (the most specific form)")
    return Evidence("sentences", f"one sentence for the {it.kind.value.replace('_', ' ')} interaction of frames "
                    f"{it.start}–{it.end}" + ("; " + "; ".join(notes) if notes else ""),
                    len(mine) == 1 and it.frames >= longest_rival, frames=(it.start, it.end))


def same_sentence(a: Sentence, b: Sentence) -> bool:
    """The same sentence before and after parsing (a parse fills in a copy)."""
    return (a.tokens, a.start, a.end) == (b.tokens, b.start, b.end)


def label_evidence(ctx: Context, named: Sequence[tuple[int | None, str | None]]) -> Iterator[Evidence]:
    """Each object's normalised belief (Alg. 1, lines 36-39): its top label is the sentence's word."""
    for t, word in named:
        if t is None:
            continue
        b = ctx.p.belief[t]
        order = np.argsort(-b, kind="stable")[:3]
        dist = ", ".join(f"{ctx.det.labels[i]} {b[i]:.2f}" for i in order if b[i] > 0)
        top = ctx.label(t)
        yield Evidence("labels", f"{ctx.obj(t)}: label belief over its linked frames {dist}"
                       + ("" if top == word else f" — but the sentence says {word}"), top == word, object=ctx.obj(t))


def cause(s: Sentence, evidence: Sequence[Evidence]) -> str:
    """One line for a sentence the truth does not expect: the links it rests on, and any warning cue."""
    links = [e for e in evidence if e.stage in ("hand_object", "tool_object") and e.passed]
    still = [e for e in evidence if e.stage == "motion" and not e.passed]
    parts = []
    for e in links:
        d = f"distance ≤ {e.distance_max:.3f} (threshold {e.threshold:g})"
        parts.append(f"{e.object} ({'tool link' if e.stage == 'tool_object' else 'held by ' + e.hand}, "
                     f"frames {e.frames[0]}–{e.frames[1]}, {d})")
    text = f"“{' '.join(s.tokens)}” is not in the truth. It rests on " + " and ".join(parts) + "."
    for e in still:
        text += (f" {e.object} never moved while linked to {e.hand}: the boxes overlap in the image, "
                 "nothing shows the hand moving it.")
    return text
