"""An expected sentence the run lacks: the first stage that rejected its best candidate.

The expected tokens are read into the hands and objects they need
(``forms.wanted``); each need is then looked up in the stages' records, in
pipeline order, and the first that failed is reported with the numbers it
compared ("LH_P1–bowl_6 lasted 4 frames < K1 = 5"). Which track a label in
the truth means is the one guess made here (``candidates``): every track that
looks like it is tried, and the miss that got furthest is told.
"""

from __future__ import annotations

import numpy as np

from .. import cues as cue_registry
from .. import runs
from ..pairing import NO_CANDIDATE, Round
from ..types import SentenceKind
from .context import Context, at_least, cue_values
from .forms import Want, wanted
from .model import STAGES, Miss


def nearest_miss(ctx: Context, tokens: tuple[str, ...]) -> Miss:
    want = wanted(tokens)
    if want is None:
        return Miss(tokens, "sentences", "not a sentence form of Alg. 2 (cannot tell its hands and objects)")
    for hand in want.hands:
        if hand not in ctx.hand_tokens:
            return Miss(tokens, "detections", f"no hand {hand} in the detections")
    chosen: dict[tuple[str, str], int] = {}
    for hand, label in want.holds:
        result = best_hold(ctx, ctx.hand_tokens.index(hand), label)
        if isinstance(result, Miss):
            return _as(tokens, result)
        chosen[(hand, label)] = result
    if want.tool_link is not None:
        (tool_hand, tool_label), (target_hand, target_label) = want.tool_link
        miss = check_tool_link(ctx, ctx.hand_tokens.index(tool_hand), chosen[(tool_hand, tool_label)],
                               None if target_hand is None else ctx.hand_tokens.index(target_hand),
                               chosen.get((target_hand, target_label)), target_label)
        if miss is not None:
            return _as(tokens, miss)
    free_target = None
    if want.kind is SentenceKind.ONE_HAND:
        found = check_free_target(ctx, want, chosen)
        if isinstance(found, Miss):
            return _as(tokens, found)
        free_target = found
    else:
        miss = check_interaction(ctx, want, chosen)
        if miss is not None:
            return _as(tokens, miss)
    for (hand, label), t in chosen.items():
        if ctx.label(t) != label:
            b = ctx.p.belief[t]
            idx = ctx.det.labels.index(label) if label in ctx.det.labels else None
            have = f"{b[idx]:.2f}" if idx is not None else "0 (not a label of this clip)"
            return Miss(tokens, "labels", f"track {ctx.det.tracks[t]} is linked as expected but its top label is "
                        f"{ctx.label(t)} ({b.max():.2f}), not {label} ({have})",
                        measured=float(b[idx]) if idx is not None else 0.0, threshold=float(b.max()),
                        passed=False)
    if want.action is not None and want.tool_link is not None:
        tool = chosen[want.tool_link[0]]
        target = chosen.get(want.tool_link[1]) if want.tool_link[1][0] is not None else free_target
        if target is not None:
            probs = ctx.aligned.predict(ctx.p.belief[tool], ctx.p.belief[target])
            top = ctx.aligned.actions[int(np.argmax(probs))]
            if top != want.action:
                mine = probs[ctx.aligned.actions.index(want.action)] if want.action in ctx.aligned.actions else 0.0
                return Miss(tokens, "eq1", f"P({want.action} | {ctx.label(tool)}, {ctx.label(target)}) = "
                            f"{mine:.2f} < P({top}) = {probs.max():.2f}", measured=float(mine),
                            threshold=float(probs.max()), passed=False)
    for t in ctx.told:
        if t.sentence.tokens == tokens and t.by is not None:
            how = (f"another hand combination of the same interaction lasted longer (“{' '.join(t.by.tokens)}”, "
                   f"not {t.interaction.frames} frames): one sentence per interaction" if t.outcome == "outranked"
                   else f"“{' '.join(t.by.tokens)}” already tells it in its more specific form")
            return Miss(tokens, "sentences", f"frames {t.interaction.start}–{t.interaction.end}: {how}",
                        (t.interaction.start, t.interaction.end))
    made = [" ".join(s.tokens) for s in ctx.r.sentences if {h.token for h in s.hands} & set(want.hands)]
    return Miss(tokens, "sentences", "every stage passed; sentence construction reported these hands as "
                + ("; ".join(f"“{m}”" for m in made) if made else "nothing")
                + " (one sentence per interaction, most specific form)")


