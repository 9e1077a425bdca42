//! Uncertain sensing and fused reports (`[sensing]`, issue 22) on the CPU:
//! the falloff's detection draws (the rate, and the same draw seen by both
//! branches of `detect`), the noisy observations and their fusion (the
//! estimate `detect` writes against the documented formula, and its variance
//! against the derived one, fused and own), and the table at its "off" values
//! giving the run without it, byte for byte.

use glam::Vec2;
use skinswarm::cpu::detect::{detect_probability, gauss, noise_scale};
use skinswarm::cpu::CpuSim;
use skinswarm::rng::{draw01, ordered_key, seed_hash, Purpose};
use skinswarm::run::Engine;
use skinswarm::state::{initial_agents, Leaders};
use skinswarm::trace::{Trace, TraceData};
use skinswarm::Scenario;

mod common;
use common::{bin, run_files, scenario_path, series_of, stderr};

/// The outer class's detection radius (`response.rho_threat[2]`, the default).
const RHO: f32 = 90.0;

/// barrier.toml with `sets`.
fn scenario(sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scenario::load(&scenario_path("barrier.toml"), &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// One traced step of `sc` from the agents placed at `pos` (defense first,
/// every defender of the outer class): `detect`'s `sensed` and `perceived_pos`.
fn detect_step(sc: &Scenario, pos: &[Vec2]) -> (Vec<u32>, Vec<Vec2>) {
    let mut agents = initial_agents(sc);
    assert_eq!(agents.pos.len(), pos.len());
    agents.pos.copy_from_slice(pos);
    agents.vel.iter_mut().for_each(|v| *v = Vec2::ZERO);
    let mut cpu = CpuSim::from_state(sc, agents, Leaders::initial(sc));
    let mut t = Trace::new();
    cpu.step_traced(Some(&mut t));
    let find = |name: &str| t.iter().find(|e| e.pass == "detect" && e.buffer == name).map(|e| e.data.clone());
    let Some(TraceData::U32(sensed)) = find("sensed") else { panic!("detect traces sensed") };
    let Some(TraceData::Vec2(est)) = find("perceived_pos") else { panic!("detect traces perceived_pos") };
    (sensed, est)
}

#[test]
fn falloff_draws_are_the_pairs_and_both_branches_see_the_same() {
    // 1024 isolated pairs (a 32 x 32 lattice of spacing 250 > 2 rho_max):
    // defender k at a lattice point, threat k at 0.75 rho east of it. Each
    // pair's one draw decides both the defender's alert and the threat's
    // perceived flag. p(0.75 rho) = 0.25 + 0.75 * (1 + cos(pi / 2)) / 2 = 0.625.
    let n = 1024usize;
    let sc = scenario(&[
        "defense.counts=[0, 0, 1024]",
        "threat.count=1024",
        "sensing.detection=\"falloff\"",
        "sensing.falloff_start=0.5",
        "sensing.p_edge=0.25",
    ]);
    let d = 0.75 * RHO;
    let base: Vec<Vec2> = (0..n).map(|k| Vec2::new((k % 32) as f32 * 250.0, (k / 32) as f32 * 250.0)).collect();
    let pos: Vec<Vec2> = base.iter().copied().chain(base.iter().map(|&b| b + Vec2::new(d, 0.0))).collect();
    let (sensed, _) = detect_step(&sc, &pos);
    let (h, p) = (seed_hash(sc.seed), detect_probability(d, RHO, 0.5, 0.25));
    assert!((p - 0.625).abs() < 1e-6, "p(0.75 rho) = {p}");
    for k in 0..n {
        // Original ids: defender k, threat n + k (no renumbering at step 0).
        let drawn = draw01(h, ordered_key(k as u32, (n + k) as u32), 0, Purpose::Detect) < p;
        assert_eq!(sensed[k], drawn as u32, "defender {k}: its alert is the pair's draw");
        assert_eq!(sensed[n + k], sensed[k], "pair {k}: the threat's flag is the same draw");
    }
    // The rate: binomial(1024, 0.625) has standard deviation 0.0151; 0.076 is five.
    let rate = sensed[..n].iter().sum::<u32>() as f32 / n as f32;
    assert!((rate - 0.625).abs() < 0.076, "detection rate {rate}");
    // Inside falloff_start * rho detection is certain, at the edge p_edge.
    assert_eq!(detect_probability(0.5 * RHO, RHO, 0.5, 0.25), 1.0);
    assert!((detect_probability(RHO, RHO, 0.5, 0.25) - 0.25).abs() < 1e-6);
}

/// The four defenders of the noise tests, at distinct distances from the
/// threats at the origin (all within 0.5 rho: detection certain).
const SENSORS: [Vec2; 4] = [Vec2::new(30.0, 0.0), Vec2::new(0.0, 40.0), Vec2::new(-20.0, 0.0), Vec2::new(0.0, -44.0)];

/// The per-component variance of `est` about the origin.
fn variance(est: &[Vec2]) -> f32 {
    est.iter().map(|e| e.length_squared()).sum::<f32>() / (2 * est.len()) as f32
}

fn noisy(fusion: &str) -> (Scenario, Vec<Vec2>) {
    let sc = scenario(&[
        "defense.counts=[0, 0, 4]",
        "threat.count=2000",
        "sensing.noise_sigma=8.0",
        "sensing.noise_near=0.25",
        &format!("sensing.fusion=\"{fusion}\""),
    ]);
    let pos: Vec<Vec2> = SENSORS.iter().copied().chain(std::iter::repeat_n(Vec2::ZERO, 2000)).collect();
    (sc, pos)
}

#[test]
fn fused_estimates_are_the_inverse_variance_mean_with_the_derived_variance() {
    let (sc, pos) = noisy("fused");
    let (sensed, est) = detect_step(&sc, &pos);
    let h = seed_hash(sc.seed);
    let s: Vec<f32> = SENSORS.iter().map(|q| noise_scale(q.length(), RHO, 0.25)).collect();
    for j in 4..pos.len() {
        assert_eq!(sensed[j], 1);
        // sum_i w_i sigma_i g_ij / sum_i w_i, w_i = 1 / s_i^2, sigma_i = 8 s_i.
        let (mut acc, mut wsum) = (Vec2::ZERO, 0.0);
        for (i, &si) in s.iter().enumerate() {
            let w = 1.0 / (si * si);
            acc += gauss::<Vec2>(h, ordered_key(i as u32, j as u32), 0) * (8.0 * si) * w;
            wsum += w;
        }
        // The same four terms, maybe summed in another order: a few ulp of
        // values of order 10 (ulp 1e-6); 1e-4 is far above, far below the noise.
        assert!((est[j] - acc / wsum).length() < 1e-4, "threat {j}: {} vs {}", est[j], acc / wsum);
    }
    // Var = sigma_0^2 / sum_i 1 / s_i^2 per component. 4000 samples: the
    // variance estimate's relative standard deviation is sqrt(2 / 4000) = 2.2 %;
    // 12 % is over five.
    let want = 64.0 / s.iter().map(|si| 1.0 / (si * si)).sum::<f32>();
    let got = variance(&est[4..]);
    assert!((got / want - 1.0).abs() < 0.12, "fused variance {got}, derived {want}");
}

#[test]
fn own_estimates_are_the_nearest_sensors_observation() {
    let (sc, pos) = noisy("own");
    let (_, est) = detect_step(&sc, &pos);
    let h = seed_hash(sc.seed);
    // The nearest sensor is number 2, at distance 20.
    let s = noise_scale(20.0, RHO, 0.25);
    for (j, e) in est.iter().enumerate().skip(4) {
        let own = Vec2::ZERO + gauss::<Vec2>(h, ordered_key(2, j as u32), 0) * (8.0 * s);
        assert_eq!(*e, own, "threat {j}: the nearest sensor's observation, bit for bit");
    }
    // Var = (sigma_0 s_nearest)^2, 2.2 % standard deviation as above.
    let want = (8.0 * s) * (8.0 * s);
    let got = variance(&est[4..]);
    assert!((got / want - 1.0).abs() < 0.12, "own variance {got}, derived {want}");
    // What the fusion buys here: the fused variance is below the nearest
    // sensor's alone (sum_i 1/s_i^2 > 1/s_min^2).
    let fused = variance(&detect_step(&noisy("fused").0, &pos).1[4..]);
    assert!(fused < 0.8 * got, "fused {fused} vs own {got}");
}

#[test]
fn the_table_at_its_off_values_is_the_run_without_it() {
    // Every key but the switches moved: off (disc, no noise) draws nothing.
    let base = ["steps=160", "output.snapshots=[]"];
    let off = [
        "sensing.detection=\"disc\"",
        "sensing.noise_sigma=0.0",
        "sensing.falloff_start=0.3",
        "sensing.p_edge=0.9",
        "sensing.noise_near=0.5",
        "sensing.fusion=\"own\"",
    ];
    let plain = scenario(&base);
    let with: Vec<&str> = base.iter().chain(&off).copied().collect();
    let written = scenario(&with);
    assert_ne!(plain.sensing, written.sensing);
    let a = series_of(std::slice::from_ref(&plain), &mut Engine::Cpu(Box::new(CpuSim::new(&plain))));
    let b = series_of(std::slice::from_ref(&written), &mut Engine::Cpu(Box::new(CpuSim::new(&written))));
    assert!(a[0].iter().any(|m| m.n_perceived > 0), "160 steps reach the detection");
    assert_eq!(a, b, "the metrics of every step, bit for bit");
    // A scenario at the defaults is written without the table (its bytes and identity unchanged).
    let text = toml::to_string(&plain).unwrap();
    assert!(!text.contains("sensing"), "{text}");
}

#[test]
fn noise_moves_the_analysis_and_not_the_detection() {
    // The noisy scenario against the same without noise: the same detections
    // (noise draws never decide a flag), a different perceived centroid.
    let sc = Scenario::load(&scenario_path("noisy_sensing.toml"), &["steps=140".into(), "output.snapshots=[]".into()])
        .unwrap();
    let mut exact = sc.clone();
    exact.sensing.noise_sigma = 0.0;
    let a = series_of(std::slice::from_ref(&sc), &mut Engine::Cpu(Box::new(CpuSim::new(&sc))));
    let b = series_of(std::slice::from_ref(&exact), &mut Engine::Cpu(Box::new(CpuSim::new(&exact))));
    let first = |s: &[skinswarm::metrics::StepMetrics]| s.iter().position(|m| m.n_perceived > 0);
    assert!(first(&a[0]).is_some());
    assert_eq!(first(&a[0]), first(&b[0]), "the first detection does not depend on the noise");
    assert_ne!(a[0], b[0], "the analysis reads the noisy estimates");
}

/// Ensemble members that differ in every `[sensing]` key (and one without the
/// table), the threat starting nearer (detection by ~step 50) for 100 steps.
fn sensing_members() -> Vec<Scenario> {
    let load = |sets: &[&str]| {
        let base = ["steps=100", "output.snapshots=[]", "threat.waypoints=[[200.0, 0.0], [0.0, 0.0]]"];
        let sets: Vec<String> = base.iter().chain(sets).map(|s| s.to_string()).collect();
        Scenario::load(&scenario_path("noisy_sensing.toml"), &sets).unwrap_or_else(|e| panic!("{e}"))
    };
    vec![
        load(&[]),
        load(&["seed=2", "sensing.fusion=\"own\"", "sensing.noise_sigma=20.0", "sensing.p_edge=0.5"]),
        load(&["seed=3", "sensing.detection=\"disc\"", "sensing.noise_sigma=5.0", "sensing.noise_near=1.0"]),
        load(&["sensing.noise_sigma=0.0", "sensing.falloff_start=0.8"]),
        load(&["sensing.detection=\"disc\"", "sensing.noise_sigma=0.0"]),
    ]
}

#[test]
fn each_member_of_a_sensing_ensemble_equals_its_run_alone() {
    let members = sensing_members();
    let (together, alone) = common::cpu_together_and_alone(&members);
    for (m, (t, a)) in together.iter().zip(&alone).enumerate() {
        assert_eq!(t.len(), 100);
        assert_eq!(t, a, "member {m} differs from its run alone");
    }
    // The members are different runs, and they detect.
    for m in 1..members.len() {
        assert_ne!(together[0], together[m], "member {m} equals member 0");
    }
    assert!(together.iter().all(|s| s.iter().any(|x| x.n_perceived > 0)));
}

#[test]
fn a_noisy_run_resumes_exactly() {
    // Stopped mid-detection (step 130) and resumed: the draws are keyed by the
    // step and the original ids, and the estimates are rewritten every step
    // before the analysis reads them (no sensing state to checkpoint).
    let tmp = tempfile::tempdir().unwrap();
    let sc = scenario_path("noisy_sensing.toml");
    let run = |args: &[&str], out: &std::path::Path, flag: &str| {
        let o = bin().args(["run", "-q", "--backend", "cpu"]).args(args).arg(flag).arg(out).arg(&sc).output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (straight, parts) = (tmp.path().join("straight"), tmp.path().join("parts"));
    run(&["--steps", "180", "--snapshots=0,150,180"], &straight, "--out");
    run(&["--steps", "130", "--snapshots=0", "--checkpoint-every", "1000"], &parts, "--out");
    run(&["--steps", "180", "--snapshots=0,150,180", "--threads", "1"], &parts, "--resume");
    assert!(run_files(&straight) == run_files(&parts), "resumed from step 130 differs from the straight run");
}
