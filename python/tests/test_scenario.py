"""Scenario.load, overrides, overlays, resolved() and the ScenarioError of bad input."""

import math

import pytest

import skinswarm
from conftest import run_cli


def test_load_and_resolved(scenarios):
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml")
    r = sc.resolved()
    # Values written in barrier.toml.
    assert (sc.name, sc.steps, sc.seed) == ("barrier", 300, 1)
    assert r["threat"]["leader_speed"] == 13.0
    assert r["dt"] == pytest.approx(0.1)  # f32 0.1 read back as a double
    assert sc.n_agents == sc.n_defense + sc.n_threat > 0
    sc.validate()


def test_overrides_use_the_cli_keys(scenarios):
    sc = skinswarm.Scenario.load(
        scenarios / "barrier.toml", **{"defense.v_max": 8, "steps": 20, "output.snapshots": [0, 20], "skin.enabled": False}
    )
    r = sc.resolved()
    assert r["defense"]["v_max"] == 8.0
    assert r["skin"]["enabled"] is False
    assert sc.steps == 20 and r["output"]["snapshots"] == [0, 20]
    assert sc.with_seed(7).seed == 7


def test_overlays_apply_in_order_then_overrides(scenarios, tmp_path):
    a = tmp_path / "a.toml"
    a.write_text("steps = 40\n[defense]\nv_max = 6.0\n")
    b = tmp_path / "b.toml"
    b.write_text("[defense]\nv_max = 7.0\n")
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml", overlays=[a, b], **{"steps": 30, "output.snapshots": []})
    assert sc.resolved()["defense"]["v_max"] == 7.0
    assert sc.steps == 30


def test_a_bad_overlay_value_names_the_overlay(scenarios, tmp_path):
    bad = tmp_path / "bad_overlay.toml"
    bad.write_text("[defense]\nv_max = -1.0\n")
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(scenarios / "barrier.toml", overlays=[bad])
    # The library's overlay loader names the file (and line 2) that set the key, as the CLI does.
    assert "bad_overlay.toml:2" in str(e.value), str(e.value)
    assert e.value.key == "defense.v_max"


def cli_error(cli, *args):
    p = run_cli(cli, "validate", *args)
    assert p.returncode == 2, p.stderr
    return p.stderr.strip().removeprefix("error: ")


def test_unknown_key_has_the_cli_message(scenarios, cli):
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(scenarios / "barrier.toml", **{"defense.v_maxx": 8})
    assert isinstance(e.value, ValueError)
    assert e.value.key == "defense.v_maxx"
    assert "unknown key `v_maxx`" in str(e.value)
    # The CLI's message, with the override in the keyword form it was given in.
    cli_msg = cli_error(cli, str(scenarios / "barrier.toml"), "--set", "defense.v_maxx=8")
    assert str(e.value) == cli_msg.replace("--set defense.v_maxx=8: ", "override **{'defense.v_maxx': 8}: ")


def test_nan_is_out_of_range(scenarios, cli):
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(scenarios / "barrier.toml", **{"defense.v_max": math.nan})
    assert e.value.key == "defense.v_max"
    assert "out of range" in str(e.value)
    cli_msg = cli_error(cli, str(scenarios / "barrier.toml"), "--set", "defense.v_max=nan")
    assert str(e.value) == cli_msg.replace("--set (over ", "a keyword override (over ")


def test_range_error_in_a_file_has_its_line(tmp_path, scenarios, cli):
    text = (scenarios / "barrier.toml").read_text().replace("dt = 0.1", "dt = 5.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(bad)
    line = 1 + text.splitlines().index("dt = 5.0")
    assert (e.value.key, e.value.line, e.value.path) == ("dt", line, str(bad))
    assert str(e.value) == cli_error(cli, str(bad))


def test_parse_error_has_its_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nsteps = = 3\n')
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(bad)
    assert e.value.line == 2
    assert e.value.key is None


def test_unsupported_override_type(scenarios):
    with pytest.raises(TypeError, match="override 'steps'"):
        skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": object()})
