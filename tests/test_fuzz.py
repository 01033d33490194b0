"""Random mutations of a valid detections file and of a params TOML file, fed to
``collabviz run``: exit 0, or exit 2 with one line naming the file; never a
traceback, an internal error, a hang or unbounded memory.

Most examples run the CLI in this process (fast); a few run ``python -m
collabviz`` with its address space limited and a timeout.
"""

import json
import os
import resource
import subprocess
import sys

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from collabviz.cli import main  # noqa: E402

from conftest import ROOT  # noqa: E402

QUICKSTART = ROOT / "sample_clips" / "quickstart.json"
VALID = json.loads(QUICKSTART.read_text())
TOML = "[params]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in {
    "hand_object_threshold": 0.02, "tool_object_threshold": 0.02, "distance": "gap", "k1": 3, "k2": 3,
    "q1": 10, "q2": 10, "min_hand_score": 0.3, "min_object_score": 0.3, "grammar": "auto"}.items()) + "\n"
FUZZ = settings(max_examples=int(os.environ.get("COLLABVIZ_FUZZ_EXAMPLES", 60)), deadline=None,
                derandomize=bool(os.environ.get("CI")), database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
MEMORY_LIMIT = 3 << 30     # address space of a fuzzed child process
TIME_LIMIT = 60            # seconds, under the load of two cores shared by the whole suite

#: values a hostile or broken file holds: wrong types, limits of int and float, odd text
INTERESTING = st.one_of(
    st.sampled_from([None, True, False, 0, -1, 1, 2, 3, 99, 10**5, 2**31, 2**63, 10**9, 10**12, 10**30,
                     10**400, -10**400, 0.0, -0.0, 0.5, 1e-300, 1e300, 1e308, "", " ", "x", "left", "right",
                     "pot", "\x00", "\u00e9", "\ud7ff", "LH_P1", "Holding", "(", "'", '"', [], {}, [[]],
                     [1, 2, 3, 4], [0, 0, 0, 0], [1e308, 1e308, -1e308, 1e308], {"a": 1}]),
    st.integers(), st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=12),
    st.lists(st.integers(-5, 5), max_size=6),
)


