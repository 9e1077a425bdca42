"""Simulation and Ensemble: stepping, state, metrics, analysis, summary, save
(byte-identical to the CLI's files on the CPU backend), sweep and render."""

import csv
import json

import numpy as np
import pytest

import skinswarm
from conftest import run_cli

# Short runs keep the suite cheap; 130 steps pass the paper's snapshots at 0, 100 and 120
# and the first barrier formation (the threat is perceived around step 90).
STEPS = 130
SNAPSHOTS = [0, 100, 120]  # the scenario's within STEPS (a snapshot past the end is an error)


@pytest.fixture(scope="module")
def barrier(scenarios):
    return skinswarm.Scenario.load(scenarios / "barrier.toml", **{"steps": STEPS, "output.snapshots": SNAPSHOTS})


@pytest.fixture(scope="module")
def finished(barrier):
    sim = skinswarm.Simulation(barrier, backend="cpu")
    sim.run()
    return sim


def test_unknown_backend(barrier):
    with pytest.raises(ValueError, match="unknown backend 'tpu'"):
        skinswarm.Simulation(barrier, backend="tpu")


def test_step_and_run_count_steps(barrier):
    sim = skinswarm.Simulation(barrier, backend="cpu")
    assert sim.step_index == 0 and sim.backend == "cpu" and sim.adapter is None
    sim.step()
    sim.step(4)
    assert sim.step_index == 5
    sim.run(steps=5)
    assert sim.step_index == 10
    sim.run()  # to the scenario's steps
    assert sim.step_index == STEPS
    assert len(sim.metrics()["step"]) == STEPS


def test_state_by_original_id(finished, barrier):
    s = finished.state()
    n = barrier.n_agents
    assert set(s) == {"pos", "vel", "x", "y", "vx", "vy", "group", "class", "alerted", "barrier"}
    assert all(len(v) == n for v in s.values())
    assert s["x"].dtype == np.float32 and s["alerted"].dtype == np.bool_
    # `pos` and `vel` are (n, dim) with the model's dimension (2 here); `x, y` and
    # `vx, vy` are their columns, element for element (the same floats, so exactly).
    assert s["pos"].shape == (n, 2) and s["vel"].shape == (n, 2) and s["pos"].dtype == np.float32
    assert np.array_equal(s["pos"][:, 0], s["x"]) and np.array_equal(s["pos"][:, 1], s["y"])
    assert np.array_equal(s["vel"][:, 0], s["vx"]) and np.array_equal(s["vel"][:, 1], s["vy"])
    # Defense first (ids 0..n_defense, classes 0..2), then threats (class -1).
    nd = barrier.n_defense
    assert s["group"].dtype == np.uint8 and s["barrier"].dtype == np.uint32
    assert (s["group"][:nd] == 0).all() and (s["group"][nd:] == 1).all()
    assert [skinswarm.GROUPS[g] for g in (0, 1)] == ["defense", "threat"]
    assert set(np.unique(s["class"][:nd])) <= {0, 1, 2} and (s["class"][nd:] == -1).all()
    assert not s["alerted"][nd:].any()
    assert s["alerted"][:nd].any()  # by step 130 the threat has been detected


def test_metrics_columns_are_the_csv_header(finished, tmp_path):
    finished.save(tmp_path / "out")
    with open(tmp_path / "out" / "metrics.csv") as f:
        header = next(csv.reader(f))
    m = finished.metrics()
    assert list(m) == header
    assert (m["step"] == np.arange(1, STEPS + 1)).all()
    df = finished.metrics(frame=True)
    assert list(df.columns) == header and len(df) == STEPS


def test_analysis_and_summary(finished):
    a = finished.analysis()
    m = finished.metrics()
    # The last row's adaptive parameters are the last step's analysis.
    assert a["n_p"] == m["n_perceived"][-1]
    assert a["n_barrier"] == m["n_barrier"][-1]
    assert a["rho_perception"] == pytest.approx(float(m["rho_perception"][-1]), rel=0, abs=0)
    s = finished.summary()
    assert s["steps_completed"] == STEPS
    assert s["final"]["dsr"] == pytest.approx(float(m["dsr"][-1]), rel=0, abs=0)


def test_save_equals_the_cli_byte_for_byte(barrier, scenarios, cli, tmp_path):
    cli_dir, py_dir = tmp_path / "cli", tmp_path / "py"
    p = run_cli(
        cli, "run", str(scenarios / "barrier.toml"), "--backend", "cpu", "--set", f"steps={STEPS}",
        "--set", f"output.snapshots={SNAPSHOTS}", "--quiet",
        "--out", str(cli_dir),
    )
    assert p.returncode == 0, p.stderr
    sim = skinswarm.Simulation(barrier, backend="cpu")
    sim.run()
    sim.save(py_dir)
    files = sorted(x.relative_to(cli_dir) for x in cli_dir.rglob("*") if x.is_file())
    assert files == sorted(x.relative_to(py_dir) for x in py_dir.rglob("*") if x.is_file())
    for f in files:
        if f.name in ("metrics.csv",) or f.parent.name == "snapshots":
            assert (cli_dir / f).read_bytes() == (py_dir / f).read_bytes(), f
    a, b = (json.loads((d / "summary.json").read_text()) for d in (cli_dir, py_dir))
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    ra, rb = (json.loads((d / "run.json").read_text()) for d in (cli_dir, py_dir))
    # Times differ; the commit differs only when the CLI and the package were built from different trees.
    for k in ("start_time", "end_time", "git_commit"):
        ra.pop(k), rb.pop(k)
    # The files each wrote, with their digests: the same but summary.json's (its wall time differs).
    fa, fb = ra.pop("files"), rb.pop("files")
    assert sorted(fa) == sorted(fb) == sorted(str(f) for f in files if f.name != "run.json")
    fa.pop("summary.json"), fb.pop("summary.json")
    assert fa == fb
    assert ra == rb
    with pytest.raises(FileExistsError, match="not empty"):
        sim.save(py_dir)
    sim.save(py_dir, force=True)


