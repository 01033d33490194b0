"""Every ``collabviz bench`` case carries its yardstick and a verdict read from the ratio.

No timing is asserted: the cases are built from given seconds, or their shape
is checked whatever the seconds came out as.
"""

import ast
import json
from pathlib import Path

import pytest

from collabviz import bench
from collabviz.bench_case import FIELDS, checked, measured, skipped

BENCH_SOURCE = Path(bench.__file__)


def test_a_case_carries_the_five_fields_and_its_verdict_comes_from_the_ratio():
    # 0.5 s is under a target of 1.0 read as seconds, but it is 5x its yardstick
    slow = measured("x", 0.5, "something", 0.1, 1.0, frames=3)
    assert {f: slow[f] for f in FIELDS} == {"seconds": 0.5, "yardstick": "something", "yardstick_s": 0.1,
                                            "vs_yardstick": pytest.approx(5.0), "target_vs_yardstick": 1.0,
                                            "meets_target": False}
    assert slow["frames"] == 3 and slow["name"] == "x"
    # 3 s is far over "1.0" as seconds, but it is 0.3x a 10 s yardstick
    assert measured("x", 3.0, "something", 10.0, 1.0)["meets_target"] is True
    assert measured("x", 2.0, "something", 4.0, 0.5)["meets_target"] is True        # at the target: met
    assert measured("x", 2.0001, "something", 4.0, 0.5)["meets_target"] is False


def test_checked_refuses_a_case_without_its_yardstick_or_with_a_verdict_not_from_its_ratio():
    with pytest.raises(ValueError, match="'tune' lacks yardstick, yardstick_s, vs_yardstick"):
        checked({"name": "tune", "seconds": 0.1, "target_s": 0.15, "meets_target": True})
    wrong = measured("open", 3.0, "json.loads", 1.0, 1.5) | {"meets_target": True}
    with pytest.raises(ValueError, match="'open': meets_target is not read from its ratio"):
        checked(wrong)
    with pytest.raises(ValueError, match="not read from its ratio"):
        checked(measured("open", 1.0, "json.loads", 1.0, 1.5) | {"vs_yardstick": 0.5})
    assert checked(skipped("detect", "the video is absent")) == {"name": "detect", "skipped": "the video is absent"}


