"""Contact truth (``collabviz.contact`` v1) and how well round 1 finds it.

A clip folder may hold ``contact.json`` beside (or instead of) ``truth.json``:
per hand token, the frames that were annotated at all and the spans in which
the hand touches an object (optionally which track). ``collabviz eval``
scores the pipeline's *kept round 1 pairs* against it on the annotated
frames — recall, specificity, balanced accuracy, F1 — and, for each contact
span, how many frames early or late the predicted contact begins and ends.
Format: docs/format.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.pairing import NONE
from pipeline.runs import spans

FILE = "contact.json"
FORMAT, VERSION = "collabviz.contact", 1


@dataclass(frozen=True)
class Span:
    start: int
    end: int
    object: int | None = None


@dataclass(frozen=True)
class HandContact:
    annotated: tuple[tuple[int, int], ...]
    contact: tuple[Span, ...]


def _fail(path, field: str, message: str):
    from .errors import UserError
    raise UserError(f"{path}: {field}: {message}")


def _span(path, field: str, value) -> tuple[int, int]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
            or value[0] < 0 or value[1] < value[0]):
        _fail(path, field, f"expected [first, last] frame indices, 0 <= first <= last; got {value!r}")
    return int(value[0]), int(value[1])


def parse_contact(doc, path: str | Path = "<contact>") -> dict[str, HandContact]:
    """Validate a contact document; the first problem is one line naming file and field."""
    from pipeline.types import is_hand_token
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        _fail(path, "format", f"expected {FORMAT!r}")
    if doc.get("version") != VERSION:
        _fail(path, "version", f"expected {VERSION}, got {doc.get('version')!r}")
    hands = doc.get("hands")
    if not isinstance(hands, dict):
        _fail(path, "hands", "expected an object mapping hand tokens (RH_P1) to annotations")
    out = {}
    for token, entry in hands.items():
        where = f"hands.{token}"
        if not is_hand_token(token):
            _fail(path, where, "not a hand token (expected e.g. RH_P1)")
        if not isinstance(entry, dict):
            _fail(path, where, "expected an object with 'annotated' and 'contact'")
        annotated = tuple(_span(path, f"{where}.annotated[{i}]", v)
                          for i, v in enumerate(entry.get("annotated") or []))
        contact = []
        for i, c in enumerate(entry.get("contact") or []):
            cw = f"{where}.contact[{i}]"
            if not isinstance(c, dict):
                _fail(path, cw, "expected {\"start\": f0, \"end\": f1} (optionally \"object\": track)")
            start, end = _span(path, cw, [c.get("start"), c.get("end")])
            obj = c.get("object")
            if obj is not None and (not isinstance(obj, int) or isinstance(obj, bool)):
                _fail(path, f"{cw}.object", f"expected a track id, got {obj!r}")
            contact.append(Span(start, end, obj))
        out[token] = HandContact(annotated, tuple(contact))
    return out


def load_contact(path: Path) -> dict[str, HandContact]:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        _fail(path, "file", f"cannot read: {exc.strerror or exc}")
    except json.JSONDecodeError as exc:
        _fail(path, "file", f"not JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")
    return parse_contact(doc, path)


def score_clip(name: str, truth: dict[str, HandContact], result, source: str = "") -> dict:
    """Counts and span timing of one clip (``result``: a pipeline Result)."""
    return score_pairing(name, truth, result.detections, result.pairing, source)


def score_pairing(name: str, truth: dict[str, HandContact], det, pairing, source: str = "") -> dict:
    """``score_clip`` from round 1 alone (Alg. 1's ``pairing`` on ``det``): all it
    reads, so a sweep scores contact without running Alg. 2."""
    kept = pairing.kept_object
    F = det.num_frames
    tokens = [h.token for h in det.hands]
    tp = fp = tn = fn = 0
    onsets, offsets, missed = [], [], 0
    for token, hand in truth.items():
        annotated = np.zeros(F, dtype=bool)
        for s, e in hand.annotated:
            annotated[s:min(e, F - 1) + 1] = True
        if token in tokens:
            track = np.asarray(det.tracks)[np.maximum(kept[:, tokens.index(token)], 0)] \
                if det.tracks else np.zeros(F, dtype=int)
            held = kept[:, tokens.index(token)] != NONE
        else:  # a hand never detected: never in contact
            track, held = np.zeros(F, dtype=int), np.zeros(F, dtype=bool)
        truth_mask = np.zeros(F, dtype=bool)
        predicted = held.copy()
        for span in hand.contact:
            sl = slice(span.start, min(span.end, F - 1) + 1)
            truth_mask[sl] = True
            if span.object is not None:  # contact with another object than the named one is wrong
                predicted[sl] &= track[sl] == span.object
        a = annotated
        tp += int((truth_mask & predicted & a).sum())
        fn += int((truth_mask & ~predicted & a).sum())
        fp += int((~truth_mask & predicted & a).sum())
        tn += int((~truth_mask & ~predicted & a).sum())
        runs = spans(predicted)
        for span in hand.contact:
            frames = np.flatnonzero(a[span.start:span.end + 1]) + span.start
            if not len(frames):
                continue
            first, last = int(frames[0]), int(frames[-1])
            hit = [r for r in runs if r[0] <= last and r[1] >= first]
            if not hit:
                missed += 1
                continue
            onsets.append(hit[0][0] - first)
            offsets.append(hit[-1][1] - last)
    return {"name": name, "source": source, "tp": tp, "fp": fp, "tn": tn, "fn": fn,
            "onsets": onsets, "offsets": offsets, "missed_spans": missed}


def _rates(tp: int, fp: int, tn: int, fn: int) -> dict:
    def ratio(a, b):
        return a / b if b else None

    def rounded(x):
        return None if x is None else round(x, 4)
    recall, specificity = ratio(tp, tp + fn), ratio(tn, tn + fp)
    balanced = (recall + specificity) / 2 if recall is not None and specificity is not None else None
    recall, specificity, balanced = rounded(recall), rounded(specificity), rounded(balanced)
    precision, f1 = rounded(ratio(tp, tp + fp)), rounded(ratio(2 * tp, 2 * tp + fp + fn))
    return {"recall": recall, "specificity": specificity, "balanced_accuracy": balanced,
            "precision": precision, "f1": f1, "frames": tp + fp + tn + fn,
            "tp": tp, "fp": fp, "tn": tn, "fn": fn}


def _timing(onsets: list[int], offsets: list[int], missed: int) -> dict:
    def mean_abs(v):
        return round(float(np.mean(np.abs(v))), 2) if v else None
    return {"onset_error": mean_abs(onsets), "offset_error": mean_abs(offsets),
            "onset_bias": round(float(np.mean(onsets)), 2) if onsets else None,
            "offset_bias": round(float(np.mean(offsets)), 2) if offsets else None,
            "spans": len(onsets) + missed, "missed_spans": missed}


def summarise(scores: list[dict]) -> dict | None:
    """The ``"contact"`` block of eval.json: totals over all frames, then per clip."""
    if not scores:
        return None
    total = {k: sum(s[k] for s in scores) for k in ("tp", "fp", "tn", "fn")}
    onsets = [v for s in scores for v in s["onsets"]]
    offsets = [v for s in scores for v in s["offsets"]]
    return {**_rates(**total), **_timing(onsets, offsets, sum(s["missed_spans"] for s in scores)),
            "clips": [{"name": s["name"], **_rates(s["tp"], s["fp"], s["tn"], s["fn"]),
                       **_timing(s["onsets"], s["offsets"], s["missed_spans"])} for s in scores]}


def _f(x) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def headline(block: dict) -> str:
    return (f"contact: recall {_f(block['recall'])}, specificity {_f(block['specificity'])}, "
            f"balanced accuracy {_f(block['balanced_accuracy'])}, F1 {_f(block['f1'])} "
            f"over {block['frames']} annotated hand frames; onset error "
            f"{block['onset_error']} frames, offset error {block['offset_error']} frames "
            f"({block['missed_spans']} of {block['spans']} contact spans missed)")


def markdown(block: dict) -> str:
    lines = ["## Contact", "", headline(block), "",
             "| clip | recall | specificity | balanced | F1 | onset err | offset err |",
             "|---|---|---|---|---|---|---|"]
    for c in block["clips"]:
        lines.append(f"| {c['name']} | {_f(c['recall'])} | {_f(c['specificity'])} | "
                     f"{_f(c['balanced_accuracy'])} | {_f(c['f1'])} | {c['onset_error']} | "
                     f"{c['offset_error']} |")
    return "\n".join(lines) + "\n"


def score_dir(d: Path, result) -> dict | None:
    """The clip folder's contact score, or None without a contact file."""
    path = d / FILE
    if not path.exists():
        return None
    return score_clip(d.name, load_contact(path), result, str(path))