def test_ensemble_members_equal_their_solo_runs(barrier):
    members = [barrier.with_seed(s) for s in (1, 2, 3)]
    ens = skinswarm.Ensemble(members, backend="cpu")
    ens.run(steps=40)
    assert len(ens) == 3 and ens.step_index == 40
    solo = skinswarm.Simulation(members[1], backend="cpu")
    solo.run(steps=40)
    m = ens.metrics()[1]
    for k, v in solo.metrics().items():
        assert np.array_equal(m[k], v), k
    for k, v in solo.state().items():
        assert np.array_equal(ens.state()[1][k], v), k
    assert len(ens.summary()) == len(ens.analysis()) == 3


def test_sweep_table_equals_the_cli(scenarios, cli, tmp_path):
    p = run_cli(cli, "sweep", str(scenarios / "sweep_robustness.toml"), "--backend", "cpu", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    t = skinswarm.sweep(scenarios / "sweep_robustness.toml", backend="cpu")
    assert len(t["lqi"]) == len(rows)
    # sweep.csv is written sorted; match rows by their point.
    got = {(int(d), repr(float(fs)), int(s)): (float(l), c) for d, fs, s, l, c in
           zip(t["delta_d"], t["f_scale_factor"], t["seed"], t["lqi"], t["ct"])}
    for r in rows:
        lqi, ct = got[(int(r["delta_d"]), repr(float(np.float32(r["f_scale_factor"]))), int(r["seed"]))]
        # The table holds the CSV's numbers (the f32 written shortest, read back as float64).
        assert lqi == float(r["lqi"])
        assert (np.isnan(ct) and r["ct"] == "never") or ct == float(r["ct"])


def test_render_is_the_cli_frame(barrier, scenarios, cli, tmp_path):
    from matplotlib.image import imread

    p = run_cli(
        cli, "run", str(scenarios / "barrier.toml"), "--backend", "cpu", "--steps", "20", "--quiet",
        "--frames", "at=20", "--size", "160x120", "--out", str(tmp_path),
    )
    assert p.returncode == 0, p.stderr
    sim = skinswarm.Simulation(barrier, backend="cpu")
    sim.run(steps=20)
    img = skinswarm.render(sim, size=(160, 120))
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    png = imread(tmp_path / "frames" / "frame_000020.png")  # float in [0, 1], RGBA
    assert np.array_equal(np.round(png[..., :3] * 255).astype(np.uint8), img)
    with pytest.raises(ValueError, match="allowed 16..=8192"):
        skinswarm.render(sim, size=(0, 10))


def test_a_clustered_two_front_run_shows_its_fronts(scenarios, tmp_path):
    # two_fronts.toml with the clustered analysis: at step 150 both swarms are
    # perceived, apart (docs/model.md): two fronts whose units add up to n_barrier.
    sc = skinswarm.Scenario.load(
        scenarios / "two_fronts.toml",
        **{"steps": 150, "response.analysis": "clustered", "output.snapshots": []},
    )
    sim = skinswarm.Simulation(sc, backend="cpu")
    sim.run()
    a = sim.analysis()
    assert a["n_fronts"] == len(a["fronts"]) == 2
    assert sum(f["n_barrier"] for f in a["fronts"]) == a["n_barrier"] > 0
    # The fronts point east and north (within 10 degrees), in either order.
    angles = sorted(float(np.degrees(np.arctan2(f["d_threat"][1], f["d_threat"][0]))) for f in a["fronts"])
    assert abs(angles[0]) < 10 and abs(angles[1] - 90) < 10, angles
    # The metrics are the CSV's columns: the groups' and n_fronts included.
    sim.save(tmp_path / "out")
    with open(tmp_path / "out" / "metrics.csv") as f:
        rows = list(csv.reader(f))
    m = sim.metrics()
    assert list(m) == rows[0]
    assert m["n_fronts"][-1] == 2 and int(rows[-1][-1]) == 2
    assert m["first_detected_1"][-1] == int(rows[-1][rows[0].index("first_detected_1")])


def test_a_fronts_sweep_table_equals_the_cli(scenarios, cli, tmp_path):
    # A small fronts sweep (2 angles x 2 analyses x 1 seed, 140 steps: both swarms detected).
    f = tmp_path / "fronts.toml"
    f.write_text(
        f'scenario = "{(scenarios / "two_fronts.toml").as_posix()}"\nangle = [60, 150]\n'
        'analysis = ["single", "clustered"]\nseeds = [1]\noverrides = ["steps=140", "output.snapshots=[]"]\n'
    )
    p = run_cli(cli, "sweep", str(f), "--backend", "cpu", "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    with open(tmp_path / "out" / "sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = skinswarm.sweep(f, backend="cpu")
    assert len(t["dsr"]) == len(rows) == 4
    got = {(float(a), an, int(s)): (float(d), float(c), int(f0)) for a, an, s, d, c, f0 in
           zip(t["angle"], t["analysis"], t["seed"], t["dsr"], t["caip"], t["first_detected_0"])}
    for r in rows:
        d, c, f0 = got[(float(r["angle"]), r["analysis"], int(r["seed"]))]
        assert d == float(np.float32(r["dsr"])) and c == float(np.float32(r["caip"]))
        assert f0 == int(r["first_detected_0"])
    members, points = skinswarm.sweep_members(f)
    assert len(members) == 4 and points[0] == (60.0, "single", 1)
