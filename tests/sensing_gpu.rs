//! `verify` with uncertain sensing on (issue 22): every pass of the GPU step
//! against its CPU twin from the CPU's state, step by step, on lavapipe in CI
//! (see tests/gpu.rs), with the falloff's draws and the noisy observations:
//! `detect`'s flags exactly (the same draws, keyed by original ids), its
//! estimates and the analysis within the suite's REL_TOL (the noise's `ln`
//! and `sqrt` may differ by an ulp, and the fused sum's order is the grid's
//! on both backends), in the plane (fused) and in space (own).

use glam::Vec3A;
use skinswarm::gpu::GpuSim;
use skinswarm::state::{initial_agents_in, Leaders};
use skinswarm::verify::{verify_passes, PassReport, REL_TOL};
use skinswarm::Scenario;

mod common;
use common::{context, scenario_path};

fn assert_all_ok(reports: &[PassReport], what: &str) {
    let bad: Vec<String> =
        reports.iter().filter(|r| !r.ok).map(|r| format!("{}.{}: {:?}", r.pass, r.buffer, r.diff)).collect();
    assert!(bad.is_empty(), "{what}: beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
    let traced = |buffer: &str| reports.iter().any(|r| r.pass == "detect" && r.buffer == buffer);
    assert!(traced("sensed") && traced("perceived_pos"), "{what}: detect's outputs compared");
}

#[test]
fn every_pass_agrees_with_noisy_fused_sensing_in_the_plane() {
    let Some(ctx) = context() else { return };
    // The threat starts within detection range of the outer ring (35 + 90),
    // so that all 40 steps detect, draw and fuse.
    let sets = ["steps=40", "output.snapshots=[]", "threat.waypoints=[[140.0, 0.0], [0.0, 0.0]]"].map(String::from);
    let sc = Scenario::load(&scenario_path("noisy_sensing.toml"), &sets).unwrap();
    let mut gpu =
        GpuSim::from_state(&sc, initial_agents_in(&sc), Leaders::initial(&sc), ctx).unwrap_or_else(|e| panic!("{e}"));
    let reports = verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    assert_all_ok(&reports, "noisy_sensing");
}

#[test]
fn every_pass_agrees_with_noisy_own_sensing_in_space() {
    let Some(ctx) = context() else { return };
    let sets = [
        "steps=25",
        "output.snapshots=[]",
        "defense.counts=[12, 52, 62]",
        "threat.count=60",
        "threat.waypoints=[[110.0, 0.0, 60.0], [0.0, 0.0, 0.0]]",
        "sensing.detection=\"falloff\"",
        "sensing.noise_sigma=10.0",
        "sensing.fusion=\"own\"",
    ]
    .map(String::from);
    let sc = Scenario::load(&scenario_path("barrier_3d.toml"), &sets).unwrap();
    let mut gpu = GpuSim::<Vec3A>::from_state(&sc, initial_agents_in(&sc), Leaders::initial_in(&sc), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    let reports = verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    assert_all_ok(&reports, "barrier_3d with sensing");
}

#[test]
fn each_member_of_a_gpu_sensing_ensemble_equals_its_run_alone() {
    let Some(ctx) = context() else { return };
    // The members of tests/sensing.rs (every [sensing] key differs between them).
    let load = |sets: &[&str]| {
        let base = ["steps=100", "output.snapshots=[]", "threat.waypoints=[[200.0, 0.0], [0.0, 0.0]]"];
        let sets: Vec<String> = base.iter().chain(sets).map(|s| s.to_string()).collect();
        Scenario::load(&scenario_path("noisy_sensing.toml"), &sets).unwrap_or_else(|e| panic!("{e}"))
    };
    let members = vec![
        load(&[]),
        load(&["seed=2", "sensing.fusion=\"own\"", "sensing.noise_sigma=20.0", "sensing.p_edge=0.5"]),
        load(&["seed=3", "sensing.detection=\"disc\"", "sensing.noise_sigma=5.0", "sensing.noise_near=1.0"]),
        load(&["sensing.detection=\"disc\"", "sensing.noise_sigma=0.0"]),
    ];
    let (together, alone) = common::gpu_together_and_alone(&members, ctx);
    for (m, (t, a)) in together.iter().zip(&alone).enumerate() {
        assert_eq!(t.len(), 100);
        // Bit for bit: each member's kernels read its own P (detection, noise, fusion).
        assert_eq!(t, a, "member {m} differs from its run alone on the GPU");
    }
    assert_ne!(together[0], together[1]);
    assert!(together.iter().all(|s| s.iter().any(|x| x.n_perceived > 0)));
}
