"""One ``collabviz bench`` case: its seconds beside a yardstick measured in the same run.

A target written in milliseconds is met or missed by the machine (a pure-Python
loop runs 4x slower on one machine of the same kind than on another), so every
case compares itself with something the same machine does in the same run: one
``pipeline.run`` of the same clip, ``json.loads`` of the same file, each model
alone, one worker on one thread. The ratio is the figure a target is written
against; the seconds are "on this machine".

One rule for every case: ``vs_yardstick`` is the case's seconds divided by the
yardstick's, lower is better, and ``meets_target`` is ``vs_yardstick <=
target_vs_yardstick``. A throughput target ("at least 0.9x the slower model's
frames/s") is written the same way, inverted: seconds per frame against the
yardstick's seconds per frame, target ``1 / 0.9``.

To stay put under load, measure the yardstick interleaved with the case
(``interleaved``) and take the same statistic of both (best of several, or the
median of both), with the same number of threads.
"""

from __future__ import annotations

import time
from typing import Callable

#: every measured case carries these (``skipped`` cases carry ``skipped`` instead)
FIELDS = ("seconds", "yardstick", "yardstick_s", "vs_yardstick", "target_vs_yardstick", "meets_target")


def measured(name: str, seconds: float, yardstick: str, yardstick_s: float, target: float,
             **fields) -> dict:
    """A bench case. ``seconds``: what the case took; ``yardstick``: what it is compared
    with, in words, and ``yardstick_s`` its seconds in the same run; ``target``: the
    largest ``seconds / yardstick_s`` that meets the target. ``fields``: anything else
    the case reports (frames, engine, the other figures it measured)."""
    ratio = seconds / yardstick_s
    return {"name": name, **fields, "seconds": seconds, "yardstick": yardstick, "yardstick_s": yardstick_s,
            "vs_yardstick": ratio, "target_vs_yardstick": target, "meets_target": meets(ratio, target)}


def meets(vs_yardstick: float, target_vs_yardstick: float) -> bool:
    """The one verdict rule: at most the target ratio."""
    return vs_yardstick <= target_vs_yardstick


def skipped(name: str, reason: str, **fields) -> dict:
    """A case that could not run here (its data or an optional package is absent)."""
    return {"name": name, **fields, "skipped": reason}


def checked(case: dict) -> dict:
    """``case`` if it is a skipped case or carries every field with the verdict its
    ratio gives; otherwise a ``ValueError`` naming the case (a bench bug, not input)."""
    if "skipped" in case:
        return case
    missing = [f for f in FIELDS if f not in case]
    if missing:
        raise ValueError(f"bench case {case.get('name')!r} lacks {', '.join(missing)}")
    ratio = case["seconds"] / case["yardstick_s"]
    if abs(ratio - case["vs_yardstick"]) > 1e-9 * max(1.0, ratio) or \
            case["meets_target"] != meets(case["vs_yardstick"], case["target_vs_yardstick"]):
        raise ValueError(f"bench case {case.get('name')!r}: meets_target is not read from its ratio")
    return case


def timed(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def best_of(fn: Callable[[], object], repeat: int) -> float:
    return min(timed(fn) for _ in range(repeat))


def interleaved(case: Callable[[], object], yardstick: Callable[[], object], repeat: int,
                stat: Callable[[list[float]], float] = min) -> tuple[float, float]:
    """(case seconds, yardstick seconds): the two run alternately ``repeat`` times, so
    load that comes and goes falls on both; ``stat`` of each (best of, by default)."""
    case_s, yard_s = [], []
    for _ in range(repeat):
        yard_s.append(timed(yardstick))
        case_s.append(timed(case))
    return stat(case_s), stat(yard_s)