def _as(tokens: tuple[str, ...], miss: Miss) -> Miss:
    return Miss(tokens, miss.stage, miss.detail, miss.frames, miss.passed, miss.measured, miss.threshold)


def candidates(ctx: Context, label: str) -> list[int]:
    """The tracks a truth's label may mean: any that looks like it (mean probability
    at least 0.1 where seen, or its top label), most alike first."""
    if label not in ctx.det.labels:
        return []
    li = ctx.det.labels.index(label)
    probs, present = ctx.det.object_probs_filled, ctx.det.object_present
    out = []
    for t in range(len(ctx.det.tracks)):
        seen = probs[present[:, t], t]
        if not len(seen):
            continue
        if seen.mean(axis=0)[li] >= 0.1 or int(ctx.p.top_labels[t]) == li:
            out.append(t)
    return sorted(out, key=lambda t: -probs[ctx.det.object_present[:, t], t, li].mean())


def _furthest(misses: list[Miss]) -> Miss:
    return min(misses, key=lambda m: (-STAGES.index(m.stage), m.detail))


def best_hold(ctx: Context, h: int, label: str) -> int | Miss:
    """The track of ``label`` that hand h holds (kept), or the nearest miss over the candidates."""
    cands = candidates(ctx, label)
    if not cands:
        return Miss((), "detections", f"no object track looks like a {label}")
    misses = []
    for t in cands:
        if np.any(ctx.p.kept_object[:, h] == t):
            return t
        misses.append(link_miss(ctx, ctx.round1, ctx.hand_tokens[h], ctx.obj(t), h, t, None,
                                "hand_object", "K1"))
    return _furthest(misses)


def link_miss(ctx: Context, rnd: Round, who: str, name: str, hand: int, value: int, anchor: int | None,
              distance_stage: str, k_stage: str) -> Miss:
    """Why ``hand`` (round 2: holding tool slot ``anchor``) never kept its link to
    object ``value``, from the round's record: too short a run, a cue's refusal,
    a nearer object, or too far."""
    chosen = rnd.chosen[:, hand] == value
    if anchor is not None:
        chosen &= ctx.p.kept_object[:, hand] == anchor
    k, threshold = ctx.k(rnd), ctx.threshold(rnd)
    if chosen.any():
        start, end = max(runs.spans(chosen), key=lambda s: (rnd.run[s[0], hand], -s[0]))
        n = int(rnd.run[start, hand])
        return Miss((), k_stage, f"{who}–{name} lasted {n} frames {at_least(n, k)} {k_stage} = {k} "
                    f"(its longest run, frames {start}–{start + n - 1})", (start, start + n - 1),
                    passed=n >= k, measured=n, threshold=k)
    link = rnd.link(hand, value, anchor)
    candidate = link.verdict != NO_CANDIDATE
    if not candidate.any():
        return Miss((), distance_stage, f"{who} and {name} are never both detected (above the score filters) "
                    "in the same frame", measured=0, threshold=1)
    within = candidate & (link.verdict != rnd.gate)
    if within.any():
        frames = link.frames[within]
        f = int(frames[0])
        admitted = link.verdict[within] == cue_registry.ADMITTED
        refusals = [(rnd.cues[i], link.frames[within][link.verdict[within] == i],
                     link.refused_value[within][link.verdict[within] == i])
                    for i in np.unique(link.verdict[within]) if i >= 0]
        said = "; ".join(f"the {cue} cue refused it in {len(at)} of them (first {int(at[0])}, "
                         f"{cue_values(cue, values)})" for cue, at, values in refusals)
        if not admitted.any():
            return Miss((), distance_stage, f"{who}–{name} within the threshold in {len(frames)} frames "
                        f"(first {f}) but {said}", (int(frames[0]), int(frames[-1])),
                        measured=0, threshold=1)
        rest = int(frames[admitted][0])
        return Miss((), distance_stage, f"{who}–{name} within the threshold in {len(frames)} frames "
                    f"(first {f}) but another object was always nearer"
                    + (f" where no cue refused it (first {rest}); {said}" if refusals else ""), (f, f),
                    measured=int(np.sum(link.chosen)), threshold=1)
    d = np.where(candidate, link.distance, np.nan)
    i = int(np.nanargmin(d))
    f, closest = int(link.frames[i]), float(d[i])
    return Miss((), distance_stage, f"{who}–{name} never within the threshold: closest {closest:.3f} > "
                f"{threshold:g} × diagonal (frame {f}, {closest - threshold:.3f} too far)", (f, f),
                passed=closest <= threshold, measured=closest, threshold=threshold)


