"""``collabviz bench``: the speed targets, measured.

Pipeline cases: synthetic clips (2 persons, 4 hands, 12 objects) of 100 and
18,000 frames, full ``pipeline.run`` with the vectorised stages and with the
literal reference loops. Targets: 100 frames <= 20 ms, 18,000 frames <= 1.5 s,
>= 20x faster than the reference at 18,000 frames.
"""

from __future__ import annotations

import json
import time
from typing import Callable

CASES = (100, 18_000)
TARGETS = {100: 0.020, 18_000: 1.5}
RATIO_TARGET = 20.0


def best_of(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def pipeline_cases(quick: bool = False) -> list[dict]:
    from pipeline import ActionModel, Params, reference, run
    from pipeline.synthetic import random_clip
    model = ActionModel.default()
    params = Params()
    cases = []
    for frames in ((100, 1000) if quick else CASES):
        det = random_clip(frames, persons=2, objects=12, seed=frames)
        run(det, params, model)  # warm caches (aligned tables, nltk)
        fast = best_of(lambda: run(det, params, model), 20 if frames <= 1000 else 3)
        ref = best_of(lambda: run(det, params, model, pairer=reference.pair,
                                  find=reference.find_interactions), 3 if frames <= 1000 else 1)
        case = {"name": "pipeline", "frames": frames, "fast_s": fast, "reference_s": ref,
                "ratio": ref / fast}
        if frames in TARGETS:
            case["target_s"] = TARGETS[frames]
            case["meets_target"] = fast <= TARGETS[frames] and (
                frames != 18_000 or ref / fast >= RATIO_TARGET)
        cases.append(case)
    return cases


def extra_cases(quick: bool) -> list[dict]:
    """Cases contributed by other parts of the tool (actions, recording, detectors)."""
    return []


def run_bench(as_json: bool = False, quick: bool = False) -> int:
    cases = pipeline_cases(quick) + extra_cases(quick)
    if as_json:
        print(json.dumps({"cases": cases}))
        return 0
    for c in cases:
        verdict = "" if "meets_target" not in c else ("  ok" if c["meets_target"] else "  MISSED")
        target = f"  target {c['target_s'] * 1e3:.0f} ms" if "target_s" in c else ""
        ref = (f"  reference {c['reference_s'] * 1e3:9.1f} ms  ratio {c['ratio']:6.1f}x"
               if "reference_s" in c else "")
        print(f"{c['name']:<12} {c['frames']:>6} frames  fast {c['fast_s'] * 1e3:8.2f} ms{ref}"
              f"{target}{verdict}")
    return 0
