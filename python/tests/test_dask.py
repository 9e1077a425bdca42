"""Designs and sweeps on a Dask cluster: two local worker processes, the
chunks of runs as tasks of the client's executor; the results equal the serial
ones (and the CLI's)."""

import numpy as np
import pytest

import skinswarm

distributed = pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def client():
    # Worker processes (as on a real cluster: the tasks and their arguments are pickled).
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as c:
        yield c


def test_run_points_on_a_dask_cluster_equals_the_serial_run(client, scenarios):
    sc = skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": 120, "output.snapshots": []})
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(4.0, 14.0, 9), rng.uniform(0.1, 0.65, 9)])
    keys = ["defense.v_max", "skin.k_damp"]
    serial = skinswarm.run_points(sc, keys, X, backend="cpu")
    # Chunks of 1 row: nine tasks over the two workers.
    with distributed.get_task_stream(client) as tasks:
        got = skinswarm.run_points(sc, keys, X, backend="cpu", executor=client.get_executor(), chunk_size=1)
    assert list(got) == list(serial)
    for k in serial:
        assert np.array_equal(got[k], serial[k], equal_nan=True), k
    # Both workers took tasks (a distributed run, not one process's).
    assert len(tasks.data) == 9 and len({t["worker"] for t in tasks.data}) == 2


def test_a_sweep_on_a_dask_cluster_equals_the_cli_sweep_csv(client, scenarios, cli, tmp_path):
    from conftest import run_cli

    f = tmp_path / "grid.toml"
    f.write_text(
        f'scenario = "{(scenarios / "barrier.toml").as_posix()}"\noverrides = ["steps=120"]\nseeds = [1, 2, 3]\n'
        '[grid]\n"response.k_repel" = [0.5, 1.5, 3.0]\n"defense.c1a[2][2]" = [1.5, 4.0]\n'
    )
    p = run_cli(cli, "sweep", str(f), "--backend", "cpu", "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    want = (tmp_path / "out" / "sweep.csv").read_text()
    assert want.count("\n") == 1 + 18
    # Chunks of 4 runs: five tasks; each worker loads the plan once per call.
    with distributed.get_task_stream(client) as tasks:
        got = skinswarm.sweep_csv(f, backend="cpu", executor=client.get_executor(), chunk_size=4)
    assert got == want
    assert len(tasks.data) == 5 and len({t["worker"] for t in tasks.data}) == 2
    # The DataFrame is that CSV read back.
    pd = pytest.importorskip("pandas")
    import io

    df = skinswarm.sweep(f, backend="cpu", executor=client.get_executor(), chunk_size=4)
    never = {"ct": ["never"], "alert_latency": ["never"]}
    plain = pd.read_csv(io.StringIO(want), na_values=never, keep_default_na=False)
    pd.testing.assert_frame_equal(df, plain, check_dtype=False)