def paths(node, prefix=()):
    """Every (path, value) in a JSON tree."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from paths(v, prefix + (i,))


def replaced(doc, path, value):
    doc = json.loads(json.dumps(doc))
    if not path:
        return value
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


def deleted(doc, path):
    doc = json.loads(json.dumps(doc))
    node = doc
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]
    return doc


@st.composite
def mutated_detections(draw, valid: dict = VALID) -> bytes:
    """A valid file (``valid``, default the quickstart clip) with one thing broken: a
    value replaced, a key or item removed or duplicated, or the text itself cut or flipped."""
    VALID = valid
    all_paths = [p for p, _ in paths(VALID)]
    kind = draw(st.sampled_from(["replace", "replace", "replace", "delete", "duplicate", "bytes", "nest"]))
    path = draw(st.sampled_from(all_paths))
    if kind == "replace":
        doc = replaced(VALID, path, draw(INTERESTING))
    elif kind == "delete" and path:
        doc = deleted(VALID, path)
    elif kind == "duplicate" and path and isinstance(path[-1], int):
        node = VALID
        for k in path[:-1]:
            node = node[k]
        doc = replaced(VALID, path[:-1], node + [node[path[-1]]])
    elif kind == "nest":
        doc = replaced(VALID, path, json.loads("[" * 200 + "1" + "]" * 200))
    else:
        text = bytearray(json.dumps(VALID).encode())
        op = draw(st.sampled_from(["cut", "flip", "insert"]))
        at = draw(st.integers(0, len(text) - 1))
        if op == "cut":
            return bytes(text[:at])
        if op == "flip":
            text[at] = draw(st.integers(0, 255))
        else:
            text[at:at] = draw(st.binary(min_size=1, max_size=8))
        return bytes(text)
    return json.dumps(doc).encode()


@st.composite
def mutated_toml(draw) -> bytes:
    lines = TOML.splitlines()
    kind = draw(st.sampled_from(["value", "value", "line", "bytes", "table"]))
    if kind == "value":
        i = draw(st.integers(1, len(lines) - 1))
        key = lines[i].split(" = ")[0]
        value = draw(st.sampled_from(["5", "-1", "0", "1e400", "inf", "nan", '"x"', '""', "[1, 2]", "{a = 1}",
                                      "true", "99999999999999999999999", "0.5", "3", '"centre"', "2024-01-01",
                                      "'''x'''", "[[1]]"]))
        lines[i] = f"{key} = {value}"
    elif kind == "line":
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(
            ["params = 5", "[other]", "unknown = 1", "[params.k1]", "k1 = 1", "= 3", "[[params]]",
             "a = " + "[" * 500 + "]" * 500])))
    elif kind == "table":
        lines[0] = draw(st.sampled_from(["[param]", "[params", "params = 5", "", "[params.sub]"]))
    else:
        data = bytearray("\n".join(lines).encode())
        at = draw(st.integers(0, len(data) - 1))
        data[at] = draw(st.integers(0, 255))
        return bytes(data)
    return ("\n".join(lines) + "\n").encode()


def check(status: int, err: str, source) -> None:
    """Exit 0 (warnings allowed), or exit 2 with one line per problem, each naming the
    file: one broken spot is one line, a list of four wrong entries four."""
    assert status in (0, 2), (status, err)
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "internal error" not in err, err
    if status == 2:
        assert 1 <= len(lines) <= 8, lines
        assert all(line.startswith(f"collabviz: {source}") for line in lines), lines
    else:
        assert all(line.startswith("collabviz: warning:") for line in lines), lines


@FUZZ
@given(data=mutated_detections())
def test_mutated_detections_in_process(tmp_path_factory, capsys, data):
    path = tmp_path_factory.mktemp("fuzz") / "detections.json"
    path.write_bytes(data)
    status = main(["run", str(path), "--quiet"])
    check(status, capsys.readouterr().err, path)


@FUZZ
@given(data=mutated_toml())
def test_mutated_params_in_process(tmp_path_factory, capsys, data):
    path = tmp_path_factory.mktemp("fuzz") / "p.toml"
    path.write_bytes(data)
    status = main(["run", str(QUICKSTART), "--params", str(path), "--quiet"])
    check(status, capsys.readouterr().err, path)


def bounded():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


@settings(max_examples=int(os.environ.get("COLLABVIZ_FUZZ_CHILDREN", 4)), deadline=None, derandomize=bool(os.environ.get("CI")), database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(detections=mutated_detections(), toml=mutated_toml())
def test_mutated_files_in_a_bounded_child(tmp_path_factory, detections, toml):
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "detections.json").write_bytes(detections)
    (folder / "p.toml").write_bytes(toml)
    r = subprocess.run([sys.executable, "-m", "collabviz", "run", str(folder / "detections.json"), "--quiet",
                        "--params", str(folder / "p.toml"), "--rrd", str(folder / "out.rrd")],
                       capture_output=True, text=True, cwd=ROOT, preexec_fn=bounded, timeout=TIME_LIMIT)
    check(r.returncode, r.stderr, folder)


def largest_accepted(hands: int, tracks: int, labels: int) -> int:
    """The most frames the loader's memory estimate admits for such a clip (bisected)."""
    from pipeline.detections import MAX_ARRAY_BYTES, estimated_bytes
    lo, hi = 0, 1
    while estimated_bytes(hi, hands, tracks, labels) <= MAX_ARRAY_BYTES:
        hi *= 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if estimated_bytes(mid, hands, tracks, labels) <= MAX_ARRAY_BYTES else (lo, mid)
    return lo


def test_the_bound_holds_on_the_largest_file_it_accepts(tmp_path):
    """At the loader's memory limit exactly, the child runs to the end (exit 0) in time
    and within its address space; one frame more and it refuses, in one line naming
    the file and clip.num_frames (exit 2), before allocating anything."""
    doc = json.loads(json.dumps(VALID))
    hands = len({(h["person"], h["side"]) for f in doc["frames"] for h in f["hands"]})
    tracks = len({o["track"] for f in doc["frames"] for o in f["objects"]})
    largest = largest_accepted(hands, tracks, len(doc["labels"]))
    for frames, status in ((largest, 0), (largest + 1, 2)):
        doc["clip"]["num_frames"] = frames
        path = tmp_path / f"long-{frames}.json"
        path.write_text(json.dumps(doc))
        r = subprocess.run([sys.executable, "-m", "collabviz", "run", str(path), "--quiet"], capture_output=True,
                           text=True, cwd=ROOT, preexec_fn=bounded, timeout=TIME_LIMIT)
        assert r.returncode == status, (frames, r.returncode, r.stderr)
        check(r.returncode, r.stderr, path)
        if status == 2:
            assert r.stderr.count("\n") == 1 and f"{path}: clip.num_frames: {frames} frames" in r.stderr, r.stderr
