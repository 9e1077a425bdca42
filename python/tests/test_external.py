"""The external force of step(external_force=...): exactness of a zero force,
its effect on one step, and bad arrays."""

import numpy as np
import pytest

import skinswarm


@pytest.fixture(scope="module")
def free(scenarios):
    # No speed limit for the threats, so one step's velocity change is exactly F / m dt
    # (with the limit the clipped velocity would hide it).
    return skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 40, "output.snapshots": [], "threat.v_max": 0.0})


def states_equal(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a)


def test_zero_force_is_no_force_bit_for_bit(free):
    a = skinswarm.Simulation(free, backend="cpu")
    b = skinswarm.Simulation(free, backend="cpu")
    zeros = np.zeros((free.n_agents, 2))
    for _ in range(20):
        a.step()
        b.step(external_force=zeros)
    assert states_equal(a.state(), b.state())
    for k, v in a.metrics().items():
        assert np.array_equal(v, b.metrics()[k]), k


def test_force_on_one_agent_changes_only_it_in_that_step(free):
    a = skinswarm.Simulation(free, backend="cpu")
    b = skinswarm.Simulation(free, backend="cpu")
    a.run(steps=5)
    b.run(steps=5)
    k = free.n_defense + 3  # a threat
    f = np.zeros((free.n_agents, 2), dtype=np.float32)
    f[k] = (40.0, -25.0)
    a.step()
    b.step(external_force=f)
    sa, sb = a.state(), b.state()
    others = np.arange(free.n_agents) != k
    # Forces are computed from the positions at the start of the step, so every other
    # agent's step is the same computation, bit for bit.
    for key in sa:
        assert np.array_equal(sa[key][others], sb[key][others]), key
    r = b.scenario.resolved()
    dv = f[k] / r["threat"]["mass"] * r["dt"]
    got = np.array([sb["vx"][k] - sa["vx"][k], sb["vy"][k] - sa["vy"][k]])
    # float32 sums: (F_int + F_ext) / m dt versus F_int / m dt rounds differently by a few
    # ulps of the velocity (|v| < 100 here, ulp ~ 8e-6), far below |dv| ~ 0.3.
    np.testing.assert_allclose(got, dv, rtol=0, atol=1e-4)
    # The force is for that call only: the next step without one follows the dynamics.
    b.step()
    assert b.step_index == 7


def test_force_steers_the_group(free):
    """A constant push along +y on every threat for 20 steps shifts their mean y as the
    mean of a linear system: the flock's pair forces depend only on relative positions
    (a common shift leaves them unchanged), and the navigation feedback toward the leader
    is linear, -c1 (y - y_r) - c2 (v - v_r), so the shift follows the same
    semi-implicit Euler recursion with F / m, -c1 y, -c2 v."""
    a = skinswarm.Simulation(free, backend="cpu")
    b = skinswarm.Simulation(free, backend="cpu")
    nd, n = free.n_defense, free.n_agents
    push = 2.0
    f = np.zeros((n, 2))
    f[nd:, 1] = push
    a.step(20)
    b.step(20, external_force=f)
    r = free.resolved()
    law, m, dt = r["threat"]["law"], r["threat"]["mass"], r["dt"]
    assert law["navigation"] == "linear"
    y = v = 0.0
    for _ in range(20):
        v += (push - law["c1"] * y - law["c2"] * v) / m * dt
        y += v * dt
    dy = float(np.mean(b.state()["y"][nd:], dtype=np.float64) - np.mean(a.state()["y"][nd:], dtype=np.float64))
    # Far from the defense at step 20 (no contact); what remains is float32 rounding of
    # positions ~300 (ulp 3e-5) against a shift of ~3.6: 1e-3 relative is ample.
    assert dy == pytest.approx(y, rel=1e-3)


@pytest.mark.parametrize(
    "force, exc, message",
    [
        (np.zeros((3, 2)), ValueError, r"shape \(3, 2\); expected"),
        (np.zeros(10), ValueError, r"shape \(10,\); expected"),
        ("n_by_3", ValueError, r"expected \(\d+, 2\)"),
        ("strings", TypeError, "dtype <U1; allowed: a float or integer array"),
        ("nan", ValueError, "row 7 is not finite"),
    ],
)
def test_bad_arrays(free, force, exc, message):
    sim = skinswarm.Simulation(free, backend="cpu")
    n = free.n_agents
    if isinstance(force, str):
        force = {
            "n_by_3": np.zeros((n, 3)),
            "strings": np.full((n, 2), "a"),
            "nan": np.where(np.arange(n)[:, None] == 7, np.nan, np.zeros((n, 2))),
        }[force]
    with pytest.raises(exc, match=message):
        sim.step(external_force=force)
    assert sim.step_index == 0


def test_ensemble_force_is_per_member(free):
    ens = skinswarm.Ensemble([free, free.with_seed(2)], backend="cpu")
    solo = skinswarm.Simulation(free.with_seed(2), backend="cpu")
    n = free.n_agents
    f = np.zeros((2 * n, 2))
    f[n + free.n_defense :, 0] = 3.0  # the second member's threats
    g = f[n:]
    ens.step(3, external_force=f)
    solo.step(3, external_force=g)
    assert all(np.array_equal(ens.state()[1][k], v) for k, v in solo.state().items())
    plain = skinswarm.Simulation(free, backend="cpu")
    plain.step(3)
    assert all(np.array_equal(ens.state()[0][k], v) for k, v in plain.state().items())
