"""What a batch adds up to: one table of sentences, a summary, a plan library.

Rows are made from each input's ``result.json`` (the same document
``collabviz run --json`` writes) and the few facts the result does not carry
(input path, fps), so the table says exactly what the per-input results say,
whether this run or an earlier one produced them.

The plan library abstracts persons: hands are renamed A, B, ... in the order
their persons first appear in the sentence (``LH_P2 pot Holding RH_P1 spoon
Stir pot`` and ``LH_P1 pot Holding RH_P2 spoon Stir pot`` are the same plan,
``A pot Holding B spoon Stir pot``); the hand side goes too, since which hand
holds the pot is not part of the plan. Commands are abstracted the same way.
"""

from __future__ import annotations

import json
import string
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.atomic import atomic_path, write_text_atomic
from pipeline.types import HAND_IN_TEXT

SEQUENCE_SEP = " ; "


@dataclass
class InputRecord:
    """One input of the batch, as the summary reports it."""

    index: int
    input: str
    name: str
    status: str                 # ok | skipped | failed
    error: str | None = None
    clip: str | None = None
    fps: float | None = None
    frames: int = 0
    sentences: int = 0
    kinds: dict[str, int] | None = None
    detected: bool = False
    correct: bool | None = None
    seconds: float = 0.0
    partial: dict[str, int] | None = None  # a video that ended early: {"frames": read, "listed": in its container}

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if v is not None}
        return d


def person_letters(texts: list[str]) -> dict[str, str]:
    """Person number → letter, in order of first appearance across ``texts``."""
    letters: dict[str, str] = {}
    for text in texts:
        for m in HAND_IN_TEXT.finditer(text):
            if m["person"] not in letters:
                letters[m["person"]] = _letter(len(letters))
    return letters


def _letter(n: int) -> str:
    return string.ascii_uppercase[n] if n < 26 else f"P{n + 1}"


def abstract(texts: list[str], letters: dict[str, str]) -> list[str]:
    return [HAND_IN_TEXT.sub(lambda m: letters[m["person"]], t) for t in texts]


def plan_of(tokens: list[str], commands: list[str]) -> tuple[str, tuple[str, ...]]:
    """(abstracted sentence, abstracted commands): persons by order of appearance in the sentence."""
    letters = person_letters(list(tokens) + list(commands))
    return " ".join(abstract(list(tokens), letters)), tuple(abstract(list(commands), letters))


def _label(beliefs: dict[str, dict[str, float]], track) -> str | None:
    """The top label of a track's belief (the label its token uses)."""
    if track is None:
        return None
    top = beliefs.get(str(track)) or {}
    return next(iter(top), None)


def sentence_rows(result: dict[str, Any], record: InputRecord, params_hash: str,
                  preset: str | None) -> list[dict[str, Any]]:
    """One row per sentence of a ``collabviz.result`` v1 document."""
    fps = record.fps or 0.0
    rows = []
    for n, s in enumerate(result["sentences"]):
        probs = s.get("action_probs") or {}
        action = max(probs, key=probs.get) if probs else None
        pattern, commands = plan_of(s["tokens"], s.get("commands") or [])
        rows.append({
            "input": record.input, "name": record.name, "clip": result["clip"]["name"], "fps": fps,
            "sentence": n, "start_frame": s["start"], "end_frame": s["end"],
            "start_s": s["start"] / fps if fps else None, "end_s": s["end"] / fps if fps else None,
            "kind": s["kind"], "tokens": list(s["tokens"]), "text": " ".join(s["tokens"]),
            "hands": list(s["hands"]), "tool": _label(s["beliefs"], s["tool"]),
            "target": _label(s["beliefs"], s["object"]), "action": action,
            "action_prob": probs[action] if action else None,
            "commands": list(s.get("commands") or []), "log_prob": s.get("log_prob"),
            "grammar": s.get("grammar"), "parse_error": s.get("parse_error"),
            "plan": pattern, "plan_commands": list(commands),
            "preset": preset, "params_hash": params_hash,
        })
    return rows


def schema():
    import pyarrow as pa
    text, num, integer = pa.string(), pa.float64(), pa.int64()
    strings = pa.list_(pa.string())
    return pa.schema([
        ("input", text), ("name", text), ("clip", text), ("fps", num), ("sentence", integer),
        ("start_frame", integer), ("end_frame", integer), ("start_s", num), ("end_s", num),
        ("kind", text), ("tokens", strings), ("text", text), ("hands", strings), ("tool", text),
        ("target", text), ("action", text), ("action_prob", num), ("commands", strings),
        ("log_prob", num), ("grammar", text), ("parse_error", text), ("plan", text),
        ("plan_commands", strings), ("preset", text), ("params_hash", text)])


