//! Ensembles: many independent simulations in one set of buffers. Each
//! member of an ensemble must give exactly (bit for bit) the metrics and the
//! final state of the same scenario run alone on the same backend; members
//! differ in seed, parameters (d_k, F_scale, as in the robustness sweep) and
//! agent counts. The GPU tests need an adapter (lavapipe in CI): without one
//! they fail when `CI` is set and otherwise say loudly that they skipped.

use std::path::Path;

use skinswarm::cpu::CpuSim;
use skinswarm::gpu::{GpuContext, GpuSim};
use skinswarm::metrics::StepMetrics;
use skinswarm::run::{simulate_members, BackendChoice, Engine};
use skinswarm::Scenario;

mod common;
use common::{context, series_of};

fn scenario(name: &str, sets: &[&str]) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name);
    let sets: Vec<String> = ["output.snapshots=[]"].iter().chain(sets).map(|s| s.to_string()).collect();
    Scenario::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
}

/// Members of the adaptive model: the barrier scenario (threat detection at
/// ~step 120, so 160 steps cover detection, propagation, the barrier and its
/// reactions), other seeds, shifted d_k and F_scale, a scaled member of
/// another size and one renumbered by cell every 7 steps; two members with
/// obstacles (issue 22) that differ in a gain and an obstacle's size, after
/// members without (their obstacle ranges and indexes lie at offsets).
pub fn adaptive_members() -> Vec<Scenario> {
    vec![
        scenario("barrier.toml", &["steps=160"]),
        scenario("barrier.toml", &["steps=160", "seed=2", "defense.safety_radius=[4.0, 5.0, 6.0]"]),
        scenario("layering.toml", &["steps=160", "seed=3", "skin.f_scale=10.8"]),
        scenario("scaling.toml", &["steps=160", "scale.agents=1500", "grid.reorder_every=7", "seed=4"]),
        scenario("threat_turn.toml", &["steps=160", "seed=5"]),
        scenario("obstacles.toml", &["steps=160"]),
        scenario("obstacles.toml", &["steps=160", "seed=6", "obstacle.c1=10.0", "obstacles[3].radius=15.0"]),
    ]
}

/// Every step's metrics of every member, and the members' final agents.
fn run_cpu(members: &[Scenario]) -> (Vec<Vec<StepMetrics>>, Vec<skinswarm::state::Agents>) {
    let mut engine = Engine::Cpu(Box::new(CpuSim::ensemble(members)));
    let series = series_of(members, &mut engine);
    let Engine::Cpu(sim) = engine else { unreachable!() };
    let finals = sim.members.iter().map(|m| sim.agents.member(&m.range)).collect();
    (series, finals)
}

/// Every step's metrics of every member on the GPU, and the final agents.
fn run_gpu(members: &[Scenario], ctx: GpuContext) -> (Vec<Vec<StepMetrics>>, Vec<skinswarm::state::Agents>) {
    let mut engine = Engine::Gpu(Box::new(GpuSim::ensemble(members, ctx).unwrap_or_else(|e| panic!("{e}"))));
    let series = series_of(members, &mut engine);
    let Engine::Gpu(mut sim) = engine else { unreachable!() };
    let ranges: Vec<_> = sim.members.iter().map(|m| m.range).collect();
    let all = sim.read_agents().unwrap_or_else(|e| panic!("{e}")).clone();
    (series, ranges.iter().map(|r| all.member(r)).collect())
}

#[test]
fn each_member_of_a_gpu_ensemble_equals_its_run_alone() {
    let Some(ctx) = context() else { return };
    // The GPU steps its members together, so they share the renumbering period;
    // 140 steps cover the barrier member's detection (~step 120) and barrier.
    let members: Vec<Scenario> = adaptive_members()
        .into_iter()
        .map(|mut sc| {
            sc.grid.reorder_every = 7;
            sc.steps = 140;
            sc
        })
        .collect();
    let (together, finals) = run_gpu(&members, ctx);
    for (m, sc) in members.iter().enumerate() {
        let ctx = GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
        let (alone, alone_final) = run_gpu(std::slice::from_ref(sc), ctx);
        assert_eq!(together[m], alone[0], "member {m} ({}) differs from its run alone on the GPU", sc.name);
        assert!(finals[m] == alone_final[0], "member {m}: final agents differ on the GPU");
    }
    assert_ne!(together[0], together[1]);
    assert!(together[0].iter().any(|s| s.n_barrier > 0), "the barrier member forms a barrier");
}