def case_literals(tree: ast.AST) -> list[int]:
    """Lines where bench.py writes a case by hand: a dict literal or ``dict(...)`` naming a case."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict) and any(isinstance(k, ast.Constant) and k.value == "name" for k in node.keys):
            lines.append(node.lineno)
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "dict" and \
                any(k.arg == "name" for k in node.keywords):
            lines.append(node.lineno)
    return lines


def test_every_case_bench_can_produce_is_built_by_measured_or_skipped():
    """The cases themselves take minutes, so this reads bench.py: no case is written
    by hand (so each one has the fields ``measured`` gives it), and every case
    function's list goes through ``run_bench``'s ``checked``."""
    tree = ast.parse(BENCH_SOURCE.read_text())
    assert case_literals(tree) == [], f"bench.py builds a case by hand at line(s) {case_literals(tree)}"
    producers = {n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.endswith("_cases")}
    collect = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "collect")
    called = {n.func.id for n in ast.walk(collect) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    # every *_cases function is collected, or called by one that is (the long clip's stages, memory)
    nested = {n.func.id for f in tree.body if isinstance(f, ast.FunctionDef) and f.name in called
              for n in ast.walk(f) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
    assert producers <= called | nested, f"not run by bench: {sorted(producers - called - nested)}"


def test_the_case_finder_sees_a_hand_built_case():
    tree = ast.parse('def x_cases():\n    return [{"name": "x", "fast_s": 1.0}, dict(name="y")]\n')
    assert case_literals(tree) == [2, 2]


def test_run_bench_checks_every_case_it_prints(monkeypatch, capsys):
    monkeypatch.setattr(bench, "collect", lambda *a, **k: [{"name": "hand-made", "fast_s": 0.1}])
    with pytest.raises(ValueError, match="'hand-made' lacks"):
        bench.run_bench(as_json=True)
    made = [measured("tune", 0.05, "one pipeline.run", 0.2, 0.35, frames=100, stat="median"),
            measured("detect", 0.05, "the slower model alone", 0.04, 1 / 0.9, unit="s/frame", fps=20.0),
            skipped("fit", "optuna is not installed")]
    monkeypatch.setattr(bench, "collect", lambda *a, **k: made)
    assert bench.run_bench(as_json=True) == 0
    assert json.loads(capsys.readouterr().out)["cases"] == made
    bench.run_bench()
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("tune                 100 frames, median: 0.25x one pipeline.run  target <= 0.35x  ok")
    assert "on this machine: 50.0 ms against 200.0 ms" in out[0]
    assert "1.25x the slower model alone  target <= 1.11x  MISSED" in out[1] and "20.0 frames/s" in out[1]
    assert out[2] == "fit                  skipped: optuna is not installed"


def test_a_real_case_carries_the_fields():
    """The one case cheap enough to run here (eq. (1), well under a second)."""
    (case,) = bench.action_cases()
    assert checked(case) is case and case["yardstick_s"] > 0 and case["labels"] > 0


def test_a_short_yardstick_runs_as_long_as_its_case(monkeypatch):
    """A clock that moves only when the case (10 ms) or the yardstick (1 ms) runs: after
    the first round, each yardstick sample is ten runs back to back, reported per run."""
    from collabviz import bench_case
    clock, calls = [0.0], {"case": 0, "yardstick": 0}
    monkeypatch.setattr(bench_case.time, "perf_counter", lambda: clock[0])

    def step(name, seconds):
        def run():
            calls[name] += 1
            clock[0] += seconds
        return run
    case_s, yard_s = bench_case.interleaved(step("case", 0.010), step("yardstick", 0.001), 3)
    assert (case_s, yard_s) == (pytest.approx(0.010), pytest.approx(0.001))
    assert calls == {"case": 3, "yardstick": 1 + 10 + 10}
    calls.update(case=0, yardstick=0)
    bench_case.interleaved(step("case", 0.010), step("yardstick", 0.001), 1)  # one round: one more, matched
    assert calls == {"case": 1, "yardstick": 1 + 10}
    calls.update(case=0, yardstick=0)
    bench_case.interleaved(step("case", 0.001), step("yardstick", 0.010), 2)  # a longer yardstick: once a round
    assert calls == {"case": 2, "yardstick": 2}


def test_the_memory_case_reads_after_100_and_after_all_changes(monkeypatch):
    """``bench --memory 1000``: the issue's fields, the figure after 100 changes as the
    yardstick, the one after 1,000 as the case (each process's own reading)."""
    from types import SimpleNamespace
    readings = iter([100.0, 200.0, 120.0, 300.0])   # panel, viewer after 100; panel, viewer after 1000
    monkeypatch.setattr(bench, "rss_mb", lambda pid: next(readings))
    asked = []
    session = SimpleNamespace(request=lambda clip, params: asked.append(params), wait_idle=lambda timeout: None)
    viewer = SimpleNamespace(proc=SimpleNamespace(pid=1), memory_limit="1GiB")
    panel, shown = (checked(c) for c in bench.memory_cases(session, viewer, 1000))
    assert len(asked) == 1000
    assert (panel["panel_mb_100"], panel["viewer_mb_100"], panel["panel_mb_1000"], panel["viewer_mb_1000"]) == \
        (100.0, 200.0, 120.0, 300.0)
    assert (panel["seconds"], panel["yardstick_s"], panel["meets_target"]) == (120.0, 100.0, True)
    assert (shown["seconds"], shown["yardstick_s"], shown["meets_target"]) == (300.0, 200.0, False)
