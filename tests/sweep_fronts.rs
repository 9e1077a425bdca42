//! The fronts sweep (issue 13): a tiny sweep's files have the expected rows,
//! columns and derived relations; shards merged equal the unsharded sweep;
//! the angle puts threat group 1 where the sweep file says; bad inputs exit 2
//! naming the file, the key and the allowed range; the GPU ensemble runs it
//! (skipped without an adapter). Sweeps of 2 x 2 x 2 runs of 80 steps, from
//! threats placed closer than two_fronts.toml's, keep each case well under a second.

use std::path::{Path, PathBuf};

use skinswarm::params::{Analysis, THREAT_CLASS};
use skinswarm::sweep::{FrontsSweep, FRONTS_HEADER};

mod common;
use common::{bin, context, scenario_path, stderr};

/// Steps of the tiny sweeps.
const STEPS: u32 = 80;

/// A copy of two_fronts.toml in `dir` as `base.toml` with both groups starting
/// 160 from `q_d` (detected within the run), and a fronts sweep file over it.
fn sweep_file(dir: &Path, angles: &str, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let two = std::fs::read_to_string(scenario_path("two_fronts.toml")).unwrap();
    assert!(two.contains("[[295.0, 0.0], [0.0, 0.0]]") && two.contains("[[0.0, 295.0], [0.0, 0.0]]"));
    let base = two
        .replace("[[295.0, 0.0], [0.0, 0.0]]", "[[160.0, 0.0], [0.0, 0.0]]")
        .replace("[[0.0, 295.0], [0.0, 0.0]]", "[[0.0, 160.0], [0.0, 0.0]]");
    std::fs::write(dir.join("base.toml"), base).unwrap();
    let p = dir.join("fronts.toml");
    let text = format!(
        "scenario = \"base.toml\"\nangle = {angles}\nanalysis = [\"single\", \"clustered\"]\nseeds = [1, 2]\n\
         overrides = [\"steps={STEPS}\", \"output.snapshots=[]\"]\n{extra}"
    );
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `sweep FILE ARGS --out OUT`, asserting success.
fn sweep(file: &Path, out: &Path, args: &[&str]) -> String {
    let o = bin().arg("sweep").arg(file).args(args).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    stderr(&o)
}

/// The data lines of a CSV file, split into fields (after checking its header).
fn rows(path: &Path, header: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header), "{}", path.display());
    lines.map(|l| l.split(',').map(str::to_string).collect()).collect()
}

#[test]
fn a_tiny_fronts_sweep_writes_its_rows_summary_plot_and_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let file = sweep_file(tmp.path(), "[0, 180]", "");
    let out = tmp.path().join("out");
    sweep(&file, &out, &[]);
    let runs = rows(&out.join("sweep.csv"), FRONTS_HEADER);
    assert_eq!(runs.len(), 2 * 2 * 2, "angles x analyses x seeds");
    let order: Vec<(&str, &str, &str)> = runs.iter().map(|r| (r[0].as_str(), r[1].as_str(), r[2].as_str())).collect();
    assert_eq!(order[..3], [("0", "single", "1"), ("0", "single", "2"), ("0", "clustered", "1")]);
    assert_eq!(order[7], ("180", "clustered", "2"));
    for r in &runs {
        assert_eq!(r.len(), 11, "{r:?}");
        let f = |k: usize| r[k].parse::<f64>().unwrap();
        let (dsr, caip) = (f(3), f(4));
        // DSR and CAIP split the steps (without / with a core intrusion): they sum to 1 up to f32 rounding.
        assert!((dsr + caip - 1.0).abs() <= 1e-6, "{r:?}");
        // The steps with an intrusion (CAIP x steps, an integer) lie between the larger
        // group's count and the sum of the groups' counts.
        let hit = (caip * STEPS as f64).round() as u32;
        let (c0, c1): (u32, u32) = (r[9].parse().unwrap(), r[10].parse().unwrap());
        assert!(c0.max(c1) <= hit && hit <= c0 + c1, "{r:?}");
        for k in [5, 6] {
            assert!((0.0..=1.0).contains(&f(k)), "{r:?}");
        }
        // Both groups start 160 from q_d: the defense perceives each within the run.
        for k in [7, 8] {
            let step: u32 = r[k].parse().unwrap_or_else(|_| panic!("group detected: {r:?}"));
            assert!((1..=STEPS).contains(&step), "{r:?}");
        }
    }
    let header = "angle,analysis,runs,dsr_mean,dsr_std,caip_mean,caip_std,drur_mean,drur_std,drur_avg_mean,\
                  drur_avg_std,detected_0,detected_1,first_detected_0_mean,first_detected_1_mean,core_steps_0_mean,\
                  core_steps_1_mean";
    let sums = rows(&out.join("sweep_summary.csv"), header);
    assert_eq!(sums.len(), 2 * 2, "one row per (angle, analysis)");
    for (s, pair) in sums.iter().zip(runs.chunks(2)) {
        assert_eq!((&s[0], &s[1], s[2].as_str()), (&pair[0][0], &pair[0][1], "2"));
        // The mean and population standard deviation of the two seeds' values (6 decimals written).
        for (col, k) in [(3, 3), (7, 5), (9, 6)] {
            let (a, b): (f64, f64) = (pair[0][k].parse().unwrap(), pair[1][k].parse().unwrap());
            let (mean, std): (f64, f64) = (s[col].parse().unwrap(), s[col + 1].parse().unwrap());
            assert!((mean - (a + b) / 2.0).abs() <= 1e-6 && (std - (a - b).abs() / 2.0).abs() <= 1e-6, "{s:?}");
        }
        assert_eq!((s[11].as_str(), s[12].as_str()), ("2", "2"), "both groups detected in both runs");
    }
    assert!(std::fs::metadata(out.join("fronts_sweep.png")).unwrap().len() > 1000);
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(m["status"], "completed");
    assert_eq!(m["points"], 8);
    assert_eq!(m["sweep"]["angle"], serde_json::json!([0.0, 180.0]));
    assert_eq!(m["sweep"]["analysis"], serde_json::json!(["single", "clustered"]));
    assert_eq!(m["sweep"]["seeds"], serde_json::json!([1, 2]));
    assert_eq!(m["steps_completed"], STEPS);
}

