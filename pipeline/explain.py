"""Why each sentence exists, and why an expected one does not: the chain of evidence.

A researcher who sees a wrong sentence needs the frames and the rule that
made it. ``explain(result)`` walks each sentence back through the stages
that produced it — the round 1 hand–object links (distance against the
threshold, then the K1 run), the round 2 tool–object link (threshold, K2),
the interaction run (q1 for two persons, q2 for two hands, K2 free frames for
one hand), the objects' labels, eq. (1) and the tree — with the frames and the
numbers each stage saw. For a sentence the truth expects but the run lacks,
``missing`` walks the same stages and reports the first one that rejected
its best candidate, and by how much ("LH_P1–bowl_6 lasted 4 frames < K1 = 5").

One cue is not a stage of the papers but explains their classic failure
(Fig. 4 (l)): whether a linked object ever *moved* while linked. A hand box
overlapping a bowl it never touches pairs with it; the bowl then never moves.

Pure: a function of a ``Result`` (and the caller's verdict), numpy only.
Per-frame contact cues (``Pairing.cues``: name → ``[frame, hand]`` values),
when a pairing carries them, are summarised over each link's frames; a link
the distance allowed but an active cue refused is reported as that cue's
refusal, with what it saw (``cue_refusals``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from . import cues as cue_registry
from . import markup
from .geometry import box_distance
from .pairing import NONE, cue_pairs, run_lengths, usable
from .result import Result
from .types import COLLABORATIONS, HAND_OWNER_RULE_TEXT, HAND_OWNER_RULES, SentenceKind, is_hand_token

#: An object whose centre stays within this fraction of the frame diagonal of
#: where it was while linked counts as "never moved" (detector jitter is below it).
STILL = 0.01

#: The stages in pipeline order; a missing sentence is reported at the first that rejected it.
STAGES = ("detections", "hand_object", "K1", "tool_object", "K2", "q1", "q2", "labels", "eq1",
          "sentences", "tree")


@dataclass(frozen=True)
class Evidence:
    """One link in the chain: a stage, what it looked at, and whether it passed."""

    stage: str
    detail: str
    passed: bool
    hand: str | None = None
    object: str | None = None
    frames: tuple[int, int] | None = None
    distance_max: float | None = None   # × frame diagonal
    threshold: float | None = None      # × diagonal for distances, frames for K and q

    def to_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "hand": self.hand, "object": self.object,
                "frames": list(self.frames) if self.frames is not None else None,
                "distance_max": None if self.distance_max is None else round(self.distance_max, 6),
                "threshold": self.threshold, "passed": self.passed, "detail": self.detail}


@dataclass(frozen=True)
class SentenceExplanation:
    index: int                 # 1-based, as in the recording's sentences/N
    tokens: tuple[str, ...]
    start: int
    end: int
    evidence: tuple[Evidence, ...]
    wrong: bool = False        # the truth does not expect it
    cause: str = ""            # one line: what made it, in words (wrong sentences)

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "tokens": list(self.tokens), "start": self.start, "end": self.end,
                "evidence": [e.to_dict() for e in self.evidence]}


@dataclass(frozen=True)
class Miss:
    """An expected sentence the run lacks: the stage that rejected it and why."""

    tokens: tuple[str, ...]
    stage: str
    detail: str
    frames: tuple[int, int] | None = None   # where to look, when there is a place

    @property
    def text(self) -> str:
        return " ".join(self.tokens)

    def to_dict(self) -> dict[str, Any]:
        return {"tokens": list(self.tokens), "stage": self.stage, "detail": self.detail}


@dataclass(frozen=True)
class Explanation:
    sentences: tuple[SentenceExplanation, ...]
    missing: tuple[Miss, ...] = ()
    change_frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def to_dict(self) -> dict[str, Any]:
        return {"sentences": [s.to_dict() for s in self.sentences],
                "missing": [m.to_dict() for m in self.missing]}


# --- entry point ------------------------------------------------------------

def explain(result: Result, missing: Sequence[Sequence[str]] = (),
            extra: Sequence[Sequence[str]] = ()) -> Explanation:
    """The evidence of every sentence of ``result``; the nearest miss of each
    ``missing`` token list (expected, not generated); ``extra`` marks the
    generated sentences the truth does not expect (their cause is spelled out)."""
    ctx = _Context(result)
    wrong = {tuple(t) for t in extra}
    sentences = []
    for n, s in enumerate(result.sentences, 1):
        evidence = tuple(ctx.sentence_evidence(s))
        is_wrong = tuple(s.tokens) in wrong
        sentences.append(SentenceExplanation(n, tuple(s.tokens), s.start, s.end, evidence, is_wrong,
                                             _cause(s, evidence) if is_wrong else ""))
    misses = tuple(ctx.nearest_miss(tuple(t)) for t in missing)
    return Explanation(tuple(sentences), misses, link_change_frames(result))


def link_change_frames(result: Result) -> np.ndarray:
    """Frames at which any kept link (round 1 or round 2) was made or dropped."""
    p = result.pairing
    if not p.kept_object.size:
        return np.zeros(0, dtype=int)
    links = np.concatenate([p.kept_object, p.kept_target], axis=1)
    changed = np.any(links[1:] != links[:-1], axis=1)
    first = np.any(links[:1] != NONE, axis=1)
    return np.flatnonzero(np.concatenate([first, changed]))


def link_changes(result: Result, frame: int) -> list[str]:
    """What changed at ``frame`` (one of ``link_change_frames``): each kept link made or
    dropped there, as ``"LH_P1 took bowl_6"`` / ``"spoon_2 let go of pot_1"``."""
    p, ctx = result.pairing, _Context(result)
    out = []
    for kept, verb_on, verb_off, first in ((p.kept_object, "took", "let go of", None),
                                           (p.kept_target, "reached", "left", p.kept_object)):
        for h, token in enumerate(ctx.hand_tokens):
            now = int(kept[frame, h])
            before = int(kept[frame - 1, h]) if frame > 0 else NONE
            if now == before:
                continue
            def who(f: int) -> str:   # round 2's subject is the tool the hand held at that frame
                return token if first is None else ctx.obj(int(first[f, h]))
            if before != NONE:
                out.append(f"{who(frame - 1)} {verb_off} {ctx.obj(before)}")
            if now != NONE:
                out.append(f"{who(frame)} {verb_on} {ctx.obj(now)}")
    return out


# --- the stages ----------------------------------------------------------------

class _Context:
    def __init__(self, result: Result):
        self.r = result
        self.det, self.p, self.params = result.detections, result.pairing, result.params
        self.diag = self.det.clip.diagonal
        self.cues = self.p.cues  # measured when a sentence's text first reads them, not all up front
        self.aligned = result.actions.aligned(self.det.labels)
        self.hand_tokens = [h.token for h in self.det.hands]
        self.hand_present, self.object_present = self.det.hand_present, self.det.object_present

    # names
    def label(self, slot: int) -> str:
        return self.det.labels[int(np.argmax(self.p.belief[slot]))]

    def obj(self, slot: int) -> str:
        return f"{self.label(slot).replace(' ', '_')}_{self.det.tracks[slot]}"

    def slot_of_track(self, track: int | None) -> int | None:
        return None if track is None else self.det.tracks.index(track)

    # geometry
    def hand_distance(self, h: int, t: int, frames=slice(None)) -> np.ndarray:
        """Hand h to object t in ``frames``, × diagonal; NaN where either is absent."""
        d = box_distance(self.det.hand_box[frames, h], self.det.object_box[frames, t], self.params.distance)
        both = self.hand_present[frames, h] & self.object_present[frames, t]
        return np.where(both, d, np.nan) / self.diag

    def tool_distance(self, tool: int, t: int, frames=slice(None)) -> np.ndarray:
        d = box_distance(self.det.object_box[frames, tool], self.det.object_box[frames, t], self.params.distance)
        both = self.object_present[frames, tool] & self.object_present[frames, t]
        return np.where(both, d, np.nan) / self.diag

    def moved(self, t: int, frames: np.ndarray) -> float:
        """How far object t's centre strays from its median position over ``frames``, × diagonal."""
        boxes = self.det.object_box[frames, t]
        boxes = boxes[~np.isnan(boxes).any(axis=1)]
        if not len(boxes):
            return 0.0
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        return float(np.max(np.hypot(*(centres - np.median(centres, axis=0)).T)) / self.diag)

    def cue_text(self, h: int, frames: np.ndarray) -> str:
        parts = []
        for name, values in sorted(self.cues.items()):
            v = np.asarray(values, dtype=float)
            if v.ndim != 2 or v.shape[0] <= frames.max(initial=-1) or v.shape[1] <= h:
                continue
            col = v[frames, h]
            col = col[np.isfinite(col)]
            if len(col):
                parts.append(f"{name} {_cue_range(name, col)}")
        return ("; cues: " + ", ".join(parts)) if parts else ""

    def cue_refusals(self, round: int, anchor: int, t: int, frames: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(cue, frames, values) for each active cue of ``round`` that refuses the
        link from ``anchor`` (round 1 a hand, round 2 a tool's slot) to object
        ``t`` in some of ``frames``: measured here, by the cue itself, since
        ``Pairing.cues`` holds only the links reported (the chosen or nearest)."""
        if not len(frames):
            return []
        hand_ok, object_ok = usable(self.det, self.params)
        pairs = cue_pairs(self.det, round, hand_ok, object_ok)
        frames = np.asarray(frames)
        cells = cue_registry.Cells(pairs, frames, np.full(len(frames), anchor), np.full(len(frames), t))
        out = []
        for cue in cue_registry.of_round(round):
            if not cue.active(self.params):
                continue
            values = np.asarray(cue.measure(cells, self.params), dtype=float)
            refused = ~np.asarray(cue.admits(values, self.params), dtype=bool)
            if refused.any():
                out.append((cue.name, frames[refused], values[refused]))
        return out

    # --- a generated sentence, stage by stage ---
    def sentence_evidence(self, s):
        span = np.arange(s.start, s.end + 1)
        hands = [self.det.hands.index(h) for h in s.hands]
        tool, target = self.slot_of_track(s.tool), self.slot_of_track(s.target)
        if s.kind is SentenceKind.HANDOVER:
            holds = [(h, target) for h in hands]
        elif s.kind is SentenceKind.ONE_HAND:
            holds = [(hands[0], tool)]
        elif s.kind is SentenceKind.HOLDING:          # hands = (holder, user)
            holds = [(hands[0], target), (hands[1], tool)]
        else:                                          # TWO_HANDS: hands = (user, holder)
            holds = [(hands[0], tool), (hands[1], target)]
        yield from self.owner_evidence(hands, span)
        for h, t in holds:
            yield from self.hand_object_evidence(h, t, span)
        if tool is not None:
            yield from self.tool_object_evidence(holds, tool, target, span)
        yield self.interaction_evidence(s, hands, tool, target, span)
        yield from self.label_evidence([t for t in (tool, target) if t is not None])
        if s.action_probs is not None:
            order = np.argsort(-s.action_probs, kind="stable")[:3]
            dist = ", ".join(f"{self.aligned.actions[i]} {s.action_probs[i]:.2f}" for i in order)
            yield Evidence("eq1", f"P(action | {self.label(tool)}, {self.label(target)}): {dist}", True,
                           object=f"{self.obj(tool)}→{self.obj(target)}")
        if s.parse is not None:
            yield Evidence("tree", f"{s.parse.grammar}, log p = {s.parse.log_prob:.3f}: {s.parse.bracketed}",
                           True)
        else:
            yield Evidence("tree", f"no parse: {getattr(s, 'parse_error', None) or 'the grammar derives no tree'}",
                           False)

    def owner_evidence(self, hands: Sequence[int], span: np.ndarray):
        """Which rule gave each hand its person and side, as the detector stored it
        (``Detections.hand_assigned``; nothing when the detections do not say)."""
        assigned = self.det.hand_assigned
        if assigned is None:
            return
        for h in hands:
            seen = self.det.hand_present[span, h]
            codes = assigned[span[seen], h]
            said = codes[~np.isnan(codes)].astype(int)
            if not len(said):
                continue
            counts = np.bincount(said, minlength=len(HAND_OWNER_RULES))
            rules = "; ".join(f"{HAND_OWNER_RULES[i]} ({HAND_OWNER_RULE_TEXT[HAND_OWNER_RULES[i]]}) in "
                              f"{counts[i]} frame(s)" for i in np.argsort(-counts, kind="stable") if counts[i])
            unsaid = f"; not said in {int(seen.sum()) - len(said)}" if int(seen.sum()) > len(said) else ""
            yield Evidence("detections", f"{self.hand_tokens[h]}: person and side by {rules}{unsaid}", True,
                           self.hand_tokens[h], frames=(int(span[0]), int(span[-1])))

    def hand_object_evidence(self, h: int, t: int, span: np.ndarray):
        hand, name = self.hand_tokens[h], self.obj(t)
        kept = span[self.p.kept_object[span, h] == t]
        if not len(kept):
            yield Evidence("hand_object", f"{hand}–{name} has no kept link in frames {span[0]}–{span[-1]}",
                           False, hand, name)
            return
        d = self.hand_distance(h, t, kept)
        thr = self.params.hand_object_threshold
        overlap = int(np.sum(d == 0))
        first, last = int(kept[0]), int(kept[-1])
        how = f"boxes overlap in {overlap} of {len(kept)} frames" if self.params.distance == "gap" else \
            f"centre distance up to {np.nanmax(d):.3f}"
        yield Evidence("hand_object",
                       f"{hand}–{name} linked in {len(kept)} frames ({first}–{last}), distance ≤ "
                       f"{np.nanmax(d):.3f} ≤ {thr:g} × diagonal; {how}{self.cue_text(h, kept)}",
                       True, hand, name, (first, last), float(np.nanmax(d)), thr)
        lengths = self._kept_runs(self.p.raw_object[:, h], self.p.kept_object[:, h], t, span)
        dropped = self._dropped_runs(self.p.raw_object[:, h], self.p.kept_object[:, h], t, span)
        note = f"; {len(dropped)} shorter run(s) dropped ({', '.join(map(str, dropped[:5]))} frames)" if dropped else ""
        yield Evidence("K1", f"{hand}–{name}: shortest kept run {min(lengths)} frames ≥ K1 = {self.params.k1}{note}",
                       True, hand, name, (first, last), threshold=self.params.k1)
        moved = self.moved(t, kept)
        still = moved < STILL
        yield Evidence("motion",
                       (f"{name} never moved while linked to {hand} (its centre stays within {moved:.3f} × diagonal): "
                        "the boxes overlap in the image, but nothing shows a grasp — a cue, not a filter of the papers")
                       if still else f"{name} moved up to {moved:.3f} × diagonal while linked to {hand}",
                       not still, hand, name, (first, last), threshold=STILL)

    def tool_object_evidence(self, holds, tool: int, target: int, span: np.ndarray):
        found = False
        for h, held in holds:
            other = target if held == tool else tool if held == target else None
            if other is None:
                continue
            frames = span[(self.p.kept_object[span, h] == held) & (self.p.kept_target[span, h] == other)]
            if not len(frames):
                continue
            found = True
            d = self.tool_distance(held, other, frames)
            thr = self.params.tool_object_threshold
            hand, pair = self.hand_tokens[h], f"{self.obj(held)}–{self.obj(other)}"
            yield Evidence("tool_object",
                           f"{pair} (tool of {hand}) linked in {len(frames)} frames ({frames[0]}–{frames[-1]}), "
                           f"distance ≤ {np.nanmax(d):.3f} ≤ {thr:g} × diagonal",
                           True, hand, pair, (int(frames[0]), int(frames[-1])), float(np.nanmax(d)), thr)
            code_raw = np.where(self.p.raw_target[:, h] != NONE,
                                self.p.kept_object[:, h] * max(len(self.det.tracks), 1) + self.p.raw_target[:, h], NONE)
            code = held * max(len(self.det.tracks), 1) + other
            code_kept = np.where(self.p.kept_target[:, h] != NONE, code_raw, NONE)
            lengths = self._kept_runs(code_raw, code_kept, code, span)
            yield Evidence("K2", f"{pair}: shortest kept run {min(lengths) if lengths else len(frames)} frames "
                           f"≥ K2 = {self.params.k2}", True, hand, pair,
                           (int(frames[0]), int(frames[-1])), threshold=self.params.k2)
        if not found:
            yield Evidence("tool_object", f"no kept link between {self.obj(tool)} and {self.obj(target)} "
                           f"in frames {span[0]}–{span[-1]}", False, None, f"{self.obj(tool)}–{self.obj(target)}")

    def interaction_evidence(self, s, hands, tool, target, span) -> Evidence:
        first, last = int(span[0]), int(span[-1])
        if s.kind is SentenceKind.ONE_HAND:
            h = hands[0]
            free = self._free_frames(h, tool, target, span)
            runs = _runs(free)
            return Evidence("K2", f"{self.hand_tokens[h]} acted with {self.obj(tool)} on {self.obj(target)} while no "
                            f"hand held {self.obj(target)}: {int(free.sum())} frames, longest run "
                            f"{max(runs, default=0)} ≥ K2 = {self.params.k2} (one-hand rule)", True,
                            self.hand_tokens[h], self.obj(target), (first, last), threshold=self.params.k2)
        two_persons = s.kind in (SentenceKind.HOLDING, SentenceKind.HANDOVER)
        q, name = (self.params.q1, "q1") if two_persons else (self.params.q2, "q2")
        a, b = hands
        active = self._together(a, b, two_persons, frames=span)
        runs = _runs(active)
        what = {"holding": "one held what the other acted on", "handover": "both held the same object",
                "two_hands": "one hand's object acted on the other's"}[s.kind.value]
        return Evidence(name, f"{self.hand_tokens[a]} & {self.hand_tokens[b]}: {what} for {int(active.sum())} "
                        f"frames, longest run {max(runs, default=0)} ≥ {name} = {q}", True,
                        f"{self.hand_tokens[a]}+{self.hand_tokens[b]}", None, (first, last), threshold=q)

    def label_evidence(self, slots):
        for t in slots:
            b = self.p.belief[t]
            order = np.argsort(-b, kind="stable")[:3]
            dist = ", ".join(f"{self.det.labels[i]} {b[i]:.2f}" for i in order if b[i] > 0)
            yield Evidence("labels", f"{self.obj(t)}: label belief over its linked frames {dist}", True,
                           object=self.obj(t))

    # --- run helpers ---
    @staticmethod
    def _kept_runs(raw: np.ndarray, kept: np.ndarray, value: int, span: np.ndarray) -> list[int]:
        """Lengths of the kept runs of ``raw == value`` that pass through ``span``."""
        hit = (raw == value) & (kept == value)
        starts = np.flatnonzero(hit & ~np.concatenate([[False], hit[:-1]]))
        ends = np.flatnonzero(hit & ~np.concatenate([hit[1:], [False]]))
        through = (ends >= span[0]) & (starts <= span[-1])
        return (ends[through] - starts[through] + 1).tolist()

    @staticmethod
    def _dropped_runs(raw: np.ndarray, kept: np.ndarray, value: int, span: np.ndarray) -> list[int]:
        mask = (raw == value) & (kept != value)
        return _runs(mask[span])

    def _free_frames(self, h: int, tool: int, target: int, frames=slice(None)) -> np.ndarray:
        kept = self.p.kept_object[frames]
        held = np.any(kept == target, axis=1)
        return (kept[:, h] == tool) & (self.p.kept_target[frames, h] == target) & ~held

    def _together(self, a: int, b: int, two_persons: bool, objects: tuple[int, int] | None = None,
                  frames=slice(None)) -> np.ndarray:
        """The frames in which hands a and b interact as Alg. 2 requires (interactions._between):
        both hold a kept object and they are the same (two persons only) or one acts on the other."""
        oa, ob = self.p.kept_object[frames, a], self.p.kept_object[frames, b]
        ta, tb = self.p.kept_target[frames, a], self.p.kept_target[frames, b]
        both = (oa != NONE) & (ob != NONE)
        same = both & (oa == ob)
        active = (same if two_persons else np.zeros_like(same)) | (both & ~same & ((ta == ob) | (tb == oa)))
        if objects is not None:
            active &= (oa == objects[0]) & (ob == objects[1])
        return active

    # --- an expected sentence the run lacks ---
    def nearest_miss(self, tokens: tuple[str, ...]) -> Miss:
        want = _wanted(tokens)
        if want is None:
            return Miss(tokens, "sentences", "not a sentence form of Alg. 2 (cannot tell its hands and objects)")
        for hand in want.hands:
            if hand not in self.hand_tokens:
                return Miss(tokens, "detections", f"no hand {hand} in the detections")
        chosen: dict[tuple[str, str], int] = {}
        for hand, label in want.holds:
            result = self._best_hold(self.hand_tokens.index(hand), label)
            if isinstance(result, Miss):
                return Miss(tokens, result.stage, result.detail, result.frames)
            chosen[(hand, label)] = result
        if want.tool_link is not None:
            (tool_hand, tool_label), (target_hand, target_label) = want.tool_link
            miss = self._check_tool_link(self.hand_tokens.index(tool_hand), chosen[(tool_hand, tool_label)],
                                         None if target_hand is None else self.hand_tokens.index(target_hand),
                                         chosen.get((target_hand, target_label)), target_label)
            if miss is not None:
                return Miss(tokens, miss.stage, miss.detail, miss.frames)
        miss = self._check_interaction(want, chosen)
        if miss is not None:
            return Miss(tokens, miss.stage, miss.detail, miss.frames)
        for (hand, label), t in chosen.items():
            if self.label(t) != label:
                b = self.p.belief[t]
                idx = self.det.labels.index(label) if label in self.det.labels else None
                have = f"{b[idx]:.2f}" if idx is not None else "0 (not a label of this clip)"
                return Miss(tokens, "labels", f"track {self.det.tracks[t]} is linked as expected but its top label is "
                            f"{self.label(t)} ({b.max():.2f}), not {label} ({have})")
        if want.action is not None and want.tool_link is not None:
            tool = chosen[want.tool_link[0]]
            target = chosen.get(want.tool_link[1]) if want.tool_link[1][0] is not None else want.free_target
            if target is not None:
                probs = self.aligned.predict(self.p.belief[tool], self.p.belief[target])
                top = self.aligned.actions[int(np.argmax(probs))]
                if top != want.action:
                    mine = probs[self.aligned.actions.index(want.action)] if want.action in self.aligned.actions else 0.0
                    return Miss(tokens, "eq1", f"P({want.action} | {self.label(tool)}, {self.label(target)}) = "
                                f"{mine:.2f} < P({top}) = {probs.max():.2f}")
        made = [" ".join(s.tokens) for s in self.r.sentences
                if {h.token for h in s.hands} & set(want.hands)]
        return Miss(tokens, "sentences", "every stage passed; sentence construction reported these hands as "
                    + ("; ".join(f"“{m}”" for m in made) if made else "nothing")
                    + " (one sentence per interaction, most specific form)")

    def _candidates(self, label: str) -> list[int]:
        if label not in self.det.labels:
            return []
        li = self.det.labels.index(label)
        probs = self.det.object_probs_filled
        present = self.object_present
        out = []
        for t in range(len(self.det.tracks)):
            seen = probs[present[:, t], t]
            if not len(seen):
                continue
            mean = seen.mean(axis=0)
            if mean[li] >= 0.1 or int(np.argmax(self.p.belief[t])) == li:
                out.append(t)
        return sorted(out, key=lambda t: -probs[present[:, t], t, li].mean())

    def _best_hold(self, h: int, label: str) -> int | Miss:
        """The track of ``label`` that hand h holds (kept), or the nearest miss over the candidates."""
        hand = self.hand_tokens[h]
        cands = self._candidates(label)
        if not cands:
            return Miss((), "detections", f"no object track looks like a {label}")
        misses = []
        for t in cands:
            if np.any(self.p.kept_object[:, h] == t):
                return t
            misses.append(self._link_miss(hand, self.obj(t), h, self.p.raw_object[:, h], t,
                                          self.hand_distance(h, t), self.params.hand_object_threshold,
                                          "hand_object", "K1", self.params.k1))
        return min(misses, key=lambda m: (-STAGES.index(m.stage), m.detail))

    def _link_miss(self, who: str, name: str, anchor: int, raw: np.ndarray, value: int, dist: np.ndarray,
                   thr: float, distance_stage: str, k_stage: str, k: int) -> Miss:
        """Why ``anchor`` (a hand, or a tool's slot in round 2) never kept its link to
        object ``value``: too short a run, a cue's refusal, a nearer object, or too far."""
        runs_mask = raw == value
        if runs_mask.any():
            lengths = run_lengths(raw[:, None])[:, 0]
            f = int(np.flatnonzero(runs_mask)[np.argmax(lengths[runs_mask])])
            n = int(lengths[f])
            start = f
            while start > 0 and raw[start - 1] == value:
                start -= 1
            return Miss((), k_stage, f"{who}–{name} lasted {n} frames < {k_stage} = {k} "
                        f"(its longest run, frames {start}–{start + n - 1})", (start, start + n - 1))
        finite = np.isfinite(dist)
        if not finite.any():
            return Miss((), distance_stage, f"{who} and {name} are never seen in the same frame")
        within = finite & (dist <= thr)
        if within.any():
            f = int(np.flatnonzero(within)[0])
            frames = np.flatnonzero(within)
            refusals = self.cue_refusals(1 if distance_stage == "hand_object" else 2, anchor, value, frames)
            refused = np.zeros(len(dist), dtype=bool)
            for _, at, _ in refusals:
                refused[at] = True
            said = "; ".join(f"the {cue} cue refused it in {len(at)} of them (first {int(at[0])}, "
                             f"{_cue_values(cue, values)})" for cue, at, values in refusals)
            if refused[frames].all():
                return Miss((), distance_stage, f"{who}–{name} within the threshold in {len(frames)} frames "
                            f"(first {f}) but {said}", (int(frames[0]), int(frames[-1])))
            rest = int(np.flatnonzero(within & ~refused)[0])
            return Miss((), distance_stage, f"{who}–{name} within the threshold in {len(frames)} frames "
                        f"(first {f}) but another object was always nearer"
                        + (f" where no cue refused it (first {rest}); {said}" if refusals else ""), (f, f))
        f = int(np.nanargmin(dist))
        return Miss((), distance_stage, f"{who}–{name} never within the threshold: closest {dist[f]:.3f} > "
                    f"{thr:g} × diagonal (frame {f}, {dist[f] - thr:.3f} too far)", (f, f))

    def _check_tool_link(self, h: int, tool: int, other_hand: int | None, target: int | None,
                         target_label: str) -> Miss | None:
        """Round 2: hand h's tool on ``target`` (or, for two hands, either object on the other)."""
        targets = [target] if target is not None else self._candidates(target_label)
        if not targets:
            return Miss((), "detections", f"no object track looks like a {target_label}")
        pairs = [(h, tool, t) for t in targets if t != tool]
        if other_hand is not None and target is not None:
            pairs.append((other_hand, target, tool))
        misses = []
        for hand, held, t in pairs:
            holding = self.p.kept_object[:, hand] == held
            if np.any(holding & (self.p.kept_target[:, hand] == t)):
                return None
            raw = np.where(holding, self.p.raw_target[:, hand], NONE)
            misses.append(self._link_miss(f"{self.obj(held)} (tool of {self.hand_tokens[hand]})", self.obj(t),
                                          held, raw, t, np.where(holding, self.tool_distance(held, t), np.nan),
                                          self.params.tool_object_threshold, "tool_object", "K2", self.params.k2))
        return min(misses, key=lambda m: (-STAGES.index(m.stage), m.detail))

    def _check_interaction(self, want: "_Want", chosen: dict) -> Miss | None:
        if want.kind is SentenceKind.ONE_HAND:
            (hand, tool_label), = want.holds
            h = self.hand_tokens.index(hand)
            tool = chosen[(hand, tool_label)]
            for t in self._candidates(want.free_label):
                free = self._free_frames(h, tool, t)
                runs = _runs(free)
                if max(runs, default=0) >= self.params.k2:
                    want.free_target = t
                    return None
                if np.any((self.p.kept_object[:, h] == tool) & (self.p.kept_target[:, h] == t)):
                    holders = sorted({self.hand_tokens[x] for x in range(len(self.det.hands))
                                      if np.any(self.p.kept_object[:, x] == t)})
                    return Miss((), "K2", f"{hand} acted with {self.obj(tool)} on {self.obj(t)} but the free frames "
                                f"(no hand holding {self.obj(t)}) last at most {max(runs, default=0)} < K2 = "
                                f"{self.params.k2}; held by {', '.join(holders) or 'nobody'}")
            return None
        a_tok, b_tok = want.pair
        a, b = self.hand_tokens.index(a_tok), self.hand_tokens.index(b_tok)
        two_persons = want.kind in (SentenceKind.HOLDING, SentenceKind.HANDOVER)
        q, name = (self.params.q1, "q1") if two_persons else (self.params.q2, "q2")
        objs = (chosen[want.holds[0]], chosen[want.holds[1]])
        active = self._together(a, b, two_persons, objs)
        runs = _runs(active)
        longest = max(runs, default=0)
        if longest >= q:
            return None
        if longest == 0:
            return Miss((), name, f"{a_tok} and {b_tok} never held {self.obj(objs[0])} and {self.obj(objs[1])} "
                        "at the same time with one acting on the other")
        f = int(np.flatnonzero(active)[0])
        return Miss((), name, f"{a_tok} & {b_tok} on {self.obj(objs[0])}/{self.obj(objs[1])} lasted {longest} "
                    f"frames < {name} = {q}", (f, f + longest - 1))


@dataclass
class _Want:
    """What an expected token list needs: hands, (hand, label) holds, the tool link, the interaction."""

    kind: SentenceKind
    hands: tuple[str, ...]
    holds: list[tuple[str, str]]
    tool_link: tuple[tuple[str, str], tuple[str | None, str]] | None
    pair: tuple[str, str] | None
    action: str | None
    free_label: str = ""
    free_target: int | None = None


def _wanted(tokens: tuple[str, ...]) -> _Want | None:
    """Read an expected sentence's roles from its form (docs/pipeline.md's table of forms)."""
    hands = tuple(t for t in tokens if is_hand_token(t))
    if "Holding" in tokens and len(tokens) == 7 and len(hands) == 2:
        holder, held, _, user, tool, act, _ = tokens
        return _Want(SentenceKind.HOLDING, hands, [(holder, held), (user, tool)],
                     ((user, tool), (holder, held)), (holder, user), act)
    if "Handover" in tokens and len(tokens) == 5 and len(hands) == 2:
        giver, obj, _, taker, _ = tokens
        return _Want(SentenceKind.HANDOVER, hands, [(giver, obj), (taker, obj)], None, (giver, taker), None)
    if len(tokens) == 5 and len(hands) == 2 and not set(tokens) & set(COLLABORATIONS):
        user, tool, act, holder, obj = tokens
        return _Want(SentenceKind.TWO_HANDS, hands, [(user, tool), (holder, obj)],
                     ((user, tool), (holder, obj)), (user, holder), act)
    if len(tokens) == 4 and len(hands) == 1:
        hand, tool, act, obj = tokens
        return _Want(SentenceKind.ONE_HAND, hands, [(hand, tool)], ((hand, tool), (None, obj)), None, act,
                     free_label=obj)
    return None


def _cue_range(name: str, values: np.ndarray) -> str:
    """A cue's finite values over some frames: the states seen for a categorical
    cue (``detector_contact`` P, O), else the range."""
    states = cue_registry.BY_NAME[name].states if name in cue_registry.BY_NAME else None
    if states is not None:
        return "/".join(states[int(v)] for v in np.unique(values))
    return f"{values.min():.3g}–{values.max():.3g}"


def _cue_values(name: str, values: np.ndarray) -> str:
    """What a cue saw where it refused: its states, or its range; NaN is "no value"."""
    finite = values[np.isfinite(values)]
    seen = ("state " if cue_registry.BY_NAME[name].states is not None else "") + _cue_range(name, finite) \
        if len(finite) else ""
    none = f"{len(values) - len(finite)} without a value" if len(finite) < len(values) else ""
    return ", ".join(x for x in (seen, none) if x)


def _runs(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a boolean vector."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return (edges[1::2] - edges[::2]).tolist()


def _cause(s, evidence: Sequence[Evidence]) -> str:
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


# --- text ---------------------------------------------------------------------

def markdown(expl: SentenceExplanation) -> str:
    """The explanation of one sentence as markdown (viewer text document, panel). Labels
    come from data files: every text goes through ``markup`` (viser renders HTML)."""
    lines = [f"### [{expl.index}] {markup.code(expl.text)}", "", f"frames {expl.start}–{expl.end}", ""]
    if expl.cause:
        lines += [f"**why it is wrong:** {markup.text(expl.cause)}", ""]
    lines += ["| stage | | evidence |", "|---|---|---|"]
    for e in expl.evidence:
        mark = "✓" if e.passed else "✗"
        lines.append(f"| {markup.text(e.stage)} | {mark} | {markup.text(e.detail)} |")
    return "\n".join(lines)


def miss_markdown(m: Miss) -> str:
    return (f"**missing** {markup.code(m.text)} — rejected at **{markup.text(m.stage)}**: "
            f"{markup.text(m.detail)}")


def text(expl: Explanation, only: int | None = None) -> str:
    """The terminal form of ``collabviz explain``."""
    out = []
    for s in expl.sentences:
        if only is not None and s.index != only:
            continue
        out.append(f"[{s.index}] {s.text}   (frames {s.start}-{s.end})" + ("   NOT IN THE TRUTH" if s.wrong else ""))
        if s.cause:
            out.append(f"    why: {s.cause}")
        for e in s.evidence:
            out.append(f"    {'ok ' if e.passed else 'NO '} {e.stage:<11} {e.detail}")
        out.append("")
    if only is None:
        for m in expl.missing:
            out.append(f"missing: {m.text}")
            out.append(f"    rejected at {m.stage}: {m.detail}")
    return "\n".join(out).rstrip() + "\n"


__all__ = ["Evidence", "Explanation", "Miss", "STAGES", "SentenceExplanation", "explain",
           "link_change_frames", "link_changes", "markdown", "miss_markdown", "text"]
