"""sweep() and sweep_csv() of general sweep files ([grid], [points], [sample]):
the CLI's sweep.csv, byte for byte, whatever the executor and chunking; the
whole sweep checked before any task runs."""

import csv
import io
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import skinswarm
from conftest import run_cli


def cli_csv(cli, sweep_file, out):
    p = run_cli(cli, "sweep", str(sweep_file), "--backend", "cpu", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return (out / "sweep.csv").read_text()


@pytest.fixture(scope="module")
def grid(tmp_path_factory, scenarios):
    """Two keys (one indexed) x two seeds, 120 steps of simulation 3: 8 runs."""
    d = tmp_path_factory.mktemp("grid")
    f = d / "grid.toml"
    f.write_text(
        f'scenario = "{(scenarios / "barrier.toml").as_posix()}"\noverrides = ["steps=120"]\nseeds = [1, 2]\n'
        '[grid]\n"defense.v_max" = [6.0, 10.0]\n"defense.c1a[2][2]" = [1.5, 3]\n'
    )
    return f


def test_a_grid_sweep_equals_the_cli_byte_for_byte(grid, cli, tmp_path):
    want = cli_csv(cli, grid, tmp_path / "out")
    assert want.count("\n") == 1 + 8
    assert skinswarm.sweep_csv(grid, backend="cpu") == want
    # Chunks of 3 runs on threads, of 1 run on forked processes: the same bytes.
    with ThreadPoolExecutor(2) as ex:
        assert skinswarm.sweep_csv(grid, backend="cpu", executor=ex, chunk_size=3) == want
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as ex:
        assert skinswarm.sweep_csv(grid, backend="cpu", executor=ex, chunk_size=1) == want


def test_the_table_is_the_csv_read_back(grid, cli, tmp_path):
    pd = pytest.importorskip("pandas")
    text = cli_csv(cli, grid, tmp_path / "out")
    df = skinswarm.sweep(grid, backend="cpu")
    assert list(df.columns) == text.splitlines()[0].split(",")
    assert list(df.columns[:3]) == ["defense.v_max", "defense.c1a[2][2]", "seed"]
    assert list(df.columns[3:]) == list(skinswarm.METRICS)
    # Every cell is the CSV's number (read by pandas; `never` in ct and alert_latency as NaN).
    plain = pd.read_csv(io.StringIO(text), na_values={"ct": ["never"], "alert_latency": ["never"]}, keep_default_na=False)
    pd.testing.assert_frame_equal(df, plain, check_dtype=False)
    assert df["dsr"].dtype == np.float64 and df["n_barrier"].dtype == np.int64
    # frame=False: the same columns as arrays, typed as the frame's.
    d = skinswarm.sweep(grid, backend="cpu", frame=False)
    assert list(d) == list(df.columns)
    for k in d:
        assert d[k].dtype == df[k].dtype, k
        assert np.array_equal(d[k], df[k].to_numpy(), equal_nan=True), k
    # The grid's order: the first key outermost, the seed innermost.
    assert list(d["defense.v_max"]) == [6.0] * 4 + [10.0] * 4 and list(d["seed"]) == [1, 2] * 4


def test_points_and_sample_sweeps_equal_the_cli(scenarios, cli, tmp_path):
    (tmp_path / "design.csv").write_text("defense.v_max,skin.k_damp,seed\n7.5,0.4,3\n12,0.65,3\n7.5,0.4,4\n")
    points = tmp_path / "points.toml"
    points.write_text(
        f'scenario = "{(scenarios / "barrier.toml").as_posix()}"\noverrides = ["steps=100"]\n'
        '[points]\nfile = "design.csv"\n'
    )
    sample = tmp_path / "sample.toml"
    sample.write_text(
        'scenario = "layering"\noverrides = ["steps=80"]\nseeds = [1]\n'
        '[sample]\nmethod = "lhs"\nn = 5\nseed = 9\n'
        '[sample.ranges]\n"defense.v_max" = [4.0, 12.0]\n"defense.counts[1]" = [40, 60]\n'
    )
    for f in (points, sample):
        want = cli_csv(cli, f, tmp_path / f"out-{f.stem}")
        assert skinswarm.sweep_csv(f, backend="cpu", chunk_size=2) == want, f.name
    # An integer key's sampled values are integers in the table.
    assert skinswarm.sweep(sample, backend="cpu", frame=False)["defense.counts[1]"].dtype == np.int64


def test_overlays_and_overrides_apply_as_on_the_command_line(grid, cli, tmp_path):
    overlay = tmp_path / "slow.toml"
    overlay.write_text("[threat]\nleader_speed = 9.0\n")
    p = run_cli(cli, "sweep", str(grid), "--backend", "cpu", "--overlay", str(overlay), "--set", "skin.k_damp=0.5",
                "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    got = skinswarm.sweep_csv(grid, backend="cpu", overlays=[overlay], overrides=["skin.k_damp=0.5"])
    assert got == (tmp_path / "out" / "sweep.csv").read_text()
    assert got != skinswarm.sweep_csv(grid, backend="cpu")


def test_a_bad_sweep_is_refused_before_any_task(scenarios, tmp_path):
    class Recorder:
        def submit(self, *a, **k):  # pragma: no cover - must not be called
            raise AssertionError("a task was submitted")

    f = tmp_path / "bad.toml"
    f.write_text(
        f'scenario = "{(scenarios / "barrier.toml").as_posix()}"\nseeds = [1]\n'
        '[grid]\n"defense.v_max" = [6.0, -2.0]\n'
    )
    with pytest.raises(skinswarm.ScenarioError, match="out of range") as e:
        skinswarm.sweep(f, backend="cpu", executor=Recorder())
    assert e.value.key == "defense.v_max" and e.value.line == 4 and e.value.path == str(f)
    with pytest.raises(ValueError, match="a robustness sweep file"):
        skinswarm.sweep_csv(scenarios / "sweep_robustness.toml")


def test_the_older_sweeps_run_in_chunks_too(scenarios, cli, tmp_path):
    # The robustness sweep (125 runs): columns in point order, equal to the CLI's rows.
    f = scenarios / "sweep_robustness.toml"
    serial = skinswarm.sweep(f, backend="cpu", frame=False)
    with ThreadPoolExecutor(2) as ex:
        chunked = skinswarm.sweep(f, backend="cpu", frame=False, executor=ex, chunk_size=40)
    assert list(chunked) == list(serial) == ["delta_d", "f_scale_factor", "seed", *skinswarm.METRICS]
    for k in serial:
        assert np.array_equal(chunked[k], serial[k], equal_nan=True), k
    p = run_cli(cli, "sweep", str(f), "--backend", "cpu", "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "out" / "sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(serial["lqi"]) == 125
    index = {(int(d), float(np.float32(fs)), int(s)): i for i, (d, fs, s) in
             enumerate(zip(serial["delta_d"], serial["f_scale_factor"], serial["seed"]))}
    for r in rows:
        i = index[(int(r["delta_d"]), float(np.float32(r["f_scale_factor"])), int(r["seed"]))]
        for k in skinswarm.METRICS:
            want = np.nan if r[k] == "never" else float(r[k])
            assert (np.isnan(want) and np.isnan(serial[k][i])) or serial[k][i] == want, (k, r)
