//! Scaling and sweeps: scaled scenarios keep their density; the sharded and
//! merged sweep equals the unsharded one byte for byte; sweep runs executed
//! together equal each run executed alone.

use std::path::Path;

use skinswarm::cpu::build_grid::{build_grid, Grid};
use skinswarm::run::BackendChoice;
use skinswarm::state::initial_agents;
use skinswarm::sweep::{merge, run_points, run_sweep_to_dir, Sweep};
use skinswarm::Scenario;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Mean nearest-neighbour distance among the defense agents of the initial state.
fn mean_nn(sc: &Scenario) -> f64 {
    let a = initial_agents(sc);
    let pos = &a.pos[..a.n_defense];
    let mut grid = Grid::new(pos.len(), 10.0);
    build_grid(&mut grid, pos, pos.len());
    let mut sum = 0.0;
    for (i, &p) in pos.iter().enumerate() {
        let mut best = f32::INFINITY;
        grid.visit(p, 30.0, 0, |j, q| {
            if j != i {
                best = best.min((q - p).length());
            }
        });
        sum += best as f64;
    }
    sum / pos.len() as f64
}

#[test]
fn scaled_scenarios_keep_their_density() {
    let path = root().join("scenarios/scaling.toml");
    let at = |n: u64| Scenario::load(&path, &[format!("scale.agents={n}")]).unwrap();
    let small = at(252);
    assert_eq!(small.n_defense() + small.n_threat(), 252);
    let nn: Vec<(u64, f64)> = [252u64, 2520, 25200].iter().map(|&n| (n, mean_nn(&at(n)))).collect();
    // Uniform placement at constant density: the mean nearest-neighbour distance
    // is 0.5 / sqrt(density) plus an edge effect that shrinks like 1/sqrt(N)
    // (agents near the rim have fewer neighbours); measured 3.46, 3.60, 3.56.
    // A band of +-10 % around the largest N's value holds them; a density off by
    // a factor 2 would move it by 30 %.
    let reference = nn[2].1;
    for (n, d) in &nn {
        assert!((d / reference - 1.0).abs() < 0.10, "N = {n}: mean NN distance {d} vs {reference}");
    }
    // Class proportions are kept and radii scale by sqrt(N / N0).
    let big = at(25200);
    assert_eq!(big.defense.counts, [1200, 5200, 6200]);
    assert_eq!(big.threat.count, 12600);
    assert!((big.skin.r_target[2] - 350.0).abs() < 1e-3);
    // Scaling to the current size changes nothing (idempotent).
    let mut same = small.clone();
    same.scale_to(252);
    assert_eq!(same, small);
}

#[test]
fn sharded_and_merged_sweep_equals_the_unsharded_one() {
    let file = root().join("scenarios/sweep_robustness.toml");
    let sw = Sweep::load(&file).unwrap();
    assert_eq!(sw.points.len(), 125, "5 shifts x 5 factors x 5 seeds");
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    std::fs::create_dir_all(&whole).unwrap();
    run_sweep_to_dir(&sw, &file, &whole, None, BackendChoice::Cpu, None).unwrap();
    let parts = tmp.path().join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    for i in 0..4 {
        run_sweep_to_dir(&sw, &file, &parts, Some((i, 4)), BackendChoice::Cpu, None).unwrap();
    }
    assert_eq!(merge(&parts, false).unwrap().0, 125);
    for f in ["sweep.csv", "sweep_summary.csv", "fig3_robustness.png"] {
        assert_eq!(std::fs::read(whole.join(f)).unwrap(), std::fs::read(parts.join(f)).unwrap(), "{f} differs");
    }
    let header = std::fs::read_to_string(whole.join("sweep_summary.csv")).unwrap();
    assert!(header.starts_with("delta_d,f_scale_factor,runs,lqi_mean,lqi_std,ct_mean,ct_std"));
    // The merged sweep.json has the unsharded one's fields and origin, and names its parts.
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("sweep.json")).unwrap()).unwrap()
    };
    let (a, b) = (json(&whole), json(&parts));
    let keys = |v: &serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(&a), keys(&b));
    for k in ["status", "sweep_hash", "base_scenario_hash", "sweep", "base_scenario", "points", "runs_here", "shard"] {
        assert_eq!(a[k], b[k], "sweep.json `{k}`");
    }
    assert_eq!(a["status"], "completed");
    assert_eq!(a["parts"], serde_json::json!([]));
    let names: Vec<String> = (0..4).map(|i| format!("sweep.part-{i}-of-4.csv")).collect();
    assert_eq!(b["parts"], serde_json::json!(names));
}

#[test]
fn runs_together_equal_runs_alone() {
    let sw = Sweep::load(&root().join("scenarios/sweep_robustness.toml")).unwrap();
    let pts = &sw.points[..12];
    let together = run_points(&sw.base, pts);
    for (p, t) in pts.iter().zip(&together) {
        let alone = run_points(&sw.base, std::slice::from_ref(p));
        assert_eq!(alone[0], *t);
    }
}