#[test]
fn gpu_ensembles_refuse_members_that_cannot_step_together() {
    let Some(ctx) = context() else { return };
    let members = vec![scenario("barrier.toml", &[]), scenario("traditional.toml", &[])];
    let err = GpuSim::ensemble(&members, ctx).err().expect("a mixed ensemble is refused");
    assert!(err.to_string().contains("model"), "{err}");
}

#[test]
fn each_member_of_a_cpu_ensemble_equals_its_run_alone() {
    let members = adaptive_members();
    let (together, finals) = run_cpu(&members);
    for (m, sc) in members.iter().enumerate() {
        let (alone, alone_final) = run_cpu(std::slice::from_ref(sc));
        assert_eq!(together[m].len(), 160);
        // Bit for bit: StepMetrics compares every f32 exactly.
        assert_eq!(together[m], alone[0], "member {m} ({}) differs from its run alone", sc.name);
        assert!(finals[m] == alone_final[0], "member {m}: final agents differ");
    }
    // The members are really different runs (a copy of one member's results would pass the above).
    assert_ne!(together[0], together[1]);
    assert!(together[0].iter().any(|s| s.n_barrier > 0), "the barrier member forms a barrier");
}

#[test]
fn traditional_members_equal_their_runs_alone() {
    let members =
        vec![scenario("traditional.toml", &["steps=80"]), scenario("traditional.toml", &["steps=80", "seed=9"])];
    let (together, _) = run_cpu(&members);
    for (m, sc) in members.iter().enumerate() {
        let (alone, _) = run_cpu(std::slice::from_ref(sc));
        assert_eq!(together[m], alone[0], "member {m}");
    }
}

#[test]
fn members_with_different_step_counts_are_refused() {
    let members = vec![scenario("barrier.toml", &["steps=10"]), scenario("barrier.toml", &["steps=20"])];
    let mut engine = Engine::Cpu(Box::new(CpuSim::ensemble(&members)));
    let err = simulate_members(&members, &mut engine, |_, _| true).expect_err("refused");
    assert!(err.to_string().contains("steps"), "{err}");
}

#[test]
fn the_sweep_as_a_gpu_ensemble_agrees_with_the_cpu() {
    let Some(_ctx) = context() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/sweep_robustness.toml");
    let sw = skinswarm::sweep::Sweep::load(&path).unwrap_or_else(|e| panic!("{e}"));
    // Every fifth point: all shifts and factors, one seed each.
    let points = skinswarm::sweep::shard_points(&sw.points, 0, 5);
    let (cpu, _) = skinswarm::sweep::run_points_on(&sw.base, &points, BackendChoice::Cpu).unwrap();
    let (gpu, used) = skinswarm::sweep::run_points_on(&sw.base, &points, BackendChoice::Gpu).unwrap();
    assert_eq!(used, "gpu");
    for (c, g) in cpu.iter().zip(&gpu) {
        assert_eq!(c.point, g.point);
        // The backends' trajectories differ by f32 rounding (~1e-4 after 50 steps, see
        // tests/gpu.rs), so an agent on a band edge may fall on the other side: LQI may
        // differ by one defense agent's share and CT by a step.
        let one = 1.0 / sw.base.n_defense() as f32 + 1e-6;
        assert!((c.lqi - g.lqi).abs() <= one, "{:?}: lqi {} vs {}", c.point, c.lqi, g.lqi);
        match (c.ct, g.ct) {
            (Some(a), Some(b)) => assert!(a.abs_diff(b) <= 1, "{:?}: ct {a} vs {b}", c.point),
            (a, b) => assert_eq!(a, b, "{:?}: convergence differs", c.point),
        }
    }
}
