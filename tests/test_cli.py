import json
import subprocess
import sys

import pytest

from conftest import ROOT


def cli(*args, check=True):
    return subprocess.run([sys.executable, "-m", "collabviz", *args], capture_output=True,
                          text=True, check=check, cwd=ROOT)


def test_run_prints_sentences_and_writes_result_json(tmp_path):
    out = tmp_path / "r.json"
    r = cli("run", "sample_clips/quickstart.json", "--json", str(out), "--k1", "3")
    assert "Action Stir(spoon, pot)" in r.stdout
    doc = json.loads(out.read_text())
    assert doc["format"] == "collabviz.result" and doc["params"]["k1"] == 3 and doc["sentences"]


def test_parse_json():
    d = json.loads(cli("parse", "--grammar", "yang", "LH", "PoS", "Tongs", "Grip", "Steak", "--json").stdout)
    assert d["commands"] == ["Grasp PoS(LH, Tongs)", "Action Grip(Tongs, Steak)"]


def test_bad_flag_value_is_one_line():
    r = cli("run", "sample_clips/quickstart.json", "--k1", "0", check=False)
    assert r.returncode == 2 and r.stderr.strip() == "collabviz: command line: k1: must be >= 1, got 0"


def test_params_prints_loadable_toml(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text(cli("params", "--q2", "4").stdout)
    from pipeline import Params
    assert Params.load_toml(path).q2 == 4


@pytest.mark.slow
def test_bench_quick_json():
    d = json.loads(cli("bench", "--quick", "--json").stdout)
    case = d["cases"][0]
    assert case["frames"] == 100 and case["seconds"] > 0 and case["yardstick_s"] > case["seconds"]
    for c in d["cases"]:  # every case the quick bench printed, with its verdict read from its ratio
        assert "skipped" in c or c["meets_target"] == (c["vs_yardstick"] <= c["target_vs_yardstick"]), c


def test_parse_with_a_terminal_the_grammar_lacks_is_one_line():
    r = cli("parse", "LH_P1", "PoS", "pot", check=False)
    assert r.returncode == 2 and r.stderr.strip() == \
        "collabviz: the collab grammar has no terminal for 'PoS' in: LH_P1 PoS pot"


def test_parse_a_huge_person_number_without_listing_every_hand():
    r = cli("parse", "RH_P99999999999", "spoon", "Stir", "pot", "--json")
    d = json.loads(r.stdout)
    assert d["commands"] == ["Grasp(RH_P99999999999, spoon)", "Action Stir(spoon, pot)"]


def test_every_command_taking_a_clip_resolves_bundled_names(tmp_path, monkeypatch, capsys):
    """From a folder without ./sample_clips (as from a wheel), the README's own examples:
    every command that takes a clip or a folder of clips resolves the bundled names."""
    from collabviz.cli import main
    monkeypatch.chdir(tmp_path)
    assert not (tmp_path / "sample_clips").exists()
    (tmp_path / "list.txt").write_text("l-not-touching-the-bowl\n")
    for args in (["sweep", "sample_clips", "--param", "k1", "--values", "7"],
                 ["sweep", "sample_clips/c-hold-pot-for-stir", "--param", "k1", "--values", "7"],
                 ["batch", "c-hold-pot-for-stir", "@list.txt", "--out", "b", "--workers", "1", "--quiet"],
                 ["eval", "sample_clips"], ["run", "c-hold-pot-for-stir"], ["explain", "c-hold-pot-for-stir"]):
        code = main(args)
        assert code == 0, (args, capsys.readouterr().err)
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert [(i["name"], i["status"]) for i in summary["inputs"]] == [
        ("c-hold-pot-for-stir", "ok"), ("l-not-touching-the-bowl", "ok")], summary["inputs"]
