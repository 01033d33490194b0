import argparse
import dataclasses

import pytest

from pipeline import Params, ParamsError
from pipeline import params as pm


def test_toml_round_trip(tmp_path):
    p = Params(k1=7, distance="centre", hand_object_threshold=0.05)
    path = tmp_path / "p.toml"
    p.save_toml(path)
    assert Params.load_toml(path) == p


def test_every_field_has_a_flag_and_flags_override_the_file(tmp_path):
    parser = argparse.ArgumentParser()
    parser.add_argument("--params")
    pm.add_arguments(parser)
    flags = {a.option_strings[0] for a in parser._actions if a.option_strings}
    assert {pm.flag(f) for f in dataclasses.fields(Params)} <= flags
    path = tmp_path / "p.toml"
    Params(k1=9, q1=3).save_toml(path)
    args = parser.parse_args(["--params", str(path), "--q1", "12", "--distance", "centre"])
    got = pm.from_arguments(args)
    assert (got.k1, got.q1, got.distance) == (9, 12, "centre")


@pytest.mark.parametrize("values, message", [
    ({"k1": 0}, "k1: must be >= 1"), ({"k1": 2.5}, "k1: expected an integer"),
    ({"distance": "manhattan"}, "distance: must be one of gap, centre"),
    ({"hand_object_threshold": float("nan")}, "must be finite"), ({"bogus": 1}, "unknown parameter"),
])
def test_bad_values_are_refused_with_the_field_named(values, message):
    with pytest.raises(ParamsError, match=message):
        Params.from_dict(values)


def test_bad_toml_names_the_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("k1 = ")
    with pytest.raises(ParamsError, match=str(path)):
        Params.load_toml(path)


def test_a_float_slider_value_is_taken_on_its_steps_digits():
    """Both panels read a slider through ``Control.value``: 0.1 + 0.2 steps away from a
    preset's 0.3 would otherwise be a parameter set no preset equals."""
    from collabviz.controls import controls
    by_name = {c.name: c for c in controls()}
    threshold = by_name["tool_object_threshold"]
    assert threshold.value(0.020000000000000004) == 0.02
    assert by_name["k1"].value(7) == 7 and by_name["grammar"].value("collab") == "collab"