def write_parquet(path: Path, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pylist(rows, schema=schema())
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def plan_library(rows: list[dict[str, Any]], top: int = 50) -> dict[str, list[dict[str, Any]]]:
    """The most frequent plans and command sequences, and which inputs show each
    (in batch order)."""
    def library(key):
        counts: Counter = Counter()
        inputs: dict[Any, list[str]] = {}
        kinds: dict[Any, str] = {}
        for r in rows:
            k = key(r)
            if not k:
                continue
            counts[k] += 1
            kinds.setdefault(k, r["kind"])
            seen = inputs.setdefault(k, [])
            if r["name"] not in seen:
                seen.append(r["name"])
        ordered = sorted(counts, key=lambda k: (-counts[k], -len(inputs[k]), k))[:top]
        return [(k, counts[k], kinds[k], inputs[k]) for k in ordered]
    plans = [{"plan": k, "kind": kind, "count": c, "inputs": ins}
             for k, c, kind, ins in library(lambda r: r["plan"])]
    sequences = [{"commands": list(k), "count": c, "inputs": ins}
                 for k, c, _, ins in library(lambda r: tuple(r["plan_commands"]))]
    return {"plans": plans, "command_sequences": sequences}


def summary_doc(records: list[InputRecord], rows: list[dict[str, Any]], run: dict[str, Any]) -> dict[str, Any]:
    ok = [r for r in records if r.status != "failed"]
    totals = {"inputs": len(records), "ok": sum(r.status == "ok" for r in records),
              "skipped": sum(r.status == "skipped" for r in records),
              "failed": sum(r.status == "failed" for r in records),
              "partial": sum(bool(r.partial) for r in records),
              "sentences": len(rows), "frames": sum(r.frames for r in ok)}
    return {"format": "collabviz.batch.summary", "version": 1, "run": run, "totals": totals,
            "inputs": [r.to_dict() for r in records], **plan_library(rows)}


def summary_markdown(doc: dict[str, Any]) -> str:
    t, run = doc["totals"], doc["run"]
    lines = ["# collabviz batch", "",
             f"{t['inputs']} inputs: {t['ok']} run, {t['skipped']} already done, {t['failed']} failed"
             + (f", {t['partial']} partial (a video that ended early)" if t.get("partial") else "") + "; "
             f"{t['sentences']} sentences over {t['frames']} frames. Engine {run['engine']} × "
             f"{run['workers']} workers, {run['seconds']:.1f} s; parameters {run['params_hash']}"
             + (f" (preset {run['preset']})" if run.get("preset") else "") + ".", "",
             "## Inputs", "", "| input | status | frames | sentences | kinds | truth | time |",
             "|---|---|---:|---:|---|---|---:|"]
    for r in doc["inputs"]:
        kinds = ", ".join(f"{k} {n}" for k, n in (r.get("kinds") or {}).items())
        truth = {True: "correct", False: "INCORRECT"}.get(r.get("correct"), "")
        status = r["status"] if r["status"] != "failed" else f"failed: {_md(r.get('error', ''))}"
        if r.get("partial"):
            status += f", partial: {r['partial']['frames']} of {r['partial']['listed']} frames"
        lines.append(f"| {_md(r['name'])} | {status} | {r.get('frames', 0)} | {r.get('sentences', 0)} | "
                     f"{kinds} | {truth} | {r.get('seconds', 0.0):.1f} s |")
    lines += ["", "## Plan library", "", "Persons abstracted to A, B, … in order of appearance.", "",
              "| plan | kind | count | inputs |", "|---|---|---:|---|"]
    for p in doc["plans"]:
        lines.append(f"| `{p['plan']}` | {p['kind']} | {p['count']} | {_md(', '.join(p['inputs']))} |")
    lines += ["", "## Command sequences", "", "| commands | count | inputs |", "|---|---:|---|"]
    for c in doc["command_sequences"]:
        lines.append(f"| {_md(SEQUENCE_SEP.join(c['commands']))} | {c['count']} | {_md(', '.join(c['inputs']))} |")
    return "\n".join(lines) + "\n"


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def write_summary(out: Path, doc: dict[str, Any]) -> None:
    write_text_atomic(out / "summary.json", json.dumps(doc, indent=1))
    write_text_atomic(out / "summary.md", summary_markdown(doc))


def partial_line(record: InputRecord) -> str:
    """Why a result with ``partial`` set covers less than its video, in one line."""
    p = record.partial
    return (f"{record.input}: decoded only {p['frames']} of the {p['listed']} frames its container lists "
            f"(truncated or corrupt?); the result covers frames 0-{p['frames'] - 1}")


def write_failures(out: Path, records: list[InputRecord]) -> None:
    """Inputs without a result, and those whose result covers only part of the
    video (``partial``: true, their result kept)."""
    failures = [{"input": r.input, "name": r.name, "error": r.error} for r in records if r.status == "failed"]
    failures += [{"input": r.input, "name": r.name, "error": partial_line(r), "partial": True,
                  "frames": r.partial["frames"], "listed_frames": r.partial["listed"]}
                 for r in records if r.partial]
    write_text_atomic(out / "failures.json", json.dumps(
        {"format": "collabviz.batch.failures", "version": 1, "failures": failures}, indent=1))
