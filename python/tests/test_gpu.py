"""The package on the GPU backend (lavapipe in CI): a step with an external force
matches the CPU's within `skinswarm verify`'s tolerance. Without an adapter the test
fails when CI is set (CI installs lavapipe) and skips loudly otherwise."""

import os

import numpy as np
import pytest

import skinswarm

# src/verify.rs: floats within 1e-5 of the buffer's scale after one step from the same state.
REL_TOL = 1e-5


def gpu_or_skip(sc):
    try:
        return skinswarm.Simulation(sc, backend="gpu")
    except skinswarm.GpuError as e:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"*** no GPU adapter: {e} ***")


def test_gpu_step_with_external_force_matches_the_cpu(scenarios):
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 10, "output.snapshots": []})
    gpu = gpu_or_skip(sc)
    cpu = skinswarm.Simulation(sc, backend="cpu")
    assert (gpu.backend, cpu.backend) == ("gpu", "cpu") and gpu.adapter
    n, nd = sc.n_agents, sc.n_defense
    f = np.zeros((n, 2), dtype=np.float32)
    f[nd:] = np.stack([np.arange(n - nd) % 7 - 3.0, np.arange(n - nd) % 5], axis=1) * 40.0
    for sim in (gpu, cpu):
        sim.step(external_force=f)
    g, c = gpu.state(), cpu.state()
    for key in ("class", "group"):
        assert np.array_equal(g[key], c[key])
    scale = max(np.abs(c["x"]).max(), np.abs(c["y"]).max())
    worst = max(np.abs(g["x"] - c["x"]).max(), np.abs(g["y"] - c["y"]).max())
    assert worst <= REL_TOL * scale
    # The force is seen: without it the threats would be elsewhere by far more than that.
    plain = skinswarm.Simulation(sc, backend="cpu")
    plain.step()
    effect = np.abs(plain.state()["x"][nd:] - c["x"][nd:]).max()
    assert effect > 100 * REL_TOL * scale
    # And a full (short) run on the GPU gives the CPU's metrics to f32 rounding of the sums.
    gpu.run()
    cpu.run()
    assert gpu.step_index == cpu.step_index == 10
    np.testing.assert_allclose(gpu.metrics()["lqi"], cpu.metrics()["lqi"], rtol=0, atol=1.0 / nd + 1e-7)
