"""run_points: a design's rows equal the CLI's runs of the same overrides, the
result does not depend on the executor or the chunking, and bad rows are
refused before anything runs."""

import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import skinswarm
from conftest import run_cli

# Short runs of simulation 3 (the threat is perceived by step ~60, the barrier forms by 120).
BASE = {"steps": 120, "output.snapshots": []}
KEYS = ["defense.v_max", "defense.c1a[2][2]", ("defense.c1a[0][0]", "defense.c1a[1][1]")]
X = np.array([[10.0, 1.5, 0.12], [6.5, 3.0, 0.05], [14.25, 0.75, 0.3], [8.0, 1.5, 0.12]])


@pytest.fixture(scope="module")
def barrier120(scenarios):
    return skinswarm.Scenario.load(scenarios / "barrier.toml", **BASE)


@pytest.fixture(scope="module")
def serial(barrier120):
    return skinswarm.run_points(barrier120, KEYS, X, backend="cpu")


def same(a, b):
    return list(a) == list(b) and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def test_every_row_equals_its_cli_run_alone(serial, scenarios, cli, tmp_path):
    assert list(serial) == list(skinswarm.METRICS) and all(v.shape == (4,) for v in serial.values())
    for r, (v_max, c22, c00) in enumerate(X):
        out = tmp_path / f"row{r}"
        v_max, c22, c00 = float(v_max), float(c22), float(c00)
        sets = [f"defense.v_max={v_max}", f"defense.c1a[2][2]={c22}", f"defense.c1a[0][0]={c00}",
                f"defense.c1a[1][1]={c00}", "output.snapshots=[]"]
        args = ["run", str(scenarios / "barrier.toml"), "--backend", "cpu", "--quiet", "--steps", "120",
                "--out", str(out)]
        p = run_cli(cli, *args, *[a for s in sets for a in ("--set", s)])
        assert p.returncode == 0, p.stderr
        want = skinswarm._experiments.finals(json.loads((out / "summary.json").read_text()))
        # Exact: the same f32 values, read back from the same shortest decimal text.
        got = {k: serial[k][r] for k in want}
        assert got.keys() == set(skinswarm.METRICS)
        for k, w in want.items():
            assert (np.isnan(w) and np.isnan(got[k])) or got[k] == w, (r, k, got[k], w)
    # The rows differ (the design is not degenerate).
    assert len(set(serial["drur"][:3])) > 1 or len(set(serial["ct"][:3])) > 1


def test_the_result_does_not_depend_on_the_executor_or_the_chunking(barrier120, serial):
    for chunk in (1, 3):
        assert same(serial, skinswarm.run_points(barrier120, KEYS, X, backend="cpu", chunk_size=chunk))
    with ThreadPoolExecutor(2) as ex:
        assert same(serial, skinswarm.run_points(barrier120, KEYS, X, backend="cpu", executor=ex, chunk_size=1))
    # Fork (Linux's default) and spawn: the forked workers get a thread pool of their own.
    for method in ("fork", "spawn"):
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context(method)) as ex:
            got = skinswarm.run_points(barrier120, KEYS, X, backend="cpu", executor=ex, chunk_size=3)
        assert same(serial, got), method


def test_a_path_with_an_overlay_gives_the_same_runs(serial, scenarios, tmp_path):
    overlay = tmp_path / "short.toml"
    overlay.write_text("steps = 120\n[output]\nsnapshots = []\n")
    got = skinswarm.run_points(scenarios / "barrier.toml", KEYS, X, backend="cpu", overlays=[overlay])
    assert same(serial, got)


def test_metrics_seeds_and_tied_keys(barrier120, serial):
    got = skinswarm.run_points(barrier120, KEYS, X, backend="cpu", metrics=["dsr", "ct"])
    assert list(got) == ["dsr", "ct"] and np.array_equal(got["ct"], serial["ct"], equal_nan=True)
    # seeds: row r runs with seeds[r], as the scenario with that seed does.
    two = skinswarm.run_points(barrier120, KEYS, X[:2], backend="cpu", seeds=[7, 8], metrics=["drur", "lqi_strict"])
    alone = [skinswarm.run_points(barrier120.with_seed(s), KEYS, X[i : i + 1], backend="cpu") for i, s in enumerate([7, 8])]
    for i in range(2):
        assert two["drur"][i] == alone[i]["drur"][0] and two["lqi_strict"][i] == alone[i]["lqi_strict"][0]
    # A tied column sets both keys: the same as the two keys in two columns.
    untied = skinswarm.run_points(barrier120, KEYS[:2] + ["defense.c1a[0][0]", "defense.c1a[1][1]"],
                                  np.column_stack([X, X[:, 2]]), backend="cpu")
    assert same(serial, untied)


def test_bad_rows_are_refused_before_anything_runs(barrier120):
    class Recorder:
        submitted = 0

        def submit(self, *a, **k):  # pragma: no cover - must not be called
            Recorder.submitted += 1
            raise AssertionError("a task was submitted")

    bad = X.copy()
    bad[2, 0] = -1.0  # defense.v_max >= 0
    with pytest.raises(skinswarm.ScenarioError, match=r"row 2 .*defense\.v_max.* = -1 is out of range") as e:
        skinswarm.run_points(barrier120, KEYS, bad, backend="cpu", executor=Recorder(), chunk_size=1)
    assert e.value.row == 2 and e.value.key == "defense.v_max" and Recorder.submitted == 0
    with pytest.raises(skinswarm.ScenarioError, match="unknown key `vmax`") as e:
        skinswarm.run_points(barrier120, ["defense.vmax"], [[3.0]], backend="cpu")
    assert e.value.row == 0 and e.value.key == "defense.vmax"
    # An integer key takes integral values (written as integers), not fractions.
    with pytest.raises(skinswarm.ScenarioError, match=r"row 1 .*expected a whole number"):
        skinswarm.run_points(barrier120, ["defense.counts[0]"], [[12.0], [12.5]], backend="cpu")
    with pytest.raises(skinswarm.ScenarioError, match="not finite|finite number"):
        skinswarm.run_points(barrier120, ["defense.v_max"], [[np.nan]], backend="cpu")
    with pytest.raises(ValueError, match=r"X: shape \(4,\); expected \(n, 3\)"):
        skinswarm.run_points(barrier120, KEYS, X[:, 0], backend="cpu")
    with pytest.raises(ValueError, match="unknown 'LQI'"):
        skinswarm.run_points(barrier120, KEYS, X, metrics=["LQI"], backend="cpu")
    with pytest.raises(ValueError, match="one seed per row"):
        skinswarm.run_points(barrier120, KEYS, X, seeds=[1], backend="cpu")
    with pytest.raises(ValueError, match="named more than once"):
        skinswarm.run_points(barrier120, ["defense.v_max", ("defense.v_max", "defense.eps")], [[1, 2]], backend="cpu")
    assert all(v.shape == (0,) for v in skinswarm.run_points(barrier120, KEYS, np.empty((0, 3))).values())
