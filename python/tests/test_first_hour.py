"""Issue 19 in Python: a blow-up's error type and the files save() writes after
it, save() normalising its path as the CLI does, errors about keyword
overrides in keyword form, and the types of state() and external_force."""

import json
import math

import numpy as np
import pytest

import skinswarm
from conftest import run_cli

# tests/guard.rs's first repro: large dt and F_scale, no speed limit, no damping.
BLOW_UP = {"dt": 0.5, "skin.f_scale": 1000.0, "defense.v_max": 0.0, "skin.xi_base": 0.0, "skin.k_damp": 0.0}


@pytest.fixture(scope="module")
def exploding(scenarios):
    return skinswarm.Scenario.load(scenarios / "barrier.toml", **BLOW_UP, **{"steps": 200, "output.snapshots": []})


def test_a_cpu_blow_up_raises_simulation_error_not_gpu_error(exploding):
    sim = skinswarm.Simulation(exploding, backend="cpu")
    with pytest.raises(skinswarm.SimulationError) as e:
        sim.run()
    assert not isinstance(e.value, skinswarm.GpuError)
    assert isinstance(e.value, RuntimeError)
    assert "non-finite" in str(e.value) or "not finite" in str(e.value), str(e.value)
    # A failed simulation takes no more steps.
    with pytest.raises(ValueError, match="failed earlier"):
        sim.step()


def test_save_after_a_blow_up_says_failed_with_rows_for_every_completed_step(exploding, tmp_path):
    sim = skinswarm.Simulation(exploding, backend="cpu")
    with pytest.raises(skinswarm.SimulationError) as e:
        sim.run()
    sim.save(tmp_path / "out")
    m = json.loads((tmp_path / "out" / "run.json").read_text())
    assert m["status"] == "failed"
    assert m["error"] == str(e.value)
    rows = (tmp_path / "out" / "metrics.csv").read_text().splitlines()[1:]
    assert len(rows) == m["steps_completed"] > 0
    assert int(rows[-1].split(",")[0]) == m["steps_completed"]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["steps_completed"] == m["steps_completed"]


def test_save_normalises_its_path_as_the_cli_does(scenarios, tmp_path):
    sim = skinswarm.Simulation(skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 2, "output.snapshots": []}), backend="cpu")
    sim.run()
    (tmp_path / "x").mkdir()
    sim.save(tmp_path / "x" / "missing" / ".." / "y")
    assert (tmp_path / "x" / "y" / "run.json").is_file()
    assert not (tmp_path / "x" / "missing").exists()


def test_keyword_override_errors_are_in_keyword_form(scenarios, cli):
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(scenarios / "barrier.toml", **{"defense.vmax": 8})
    msg = str(e.value)
    assert "--set" not in msg, msg
    assert "override **{'defense.vmax': 8}" in msg and "did you mean `v_max`?" in msg, msg
    assert e.value.key == "defense.vmax"
    with pytest.raises(skinswarm.ScenarioError) as e:
        skinswarm.Scenario.load(scenarios / "barrier.toml", **{"defense.v_max": math.inf})
    msg = str(e.value)
    assert "--set" not in msg and "a keyword override (over" in msg and "out of range" in msg, msg
    # Otherwise the CLI's message.
    p = run_cli(cli, "validate", str(scenarios / "barrier.toml"), "--set", "defense.v_max=inf")
    assert msg == p.stderr.strip().removeprefix("error: ").replace("--set (over", "a keyword override (over")


def test_state_types_are_the_snapshots(scenarios, tmp_path):
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 150, "output.snapshots": [150]})
    sim = skinswarm.Simulation(sc, backend="cpu")
    sim.run()
    s = sim.state()
    sim.save(tmp_path / "out")
    lines = (tmp_path / "out" / "snapshots" / "step_000150.csv").read_text().splitlines()
    head = lines[0].split(",")
    rows = [dict(zip(head, l.split(","))) for l in lines[1:]]
    assert s["barrier"].dtype == np.uint32 and s["group"].dtype == np.uint8
    assert [int(r["barrier"]) for r in rows] == s["barrier"].tolist()
    assert [r["group"] for r in rows] == [skinswarm.GROUPS[g] for g in s["group"]]
    assert s["barrier"].max() >= 1, "barrier units by step 150"


def test_integer_external_forces_are_cast(scenarios):
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 5, "output.snapshots": []})
    a = skinswarm.Simulation(sc, backend="cpu")
    b = skinswarm.Simulation(sc, backend="cpu")
    n = sc.n_agents
    ints = np.zeros((n, 2), dtype=np.int64)
    ints[sc.n_defense :, 0] = -3
    a.step(2, external_force=ints)
    b.step(2, external_force=ints.astype(np.float32))
    assert all(np.array_equal(a.state()[k], b.state()[k]) for k in a.state())
    with pytest.raises(TypeError, match="dtype bool"):
        a.step(external_force=np.zeros((n, 2), dtype=bool))