#[test]
fn merged_shards_equal_the_unsharded_fronts_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let file = sweep_file(tmp.path(), "[0, 90]", "");
    let (whole, parts) = (tmp.path().join("whole"), tmp.path().join("parts"));
    sweep(&file, &whole, &[]);
    for s in ["0/3", "1/3", "2/3"] {
        sweep(&file, &parts, &["--shard", s]);
    }
    let head = std::fs::read_to_string(parts.join("sweep.part-1-of-3.csv")).unwrap();
    assert_eq!(head.lines().nth(1), Some(format!("index,{FRONTS_HEADER}").as_str()));
    assert_eq!(head.lines().count(), 2 + 3, "runs 1, 4 and 7 of 8");
    let o = bin().arg("sweep-merge").arg(&parts).output().unwrap();
    assert!(o.status.success() && stderr(&o).contains("merged 8 runs"), "{}", stderr(&o));
    for f in ["sweep.csv", "sweep_summary.csv", "fronts_sweep.png"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
    let read =
        |p: PathBuf| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let (a, b) = (read(whole.join("sweep.json")), read(parts.join("sweep.json")));
    for k in ["status", "sweep", "sweep_hash", "base_scenario_hash", "points", "runs_here", "steps_completed"] {
        assert_eq!(a[k], b[k], "`{k}`");
    }
    // Edited rows are refused (exit 2), naming the part, the row and the problem.
    let csv = parts.join("sweep.part-1-of-3.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let row = text.lines().nth(2).unwrap().to_string();
    assert!(row.starts_with("1,0,single,2,"), "{row}");
    let field = |k: usize, v: &str| {
        let mut f: Vec<&str> = row.split(',').collect();
        f[k] = v;
        text.replacen(&row, &f.join(","), 1)
    };
    for (edited, problem) in [
        (
            field(2, "clustered"),
            "row 1 (run 1): angle 0, analysis clustered, seed 2; the sweep's run 1 has 0, single, 2",
        ),
        (field(2, "kmeans"), "row 1: analysis `kmeans` is neither `single` nor `clustered`"),
        (field(4, "1.5"), "row 1: dsr `1.5` is not a number in [0, 1]"),
        (field(7, "NaN"), "row 1: drur_avg `NaN` is not a number in [0, 1]"),
        (field(8, "0"), &format!("row 1: first_detected `0` is neither `never` nor a step in 1..={STEPS}")),
        (field(11, "81"), &format!("row 1: core_steps `81` is not a count in 0..={STEPS}")),
        (text.replacen(&row, &format!("{row},1"), 1), "has 13 columns, expected 12"),
    ] {
        std::fs::write(&csv, edited).unwrap();
        // --force: the first merge's sweep.csv is there (refused without it, tests/trust_data.rs).
        let o = bin().arg("sweep-merge").arg(&parts).arg("--force").output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("sweep.part-1-of-3.csv") && err.contains(problem), "expected `{problem}` in: {err}");
    }
}

/// Angle (degrees, in [0, 180]) between `a` and `b` seen from `c`.
/// A planar point's components.
fn xy(p: skinswarm::params::Point) -> [f32; 2] {
    [p[0], p[1]]
}

