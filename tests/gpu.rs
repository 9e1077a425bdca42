//! CPU-vs-GPU equivalence on a wgpu adapter (Mesa lavapipe in CI): every pass
//! from identical inputs, short trajectories, whole-scenario metrics, run-to-run
//! determinism, the Rust/WGSL struct layouts, and the typed errors.
//!
//! Without an adapter these tests fail when `CI` is set (CI installs lavapipe)
//! and otherwise say loudly that they skipped.

use std::path::Path;

use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::metrics::SEGMENTS_PER_MEMBER;
use skinswarm::gpu::{GpuContext, GpuSim};
use skinswarm::metrics::{MetricSums, StepMetrics};
use skinswarm::params::{NUM_CLASSES, THREAT_CLASS};
use skinswarm::rng::mix32;
use skinswarm::run::{simulate, Engine};
use skinswarm::state::{Agents, Leaders};
use skinswarm::trace::Trace;
use skinswarm::verify::{compare, verify_passes, PassReport, REL_TOL};
use skinswarm::{Error, Scenario};

mod common;
use common::context;

fn scenario(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

fn assert_all_ok(reports: &[PassReport], what: &str) {
    let bad: Vec<String> = reports
        .iter()
        .filter(|r| !r.ok)
        .map(|r| format!("{}.{}: {:?} (scale {})", r.pass, r.buffer, r.diff, r.scale))
        .collect();
    assert!(bad.is_empty(), "{what}: beyond tolerance (REL_TOL {REL_TOL}): {bad:?}");
}

/// One traced step from `agents` on both backends, compared pass by pass.
fn one_step(sc: &Scenario, agents: Agents, ctx: GpuContext, what: &str) -> Vec<PassReport> {
    let leaders = Leaders::initial(sc);
    let mut cpu = CpuSim::from_state(sc, agents.clone(), leaders);
    let mut gpu = GpuSim::from_state(sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let (mut tc, mut tg) = (Trace::new(), Trace::new());
    cpu.step_traced(Some(&mut tc));
    gpu.step_traced(Some(&mut tg)).unwrap_or_else(|e| panic!("{e}"));
    let mut reports = Vec::new();
    compare(
        &tc,
        &tg,
        (sc.dt / sc.defense.mass[0].min(sc.threat_groups().iter().map(|t| t.mass).fold(f32::INFINITY, f32::min)))
            as f64,
        &mut reports,
    );
    assert_all_ok(&reports, what);
    reports
}

/// Agents with the scenario's counts at the given positions and velocities.
fn agents_at(sc: &Scenario, pos: Vec<Vec2>, vel: Vec<Vec2>, alert: Vec<u32>) -> Agents {
    let mut class = Vec::new();
    for k in 0..NUM_CLASSES {
        class.extend(std::iter::repeat_n(k as u32, sc.defense.counts[k] as usize));
    }
    class.extend(std::iter::repeat_n(THREAT_CLASS, sc.n_threat()));
    let n = class.len();
    assert_eq!(pos.len(), n);
    Agents { pos, vel, class, alert, ..Agents::filled(n, sc.n_defense()) }
}

/// Deterministic pseudo-random number in [0, 1).
fn u(i: usize, salt: u32) -> f32 {
    (mix32(i as u32 ^ mix32(salt)) >> 8) as f32 / 16_777_216.0
}

/// The defense on its target rings and a threat front at the outer ring's
/// perception range, some defenders alerted: every pass, barrier included.
fn rings_and_threat_front(sc: &Scenario) -> Agents {
    let mut pos = Vec::new();
    for k in 0..NUM_CLASSES {
        let n = sc.defense.counts[k] as usize;
        for m in 0..n {
            let a = std::f32::consts::TAU * (m as f32 + 0.3 * u(m, k as u32)) / n as f32;
            pos.push(sc.skin.r_target[k] * Vec2::new(a.cos(), a.sin()));
        }
    }
    for j in 0..sc.n_threat() {
        let row = (j % 14) as f32;
        let col = (j / 14) as f32;
        pos.push(Vec2::new(42.0 + 6.0 * col, -39.0 + 6.0 * row) + Vec2::new(u(j, 7), u(j, 8)));
    }
    let n = pos.len();
    let vel = (0..n).map(|i| Vec2::new(u(i, 3) - 0.5, u(i, 4) - 0.5) * 4.0).collect();
    let alert = (0..n).map(|i| (i < sc.n_defense() && u(i, 5) < 0.5) as u32).collect();
    agents_at(sc, pos, vel, alert)
}

#[test]
fn every_pass_agrees_on_rings_and_a_threat_front() {
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    let reports = one_step(&sc, rings_and_threat_front(&sc), ctx, "rings + threat front");
    // The configuration really exercises the response: barrier units and targets exist.
    let r = reports.iter().find(|r| r.pass == "select_barrier").expect("barrier traced");
    assert!(r.diff.len > 0);
}

#[test]
fn every_pass_agrees_on_random_agents() {
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    let n = sc.n_defense() + sc.n_threat();
    let pos = (0..n).map(|i| Vec2::new(u(i, 11) * 160.0 - 60.0, u(i, 12) * 160.0 - 80.0)).collect();
    let vel = (0..n).map(|i| Vec2::new(u(i, 13) - 0.5, u(i, 14) - 0.5) * 10.0).collect();
    let alert = (0..n).map(|i| (i < sc.n_defense() && u(i, 15) < 0.3) as u32).collect();
    one_step(&sc, agents_at(&sc, pos, vel, alert), ctx, "random agents");
}

#[test]
fn every_pass_agrees_on_cell_borders_and_coincident_agents() {
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    let cell = sc.cell_size();
    let n = sc.n_defense() + sc.n_threat();
    // Positions on exact multiples of the cell edge (corners and edges), in
    // clusters of three coincident agents, defense and threats mixed.
    let pos = (0..n)
        .map(|i| {
            let c = (i / 3) as i32;
            Vec2::new(((c % 9) - 4) as f32 * cell, ((c / 9) - 4) as f32 * cell * 0.5)
        })
        .collect();
    let vel = (0..n).map(|i| Vec2::new(u(i, 21) - 0.5, u(i, 22) - 0.5)).collect();
    let alert = (0..n).map(|i| (i < sc.n_defense() && i % 2 == 0) as u32).collect();
    one_step(&sc, agents_at(&sc, pos, vel, alert), ctx, "cell borders + coincident");
}

#[test]
fn every_pass_agrees_on_the_traditional_model() {
    let Some(ctx) = context() else { return };
    let sc = scenario("traditional");
    one_step(&sc, rings_and_threat_front(&sc), ctx, "traditional");
}

#[test]
fn every_pass_agrees_through_the_barrier_scenario() {
    // 300 steps, each from the CPU's state at that step: covers layering, the
    // alert wave and the barrier with every pass.
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    let mut gpu = GpuSim::from_state(&sc, skinswarm::state::initial_agents(&sc), Leaders::initial(&sc), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    let reports = verify_passes(&sc, sc.steps, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    assert_all_ok(&reports, "barrier.toml step by step");
}

/// Largest position and velocity difference between the two backends after
/// `steps` free-running steps of `sc` from its initial state.
fn trajectory_gap(sc: &Scenario, steps: u32, ctx: GpuContext) -> (f32, f32) {
    let mut cpu = CpuSim::new(sc);
    let mut gpu = GpuSim::from_state(sc, skinswarm::state::initial_agents(sc), Leaders::initial(sc), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..steps {
        cpu.step();
        gpu.step().unwrap_or_else(|e| panic!("{e}"));
    }
    let g = gpu.read_agents().unwrap_or_else(|e| panic!("{e}"));
    let dp = cpu.agents.pos.iter().zip(&g.pos).map(|(a, b)| (*a - *b).abs().max_element()).fold(0.0, f32::max);
    let dv = cpu.agents.vel.iter().zip(&g.vel).map(|(a, b)| (*a - *b).abs().max_element()).fold(0.0, f32::max);
    (dp, dv)
}

#[test]
fn trajectories_agree_after_1_and_50_steps() {
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    // One step: positions are ~50 and velocities ~10 at most, and one pass differs by
    // a few ulp of its terms (verify.rs): 1e-4 is ~100x the f32 resolution at 50.
    let (dp, dv) = trajectory_gap(&sc, 1, ctx);
    assert!(dp < 1e-4 && dv < 1e-4, "after 1 step: |dp| {dp}, |dv| {dv}");
    // Fifty steps of the layering phase: the damping (xi F_scale dt ~ 0.2-0.96 per
    // step) contracts differences, so rounding does not grow exponentially; a gap
    // of 1e-2 in position is still 1/400 of the smallest safety radius (4) and well
    // above the ~1e-4 seen on lavapipe, which leaves room for other adapters.
    let Some(ctx) = context() else { return };
    let (dp, dv) = trajectory_gap(&sc, 50, ctx);
    eprintln!("trajectory gap after 50 steps: position {dp:e}, velocity {dv:e}");
    assert!(dp < 1e-2 && dv < 1e-2, "after 50 steps: |dp| {dp}, |dv| {dv}");
}

fn metrics_of(sc: &Scenario, mut engine: Engine) -> (Vec<StepMetrics>, f32) {
    let mut rows = Vec::new();
    let s = simulate(sc, &mut engine, |m, _, _| {
        rows.push(*m);
        true
    })
    .unwrap_or_else(|e| panic!("{e}"));
    (rows, s.max_rho_perception)
}

#[test]
fn scenario_metrics_agree_between_backends() {
    if context().is_none() {
        return;
    }
    for name in ["barrier", "threat_turn"] {
        let sc = scenario(name);
        let (cpu, cpu_rho) = metrics_of(&sc, Engine::Cpu(Box::new(CpuSim::new(&sc))));
        let gpu_sim = GpuSim::from_state(
            &sc,
            skinswarm::state::initial_agents(&sc),
            Leaders::initial(&sc),
            GpuContext::new().unwrap(),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let (gpu, gpu_rho) = metrics_of(&sc, Engine::Gpu(Box::new(gpu_sim)));
        let (c, g) = (cpu.last().unwrap(), gpu.last().unwrap());
        // The paper's guarantees hold on both, exactly.
        assert_eq!((c.dsr, c.caip), (1.0, 0.0), "{name} cpu");
        assert_eq!((g.dsr, g.caip), (1.0, 0.0), "{name} gpu");
        // The trajectories are chaotic in detail (rounding differences grow once the
        // swarms touch), so aggregate metrics are compared with margins stated per
        // metric: max rho_perception within 0.02 (2.5 of 126 agents), final LQI within
        // 0.05, the barrier count within 15 % step by step on average, the onset of the
        // barrier within 3 steps.
        assert!((cpu_rho - gpu_rho).abs() <= 0.02, "{name}: max rho {cpu_rho} vs {gpu_rho}");
        assert!((c.lqi - g.lqi).abs() <= 0.05, "{name}: lqi {} vs {}", c.lqi, g.lqi);
        let onset = |r: &[StepMetrics]| r.iter().position(|m| m.n_barrier > 0).unwrap() as i64;
        assert!((onset(&cpu) - onset(&gpu)).abs() <= 3, "{name}: barrier onset");
        let (sc_sum, sg_sum): (u32, u32) =
            cpu.iter().zip(&gpu).fold((0, 0), |(a, b), (x, y)| (a + x.n_barrier, b + y.n_barrier));
        let rel = (sc_sum as f64 - sg_sum as f64).abs() / sc_sum as f64;
        assert!(rel <= 0.15, "{name}: barrier unit-steps {sc_sum} vs {sg_sum}");
    }
}

#[test]
fn gpu_backend_is_deterministic_run_to_run() {
    let Some(ctx) = context() else { return };
    let mut sc = scenario("barrier");
    sc.steps = 160; // through the alert wave and the barrier's formation
    let run = |ctx: GpuContext| {
        let mut g = GpuSim::from_state(&sc, skinswarm::state::initial_agents(&sc), Leaders::initial(&sc), ctx).unwrap();
        for _ in 0..sc.steps {
            g.step().unwrap();
        }
        g.read_agents().unwrap().clone()
    };
    let a = run(ctx);
    let b = run(GpuContext::new().unwrap());
    assert!(a.pos == b.pos && a.vel == b.vel && a.alert == b.alert && a.barrier == b.barrier, "two GPU runs differ");
}

#[test]
fn oversized_buffers_are_refused_before_allocation() {
    let Some(ctx) = context() else { return };
    let limit = ctx.summary.max_storage_buffer_binding_size.min(ctx.summary.max_buffer_size);
    let n = (limit / 24 + 1000) as usize;
    match ctx.storage("entries", 24 * n as u64, n, 24) {
        Err(Error::TooLarge { n_fit, limit: l, .. }) => {
            assert_eq!(l, limit);
            assert_eq!(n_fit as u64, limit / 24);
        }
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(_) => panic!("a buffer above the limit was allocated"),
    }
}

#[test]
fn shader_errors_are_typed_with_the_source_line() {
    let Some(ctx) = context() else { return };
    match ctx.module("broken", "fn broken( {", false, skinswarm::gpu::context::Members::One) {
        Err(Error::ShaderValidation { pass, message, .. }) => {
            assert_eq!(pass, "broken");
            assert!(message.contains("wgsl:"), "{message}");
        }
        Err(e) => panic!("expected ShaderValidation, got {e}"),
        Ok(_) => panic!("invalid WGSL compiled"),
    }
}

#[test]
fn metric_sums_on_the_gpu_match_the_cpu() {
    let Some(ctx) = context() else { return };
    let sc = scenario("threat_turn");
    let mut cpu = CpuSim::new(&sc);
    let mut gpu = GpuSim::from_state(&sc, cpu.agents.clone(), cpu.leaders(), ctx).unwrap_or_else(|e| panic!("{e}"));
    for target in [0u32, 40, 150, 220] {
        while cpu.step_index < target {
            cpu.step();
        }
        gpu.set_state(&cpu.agents, cpu.leaders(), cpu.step_index).unwrap();
        let c = cpu.metric_sums()[0];
        let g = gpu.metric_sums().unwrap_or_else(|e| panic!("{e}"))[0];
        // Counts from the same inputs and the same f32 distance formula: exact.
        assert_eq!(
            (c.in_band, c.in_strict, c.core, c.n_barrier),
            (g.in_band, g.in_strict, g.core, g.n_barrier),
            "step {target}"
        );
        // DRUR counts agents by angle to a centre computed from a sum; a defender
        // within an ulp of the sector's edge may flip: allow one.
        assert!(c.drur_count.abs_diff(g.drur_count) <= 1, "step {target}: drur {} vs {}", c.drur_count, g.drur_count);
        // Sums: f64 sequential on the CPU, f32 tree on the GPU, of at most ~250
        // terms: 1e-5 relative (~100 ulp of f32).
        let close = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-9);
        for k in 0..3 {
            assert!(close(c.sum_r[k], g.sum_r[k], 1e-5), "step {target} sum_r[{k}]: {} vs {}", c.sum_r[k], g.sum_r[k]);
            assert!(close(c.sum_r2[k], g.sum_r2[k], 1e-5), "step {target} sum_r2[{k}]");
            // Gap deviations (gap - 2 pi / n)^2 cancel: the gaps are ~0.1 rad and
            // an f32 azimuth near pi carries 2.4e-7 of rounding, so each squared
            // deviation is good to ~1e-4 relative; 1e-3 over the sum.
            assert!(
                close(c.gap_dev2[k], g.gap_dev2[k], 1e-3),
                "step {target} gap_dev2[{k}]: {} vs {}",
                c.gap_dev2[k],
                g.gap_dev2[k]
            );
        }
        for d in 0..2 {
            assert!(close(c.threat_sum_pos[d], g.threat_sum_pos[d], 1e-5), "step {target} threat pos");
            assert!(
                (c.threat_sum_vel[d] - g.threat_sum_vel[d]).abs() <= 1e-5 * 20.0 * 126.0,
                "step {target} threat vel"
            );
        }
    }
}

/// The counts and sums of the gap metric agree between `c` (CPU) and `g` (GPU).
fn assert_sorted_metrics_agree(c: &MetricSums, g: &MetricSums, what: &str) {
    // Counts from the same inputs and the same f32 distance formula: exact.
    assert_eq!((c.in_band, c.in_strict, c.core, c.n_barrier), (g.in_band, g.in_strict, g.core, g.n_barrier), "{what}");
    let close = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-9);
    for k in 0..NUM_CLASSES {
        // f64 sequential against an f32 tree of depth <= 3 over <= 1e4 terms: the
        // tree's error is ~log2(n) ulp (~1e-6 relative); 1e-5 leaves a margin.
        assert!(close(c.sum_r[k], g.sum_r[k], 1e-5), "{what} sum_r[{k}]: {} vs {}", c.sum_r[k], g.sum_r[k]);
        // The gaps of the sorted azimuths: equal order (ties give a gap of 0 on
        // both), azimuths apart by the atan2 ulps of the two backends; each squared
        // deviation is good to ~1e-3 relative at gaps of ~2e-3 rad, the errors of
        // different gaps do not add up coherently: 1e-3 over the sum.
        assert!(
            close(c.gap_dev2[k], g.gap_dev2[k], 1e-3),
            "{what} gap_dev2[{k}]: {} vs {}",
            c.gap_dev2[k],
            g.gap_dev2[k]
        );
    }
}

#[test]
fn gap_metrics_agree_over_many_sort_tiles_with_ties() {
    // ~9 000 defense agents: the radix sort's histogram and scatter run over
    // five tiles of 2 048 keys, so the scan across tiles and the stable
    // scatter between them matter.
    let Some(ctx) = context() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/scaling.toml");
    let sc = Scenario::load(&path, &["scale.agents=18000".into()]).unwrap_or_else(|e| panic!("{e}"));
    let mut cpu = CpuSim::new(&sc);
    let n_def = cpu.agents.n_defense;
    assert!(n_def > 4 * skinswarm::gpu::sort::TILE, "{n_def} defense agents");
    // Ties: every 7th defender on the one before it (equal azimuths, zero gaps).
    for i in (7..n_def).step_by(7) {
        cpu.agents.pos[i] = cpu.agents.pos[i - 1];
    }
    let mut gpu = GpuSim::from_state(&sc, cpu.agents.clone(), cpu.leaders(), ctx).unwrap_or_else(|e| panic!("{e}"));
    let c = cpu.metric_sums()[0];
    let g = gpu.metric_sums().unwrap_or_else(|e| panic!("{e}"))[0];
    assert_sorted_metrics_agree(&c, &g, "scaling at 18000");
}

#[test]
fn gap_metrics_of_an_ensemble_of_65_members_agree_with_each_member() {
    // 65 members: sort segments (4 member + class) up to 259 need two 8-bit
    // segment passes after the four key passes.
    let Some(ctx) = context() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/scaling.toml");
    let members: Vec<Scenario> = (0..65)
        .map(|m| {
            let sets = ["scale.agents=40".to_string(), format!("seed={}", m + 1)];
            Scenario::load(&path, &sets).unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    assert_eq!(skinswarm::gpu::sort::pass_count(SEGMENTS_PER_MEMBER * members.len()), 6);
    let mut gpu = GpuSim::ensemble(&members, ctx).unwrap_or_else(|e| panic!("{e}"));
    let g = gpu.metric_sums().unwrap_or_else(|e| panic!("{e}")).to_vec();
    for (m, sc) in members.iter().enumerate() {
        let c = CpuSim::new(sc).metric_sums()[0];
        assert_sorted_metrics_agree(&c, &g[m], &format!("member {m}"));
    }
}

#[test]
fn every_pass_agrees_with_reordering() {
    // Renumbering every 3 steps: the GPU gathers its buffers in grid order like the CPU.
    let Some(ctx) = context() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/barrier.toml");
    let sc = Scenario::load(&path, &["grid.reorder_every=3".into()]).unwrap();
    let mut gpu = GpuSim::from_state(&sc, skinswarm::state::initial_agents(&sc), Leaders::initial(&sc), ctx)
        .unwrap_or_else(|e| panic!("{e}"));
    let reports = verify_passes(&sc, 10, &mut gpu).unwrap_or_else(|e| panic!("{e}"));
    assert_all_ok(&reports, "reorder_every = 3");
    // And the renumbering itself: after 10 free steps both backends hold the same permutation.
    let mut cpu = CpuSim::new(&sc);
    let mut g = GpuSim::from_state(
        &sc,
        skinswarm::state::initial_agents(&sc),
        Leaders::initial(&sc),
        GpuContext::new().unwrap(),
    )
    .unwrap();
    for _ in 0..4 {
        cpu.step();
        g.step().unwrap();
    }
    let ga = g.read_agents().unwrap();
    assert_eq!(cpu.agents.orig_id, ga.orig_id);
    assert_eq!(cpu.agents.class, ga.class);
}

#[test]
fn metric_sums_match_with_a_multi_block_sort() {
    // 1260 defenders: one tile of the radix sort, scattered in five chunks of
    // 256 keys, whose ranks a wrong offset between chunks would betray in the
    // gap sums; tolerances as in the single-block test above.
    let Some(ctx) = context() else { return };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/scaling.toml");
    let sc = Scenario::load(&path, &["scale.agents=2520".into()]).unwrap();
    assert!(sc.n_defense() > 1024);
    let mut cpu = CpuSim::new(&sc);
    for _ in 0..30 {
        cpu.step();
    }
    let mut gpu = GpuSim::from_state(&sc, cpu.agents.clone(), cpu.leaders(), ctx).unwrap_or_else(|e| panic!("{e}"));
    gpu.set_state(&cpu.agents, cpu.leaders(), cpu.step_index).unwrap();
    let (c, g) = (cpu.metric_sums()[0], gpu.metric_sums().unwrap()[0]);
    assert_eq!((c.in_band, c.in_strict, c.core), (g.in_band, g.in_strict, g.core));
    for k in 0..3 {
        let rel = (c.gap_dev2[k] - g.gap_dev2[k]).abs() / c.gap_dev2[k].abs().max(1e-12);
        assert!(rel <= 1e-3, "class {k}: gap_dev2 {} vs {}", c.gap_dev2[k], g.gap_dev2[k]);
    }
}

#[test]
fn a_scenario_too_large_for_the_adapter_is_refused_with_the_number_that_fits() {
    let Some(ctx) = context() else { return };
    let limit = ctx.summary.max_storage_buffer_binding_size.min(ctx.summary.max_buffer_size);
    if limit > 256 << 20 {
        eprintln!("(adapter limit {limit} B: the scenario needed to exceed it is too large for a test)");
        return;
    }
    // The grid entries (24 B per agent) are the largest buffer: N = limit / 24 fits, one more does not.
    let fit = (limit / 24) as usize;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/scaling.toml");
    let sc = Scenario::load(&path, &[format!("scale.agents={}", fit + 200)]).unwrap();
    let n = sc.n_defense() + sc.n_threat();
    assert!(n > fit);
    match GpuSim::from_state(&sc, skinswarm::state::initial_agents(&sc), Leaders::initial(&sc), ctx) {
        Err(Error::TooLarge { what, n_fit, .. }) => {
            assert_eq!(what, "entries");
            assert_eq!(n_fit, fit);
        }
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(_) => panic!("a simulation above the adapter's limit was created"),
    }
}

/// The barrier selection on the GPU (radix rounds in one workgroup per member,
/// no host round trip) picks exactly the CPU's units when every candidate has
/// the same alignment key: the ties are broken by id, so the select runs
/// through the low 32 bits of the value (at least 5 of its 8 rounds).
#[test]
fn barrier_selection_breaks_ties_by_id_on_the_gpu() {
    let Some(ctx) = context() else { return };
    let sc = scenario("barrier");
    let mut agents = rings_and_threat_front(&sc);
    let outer = sc.defense.counts[0] as usize + sc.defense.counts[1] as usize..sc.n_defense();
    for i in outer.clone() {
        // One point on the outer ring, facing the threat front: equal keys.
        agents.pos[i] = Vec2::new(sc.skin.r_target[2], 0.0);
        agents.alert[i] = 1;
    }
    let leaders = Leaders::initial(&sc);
    let mut cpu = CpuSim::from_state(&sc, agents.clone(), leaders);
    let mut gpu = GpuSim::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    let (mut tc, mut tg) = (Trace::new(), Trace::new());
    let n_barrier = cpu.step_traced(Some(&mut tc))[0].n_barrier as usize;
    gpu.step_traced(Some(&mut tg)).unwrap_or_else(|e| panic!("{e}"));
    let bits = |t: &Trace| match &t.iter().find(|e| e.pass == "select_barrier").expect("traced").data {
        skinswarm::trace::TraceData::U32(v) => v.clone(),
        other => panic!("barrier bits are integers, got {other:?}"),
    };
    let (bc, bg) = (bits(&tc), bits(&tg));
    // A real selection among ties: some but not all candidates.
    assert!(n_barrier > 0 && n_barrier < outer.len(), "n_barrier {n_barrier} of {} candidates", outer.len());
    assert_eq!(bc.iter().sum::<u32>() as usize, n_barrier, "the CPU selects n_barrier units");
    assert_eq!(bc, bg, "the GPU selects the same units");
    // Ties go to the lower id: the selected are the first n_barrier candidates.
    let chosen: Vec<usize> = outer.clone().filter(|&i| bg[i] == 1).collect();
    assert_eq!(chosen, (outer.start..outer.start + n_barrier).collect::<Vec<_>>());
}