def check_tool_link(ctx: Context, h: int, tool: int, other_hand: int | None, target: int | None,
                    target_label: str) -> Miss | None:
    """Round 2: hand h's tool on ``target`` (or, for two hands, either object on the other)."""
    targets = [target] if target is not None else candidates(ctx, target_label)
    if not targets:
        return Miss((), "detections", f"no object track looks like a {target_label}")
    pairs = [(h, tool, t) for t in targets if t != tool]
    if other_hand is not None and target is not None:
        pairs.append((other_hand, target, tool))
    misses = []
    for hand, held, t in pairs:
        if np.any((ctx.p.kept_object[:, hand] == held) & (ctx.p.kept_target[:, hand] == t)):
            return None
        misses.append(link_miss(ctx, ctx.round2, f"{ctx.obj(held)} (tool of {ctx.hand_tokens[hand]})", ctx.obj(t),
                                hand, t, held, "tool_object", "K2"))
    return _furthest(misses) if misses else Miss((), "tool_object", "the tool and its target are one track")


def check_free_target(ctx: Context, want: Want, chosen: dict) -> int | Miss | None:
    """A one-hand sentence's Alg. 2 run: the target its tool acted on while free (no hand holding it)
    for K2 frames, from the record (``Result.found.free``); a Miss when the link was made but not kept
    free long enough; None when no candidate target was ever linked."""
    (hand, tool_label), = want.holds
    h = ctx.hand_tokens.index(hand)
    tool = chosen[(hand, tool_label)]
    rec = ctx.found.free
    for t in candidates(ctx, want.free_label):
        free = rec.free(h, tool, t) if rec is not None else np.zeros(ctx.det.num_frames, dtype=bool)
        longest = int(rec.run[free, h].max(initial=0)) if rec is not None else 0
        k = ctx.params.k2
        if longest >= k:
            return t
        if np.any((ctx.p.kept_object[:, h] == tool) & (ctx.p.kept_target[:, h] == t)):
            holders = sorted({ctx.hand_tokens[x] for x in range(len(ctx.det.hands))
                              if np.any(ctx.p.kept_object[:, x] == t)})
            return Miss((), "K2", f"{hand} acted with {ctx.obj(tool)} on {ctx.obj(t)} but the free frames "
                        f"(no hand holding {ctx.obj(t)}) last at most {longest} {at_least(longest, k)} K2 = "
                        f"{k}; held by {', '.join(holders) or 'nobody'}", passed=longest >= k,
                        measured=longest, threshold=k)
    return None


def check_interaction(ctx: Context, want: Want, chosen: dict) -> Miss | None:
    """Alg. 2's run for the wanted two hands and objects, from its record (``Result.found``)."""
    a_tok, b_tok = want.pair
    a, b = ctx.hand_tokens.index(a_tok), ctx.hand_tokens.index(b_tok)
    two_persons = want.kind in (SentenceKind.HOLDING, SentenceKind.HANDOVER)
    name, q = ctx.q(two_persons)
    slot = {ctx.hand_tokens.index(hand): chosen[(hand, label)] for hand, label in want.holds}
    rec = ctx.found.between(a, b)
    if rec is None or rec.two_persons != two_persons:
        return Miss((), name, f"{a_tok} and {b_tok} are not hands Alg. 2 examines for a "
                    f"{want.kind.value.replace('_', ' ')} sentence ("
                    + ("two persons" if two_persons else "one person's two hands") + ")", measured=0, threshold=q)
    objs = (slot[rec.hands[0]], slot[rec.hands[1]])
    mask = rec.through(*objs)
    longest = int(rec.run[mask].max(initial=0))
    if longest >= q:
        return None
    if longest == 0:
        return Miss((), name, f"{a_tok} and {b_tok} never held {ctx.obj(slot[a])} and {ctx.obj(slot[b])} "
                    "at the same time with one acting on the other", measured=0, threshold=q)
    start, end = max(runs.spans(mask), key=lambda s: (rec.run[s[0]], -s[0]))
    return Miss((), name, f"{a_tok} & {b_tok} on {ctx.obj(slot[a])}/{ctx.obj(slot[b])} lasted {longest} "
                f"frames {at_least(longest, q)} {name} = {q}", (start, end),
                passed=longest >= q, measured=longest, threshold=q)