fn angle_about(a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> f64 {
    let (u, v) = ([a[0] - c[0], a[1] - c[1]], [b[0] - c[0], b[1] - c[1]]);
    let (u, v) = (u.map(f64::from), v.map(f64::from));
    let cos = (u[0] * v[0] + u[1] * v[1]) / (u[0].hypot(u[1]) * v[0].hypot(v[1]));
    cos.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn the_angle_rotates_group_1_about_the_defended_point() {
    let text =
        "scenario = \"two_fronts.toml\"\nangle = [0, 45, 90, 135, 180]\nanalysis = [\"clustered\"]\nseeds = [1]\n";
    // q_d moved off the origin: the rotation is about it, not about (0, 0).
    let q = [10.0f32, -5.0];
    let sw = FrontsSweep::from_toml(text, Path::new("fronts.toml"), |base: &Path, o: &[String]| {
        let mut sc = skinswarm::shipped::scenario(&base.to_string_lossy(), o)?;
        sc.defense.leader_position = q.into();
        Ok((sc, base.to_path_buf()))
    })
    .unwrap();
    let g0 = sw.base.threats[0].waypoints.clone();
    let g1 = sw.base.threats[1].waypoints.clone();
    for p in &sw.points {
        let sc = skinswarm::sweep::fronts_point_scenario(&sw.base, p);
        assert_eq!(sc.response.analysis, Analysis::Clustered);
        assert_eq!(sc.threats[0].waypoints, g0, "group 0 stays");
        let w = &sc.threats[1].waypoints;
        // f32 coordinates about 300 from q_d carry about 3e-5 of rounding: 1e-3 degrees is 100 times that.
        let got = angle_about(xy(g0[0]), xy(w[0]), q);
        assert!((got - p.angle as f64).abs() < 1e-3, "angle {}: {got}", p.angle);
        // Counter-clockwise from group 0: the cross product's sign (0 and 180 aside).
        let cross = (g0[0][0] - q[0]) * (w[0][1] - q[1]) - (g0[0][1] - q[1]) * (w[0][0] - q[0]);
        if p.angle > 0.0 && p.angle < 180.0 {
            assert!(cross > 0.0, "angle {}: clockwise", p.angle);
        }
        // A rotation: every waypoint keeps its distance to q_d, and the waypoints their angles to each other.
        for (a, b) in w.iter().zip(&g1) {
            let d = |x: [f32; 2]| f64::from(x[0] - q[0]).hypot(f64::from(x[1] - q[1]));
            assert!((d(xy(*a)) - d(xy(*b))).abs() < 1e-3, "{a:?} vs {b:?}");
        }
        // The placement follows the first waypoint: every group-1 threat starts within
        // threat_radius of it (plus f32 rounding of positions about 300 from the origin).
        let agents = skinswarm::state::initial_agents(&sc);
        let r = sc.placement.threat_radius + 1e-3;
        let mut n = 0;
        for (pos, class) in agents.pos.iter().zip(&agents.class) {
            if *class == THREAT_CLASS + 1 {
                n += 1;
                assert!((pos.x - w[0][0]).hypot(pos.y - w[0][1]) <= r, "{pos:?} far from {:?}", w[0]);
            }
        }
        assert_eq!(n, sc.threats[1].count as usize);
    }
}

/// Runs `sweep file`, expecting exit 2 and every one of `want` in the message.
fn refused(file: &Path, want: &[&str]) {
    let o = bin().arg("sweep").arg(file).arg("--out").arg(file.with_extension("out")).output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for w in want {
        assert!(err.contains(w), "expected `{w}` in: {err}");
    }
}

#[test]
fn bad_fronts_sweeps_exit_2_naming_the_file_the_key_and_the_range() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    refused(&sweep_file(&d.join("a"), "[0, 200]", ""), &["fronts.toml", "angle[1]", "200", "[0, 180]"]);
    refused(&sweep_file(&d.join("b"), "[-10]", ""), &["fronts.toml", "angle[0]", "[0, 180]"]);
    refused(&sweep_file(&d.join("c"), "[]", ""), &["fronts.toml", "angle / analysis / seeds", "non-empty"]);
    refused(&sweep_file(&d.join("d"), "[30, 30]", ""), &["fronts.toml", "angle[1]", "distinct"]);
    refused(&sweep_file(&d.join("e"), "[0]", "delta_d = [0]\n"), &["fronts.toml", "unknown field `delta_d`"]);
    let f = sweep_file(&d.join("f"), "[0]", "");
    let text = std::fs::read_to_string(&f).unwrap().replace("\"clustered\"", "\"kmeans\"");
    std::fs::write(&f, text).unwrap();
    refused(&f, &["fronts.toml", "analysis", "kmeans", "single", "clustered"]);
    // A base scenario with one threat group.
    let g = d.join("g");
    std::fs::create_dir_all(&g).unwrap();
    std::fs::copy(scenario_path("barrier.toml"), g.join("one.toml")).unwrap();
    std::fs::write(
        g.join("fronts.toml"),
        "scenario = \"one.toml\"\nangle = [90]\nanalysis = [\"single\"]\nseeds = [1]\n",
    )
    .unwrap();
    refused(
        &g.join("fronts.toml"),
        &["fronts.toml", "`scenario`", "one.toml (1 threat group)", "exactly 2 [[threats]]"],
    );
}

#[test]
fn the_gpu_ensemble_runs_the_fronts_sweep_like_the_cpu() {
    let Some(_ctx) = context() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let file = sweep_file(tmp.path(), "[0, 150]", "");
    let (cpu, gpu) = (tmp.path().join("cpu"), tmp.path().join("gpu"));
    sweep(&file, &cpu, &["--backend", "cpu"]);
    let err = sweep(&file, &gpu, &["--backend", "gpu"]);
    assert!(err.contains("gpu ensemble"), "{err}");
    let (c, g) = (rows(&cpu.join("sweep.csv"), FRONTS_HEADER), rows(&gpu.join("sweep.csv"), FRONTS_HEADER));
    assert_eq!(c.len(), g.len());
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(gpu.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(m["backend"], "gpu");
    let counts = m["base_scenario"]["defense"]["counts"].as_array().unwrap();
    let n_defense: f64 = counts.iter().map(|c| c.as_f64().unwrap()).sum();
    for (c, g) in c.iter().zip(&g) {
        assert_eq!(c[..3], g[..3], "the same runs in the same order");
        // The backends' trajectories differ by f32 rounding (~1e-4 after 50 steps, see
        // tests/gpu.rs): an agent on a boundary may fall on the other side. No threat reaches
        // the core in 80 steps (160 - 80 x 1.3 = 56 > 15), so DSR and CAIP agree exactly; a
        // group's first detection may move by a step; DRUR by a few defenders' shares.
        assert_eq!(c[3..5], g[3..5], "dsr, caip: {c:?} vs {g:?}");
        for k in [7, 8] {
            let (a, b): (u32, u32) = (c[k].parse().unwrap(), g[k].parse().unwrap());
            assert!(a.abs_diff(b) <= 1, "first_detected: {c:?} vs {g:?}");
        }
        for k in [5, 6] {
            let (a, b): (f64, f64) = (c[k].parse().unwrap(), g[k].parse().unwrap());
            assert!((a - b).abs() <= 3.0 / n_defense + 1e-6, "drur: {c:?} vs {g:?}");
        }
    }
}

#[test]
fn the_shipped_fronts_sweep_is_built_in_and_figures_draws_a_fronts_sweep() {
    let built_in = skinswarm::sweep::shipped::fronts_sweep("sweep_fronts.toml").unwrap();
    let disk = FrontsSweep::load_with(&scenario_path("sweep_fronts.toml"), &[], &[]).unwrap();
    assert_eq!((built_in.sweep_hash, built_in.base_hash), (disk.sweep_hash, disk.base_hash));
    assert_eq!(disk.points.len(), 13 * 2 * 20, "13 angles x 2 analyses x 20 seeds");
    // The figure's entry over a directory holding a tiny fronts sweep as sweep_fronts.toml.
    let tmp = tempfile::tempdir().unwrap();
    let file = sweep_file(tmp.path(), "[0, 90]", "");
    std::fs::rename(&file, tmp.path().join("sweep_fronts.toml")).unwrap();
    let out = tmp.path().join("figs");
    std::fs::create_dir_all(&out).unwrap();
    let (mut sections, mut done) = (std::collections::BTreeMap::new(), Vec::new());
    assert!(skinswarm::sweep::fronts_figure(
        Some(tmp.path()),
        &[],
        &out,
        skinswarm::run::BackendChoice::Cpu,
        None,
        &mut sections,
        &mut done
    )
    .unwrap());
    assert_eq!(done, ["fig11_fronts_sweep.png"]);
    assert!(out.join("fig11_fronts_sweep.png").is_file() && out.join("sweep_fronts/sweep_summary.csv").is_file());
    assert!(sections[&11].contains("8 runs of 80 steps"), "{}", sections[&11]);
    // A directory without the sweep file: no figure, not an error.
    let empty = tempfile::tempdir().unwrap();
    let (mut sections, mut done) = (std::collections::BTreeMap::new(), Vec::new());
    assert!(skinswarm::sweep::fronts_figure(
        Some(empty.path()),
        &[],
        &out,
        skinswarm::run::BackendChoice::Cpu,
        None,
        &mut sections,
        &mut done
    )
    .unwrap());
    assert!(done.is_empty() && sections.is_empty());
}
