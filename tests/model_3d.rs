//! The model in three dimensions, end to end on the CPU backend: the shipped
//! 3-D scenarios layer into shells, keep the core clean, find two fronts on
//! the sphere; a 3-D run is byte-identical whatever the thread count, resumes
//! exactly from its checkpoint, and an ensemble's members equal their runs alone.
//! (The GPU's 3-D step against the CPU's, pass by pass: tests/gpu_3d.rs.)

use std::path::Path;

use skinswarm::metrics::StepMetrics;
use skinswarm::run::{simulate_members, simulate_with, BackendChoice, Engine, State};
use skinswarm::Scenario;

mod common;
use common::{bin, run_files as files, scenario_path as scenario, stderr};

fn load(name: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::load(&scenario(name), &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Every step's metrics of `sc` on the CPU, and the final agents' distances
/// to `q_d` (the origin in the shipped scenarios) by class.
fn run_cpu(sc: &Scenario) -> (Vec<StepMetrics>, Vec<Vec<f32>>) {
    let (mut engine, _) = Engine::new(sc, BackendChoice::Cpu).unwrap();
    let mut rows = Vec::new();
    simulate_with(sc, &mut engine, |m, _| {
        rows.push(*m);
        true
    })
    .unwrap();
    let Ok(State::Space(a, l)) = engine.state() else { panic!("a 3-D engine") };
    let mut radii = vec![Vec::new(); 3];
    for i in 0..a.n_defense {
        radii[a.class[i] as usize].push((a.pos[i] - l.q_d).length());
    }
    (rows, radii)
}

fn median(v: &mut [f32]) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// Simulation 1 in 3-D: three shells at the paper's radii. Measured at step
/// 150 (seed 1): the middle and outer classes sit at 25.2 and 34.9 with
/// standard deviations 1.35 and 0.93; the inner shell holds 46 agents of
/// safety radius 11 and settles at 15.2 (the planar inner ring: 13.9), pushed
/// out by its own crowding and held in by the middle shell, and the few inner
/// agents that started outside the middle shell stay outside it (a closed
/// shell has no gaps to pass; 5 of 46 here). So: medians within one standard
/// deviation of the target for the middle and outer shells, the inner
/// median within w_skin / 2 + 1 of 12 (the skin force's band plus the measured
/// crowding margin), and LQI (within w_skin of the target) above 0.99.
#[test]
fn layering_3d_forms_three_shells_at_their_target_radii() {
    let sc = load("layering_3d.toml", &[]);
    let (rows, mut radii) = run_cpu(&sc);
    let last = rows.last().unwrap();
    assert!(last.lqi > 0.99, "LQI {}", last.lqi);
    let target = sc.skin.r_target;
    let inner = median(&mut radii[0]);
    assert!((inner - target[0]).abs() <= sc.skin.w_skin / 2.0 + 1.0, "inner shell at {inner}");
    for (k, sigma) in [(1, 1.35f32), (2, 0.93)] {
        let m = median(&mut radii[k]);
        assert!((m - target[k]).abs() <= sigma, "class {k} at {m}, target {}", target[k]);
    }
    // Thin shells: the middle quartiles of the outer class within one layer width.
    let outer = &radii[2];
    let (q1, q3) = (outer[outer.len() / 4], outer[3 * outer.len() / 4]);
    assert!(q3 - q1 < sc.skin.w_skin / 2.0, "outer shell from {q1} to {q3}");
}

/// The barrier in 3-D keeps the core clean for several seeds: no threat agent
/// inside the core radius at any step (DSR 1, CAIP 0), a cap of barrier units
/// forms, and the cap faces the incoming threat.
#[test]
fn barrier_3d_keeps_the_core_clean_for_several_seeds() {
    for seed in [1, 2, 3] {
        let sc = load("barrier_3d.toml", &[&format!("seed={seed}")]);
        let (rows, _) = run_cpu(&sc);
        let last = rows.last().unwrap();
        assert_eq!((last.dsr, last.caip), (1.0, 0.0), "seed {seed}");
        assert!(rows.iter().all(|r| r.core_intrusion == 0), "seed {seed}: an intrusion");
        let most = rows.iter().map(|r| r.n_barrier).max().unwrap();
        assert!(most > 100, "seed {seed}: a cap of {most} units");
        assert_eq!(last.rho_perception, 1.0, "seed {seed}: the alert reached every defender");
    }
}

/// The cap's units lie toward the threat: the mean cosine between a barrier
/// unit's direction and the threat's approach (its first waypoint's
/// direction) is well above that of the whole outer shell (0 for a uniform shell).
#[test]
fn the_3d_cap_faces_the_threat() {
    let sc = load("barrier_3d.toml", &["steps=210"]);
    let (mut engine, _) = Engine::new(&sc, BackendChoice::Cpu).unwrap();
    simulate_with(&sc, &mut engine, |_, _| true).unwrap();
    let Ok(State::Space(a, l)) = engine.state() else { panic!("a 3-D engine") };
    let w = sc.threat.waypoints[0].to::<glam::Vec3A>();
    let toward = w.normalize();
    let cos: Vec<f32> =
        (0..a.n_defense).filter(|&i| a.barrier[i] != 0).map(|i| (a.pos[i] - l.q_d).normalize().dot(toward)).collect();
    assert!(cos.len() > 100, "{} barrier units", cos.len());
    let mean = cos.iter().sum::<f32>() / cos.len() as f32;
    // Measured 0.88 at step 210 (seed 1); a cap of half-angle 60 degrees has mean cosine 0.75.
    assert!(mean > 0.75, "mean cosine {mean}");
}

/// Two fronts at elevations +40 and -20 degrees are found as two clusters on
/// the sphere by the clustered analysis, each front's direction within 20
/// degrees of its swarm's approach (the bins are 10 degrees wide, and a
/// front's direction is its perceived threats' centroid, which moves as the
/// swarm deforms).
#[test]
fn two_fronts_3d_are_two_clusters_on_the_sphere() {
    let sc = load("two_fronts_3d.toml", &["steps=170", "output.snapshots=[]"]);
    let mut session = skinswarm::Session::new(&sc, BackendChoice::Cpu).unwrap();
    let approach: Vec<glam::Vec3A> =
        sc.threats.iter().map(|t| t.waypoints[0].to::<glam::Vec3A>().normalize()).collect();
    let mut both = 0;
    while session.step_index() < sc.steps {
        session.step().unwrap();
        let skinswarm::run::Analyses::Space(an) = session.analyses() else { panic!("a 3-D session") };
        let an = &an[0];
        if an.n_fronts == 2 {
            both += 1;
            for w in &approach {
                let best = an.fronts[..2].iter().map(|f| f.d_threat.dot(*w)).fold(-1.0f32, f32::max);
                assert!(best > 20f32.to_radians().cos(), "step {}: no front toward {w}", session.step_index());
            }
        }
    }
    assert!(both >= 10, "two fronts in only {both} steps");
}

/// A 3-D ensemble's members step exactly as each run alone (one set of
/// arrays, members apart), with different seeds and sizes.
#[test]
fn a_3d_ensemble_equals_its_members_run_alone() {
    let members: Vec<Scenario> = [(1, "[10, 200, 300]"), (2, "[12, 150, 250]")]
        .iter()
        .map(|(seed, counts)| {
            load(
                "barrier_3d.toml",
                &[
                    &format!("seed={seed}"),
                    &format!("defense.counts={counts}"),
                    "threat.count=200",
                    "steps=60",
                    "output.snapshots=[]",
                ],
            )
        })
        .collect();
    let series = |ms: &[Scenario], backend: BackendChoice| {
        let (mut engine, _) = Engine::ensemble(ms, backend).unwrap();
        assert_eq!(engine.dim(), 3);
        let mut out = vec![Vec::new(); ms.len()];
        simulate_members(ms, &mut engine, |m, _| {
            out.iter_mut().zip(m).for_each(|(o, x)| o.push(*x));
            true
        })
        .unwrap();
        out
    };
    let together = series(&members, BackendChoice::Cpu);
    for (m, sc) in members.iter().enumerate() {
        assert!(
            together[m] == series(std::slice::from_ref(sc), BackendChoice::Cpu)[0],
            "member {m} differs from its run alone"
        );
    }
    // On the GPU too (lavapipe in CI), where an adapter exists: each member's
    // rows equal its run alone on the GPU, bit for bit (the same dispatches
    // over the member's own slice of the buffers).
    if common::context().is_some() {
        let together = series(&members, BackendChoice::Gpu);
        for (m, sc) in members.iter().enumerate() {
            let alone = series(std::slice::from_ref(sc), BackendChoice::Gpu);
            assert!(together[m] == alone[0], "GPU member {m} differs from its run alone");
        }
    }
    // The members of one ensemble share their dimension.
    let planar = Scenario::load(&scenario("barrier.toml"), &[]).unwrap();
    let err = Engine::ensemble(&[members[0].clone(), planar], BackendChoice::Cpu).err().unwrap().to_string();
    assert!(err.contains("dim = 2") && err.contains("one space"), "{err}");
}

fn cli_run(args: &[&str], out: &Path) -> std::process::Output {
    bin().args(["run", "-q", "--backend", "cpu"]).args(args).arg("--out").arg(out).output().unwrap()
}

/// A 3-D run's files are byte-identical at 1 and 2 threads; its snapshots
/// have the `z` and `vz` columns; stopped and resumed from its checkpoint it
/// writes the files of the straight run.
#[test]
fn a_3d_run_is_reproducible_and_resumes_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario("barrier_3d.toml");
    let sc = sc.to_str().unwrap();
    let common = ["--steps", "160", "--snapshots", "0,100,160", "--set", "threat.count=300", sc];
    let one = tmp.path().join("one");
    let o = cli_run(&[&["--threads", "1"], &common[..]].concat(), &one);
    assert!(o.status.success(), "{}", stderr(&o));
    let two = tmp.path().join("two");
    let o = cli_run(&[&["--threads", "2"], &common[..]].concat(), &two);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(files(&one) == files(&two), "1 and 2 threads differ");
    let snap = std::fs::read_to_string(one.join("snapshots/step_000100.csv")).unwrap();
    assert!(snap.starts_with("id,group,class,x,y,z,vx,vy,vz,alerted,barrier\n"), "{}", &snap[..60]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("run.json")).unwrap()).unwrap();
    assert_eq!(manifest["scenario"]["dim"], 3);
    assert_eq!(manifest["scenario"]["threat"]["waypoints"][0].as_array().unwrap().len(), 3);
    // Stopped at step 117 (in the approach, alerts spreading), then resumed.
    let parts = tmp.path().join("parts");
    let stop =
        ["--steps", "117", "--snapshots", "0,100", "--checkpoint-every", "1000", "--set", "threat.count=300", sc];
    let o = cli_run(&stop, &parts);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bin()
        .args(["run", "-q", "--backend", "cpu", "--steps", "160", "--snapshots", "0,100,160"])
        .args(["--set", "threat.count=300", "--resume"])
        .arg(&parts)
        .arg(sc)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(files(&one) == files(&parts), "the resumed 3-D run differs from the straight run");
}
