//! The external force (`Session::set_external_force`, the Python package's
//! `step(external_force=...)`): a zero force changes no bit on the CPU, a force
//! reaches the agent of its original id under renumbering, and the GPU's
//! `integrate_external` matches the CPU within `verify`'s tolerance.

use std::path::Path;

use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::gpu::GpuSim;
use skinswarm::state::{Agents, Leaders};
use skinswarm::verify::REL_TOL;
use skinswarm::Scenario;

mod common;

/// Simulation 3 with renumbering every step, so current index != original id.
fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("barrier.toml");
    Scenario::load(&path, &["grid.reorder_every=1".into(), "threat.v_max=0".into()]).unwrap_or_else(|e| panic!("{e}"))
}

/// Positions and velocities by original id.
fn by_id(a: &Agents) -> Vec<(Vec2, Vec2)> {
    let mut out = vec![(Vec2::ZERO, Vec2::ZERO); a.len()];
    for i in 0..a.len() {
        out[a.orig_id[i] as usize] = (a.pos[i], a.vel[i]);
    }
    out
}

#[test]
fn zero_force_changes_no_bit_on_the_cpu() {
    let sc = scenario();
    let (mut a, mut b) = (CpuSim::new(&sc), CpuSim::new(&sc));
    // Set on the CpuSim directly: the Session would treat an all-zero array as none.
    b.set_external_force(0, Some(vec![Vec2::ZERO; sc.n_defense() + sc.n_threat()]));
    for _ in 0..40 {
        a.step();
        b.step();
    }
    assert_eq!(a.agents, b.agents);
}

#[test]
fn force_reaches_its_original_id_under_renumbering() {
    let sc = scenario();
    let n = sc.n_defense() + sc.n_threat();
    let (mut a, mut b) = (CpuSim::new(&sc), CpuSim::new(&sc));
    for _ in 0..5 {
        a.step();
        b.step();
    }
    assert_ne!(a.agents.orig_id, (0..n as u32).collect::<Vec<_>>(), "renumbered");
    let k = sc.n_defense() + 7;
    let mut f = vec![Vec2::ZERO; n];
    f[k] = Vec2::new(30.0, -20.0);
    b.set_external_force(0, Some(f.clone()));
    a.step();
    b.step();
    let (sa, sb) = (by_id(&a.agents), by_id(&b.agents));
    for id in (0..n).filter(|&id| id != k) {
        assert_eq!(sa[id], sb[id], "agent {id}: only agent {k} is pushed, and forces use the start-of-step state");
    }
    let dv = sb[k].1 - sa[k].1;
    let expected = f[k] / sc.threat.mass * sc.dt;
    // (F_int + F_ext) / m dt vs F_int / m dt: a few f32 ulps of |v| < 100 (~1e-5).
    assert!((dv - expected).length() < 1e-4, "dv {dv}, expected {expected}");
}

#[test]
fn gpu_external_force_matches_the_cpu() {
    let Some(ctx) = common::context() else { return };
    let sc = scenario();
    let n = sc.n_defense() + sc.n_threat();
    let mut cpu = CpuSim::new(&sc);
    for _ in 0..5 {
        cpu.step();
    }
    let (agents, leaders): (Agents, Leaders) = (cpu.agents.clone(), cpu.leaders());
    let mut plain = CpuSim::from_state(&sc, agents.clone(), leaders);
    plain.step_index = cpu.step_index;
    plain.step();
    let mut gpu = GpuSim::from_state(&sc, agents, leaders, ctx).unwrap_or_else(|e| panic!("{e}"));
    gpu.step_index = cpu.step_index;
    // A different push on every threat, zero on the defense.
    let f: Vec<Vec2> = (0..n)
        .map(|i| if i < sc.n_defense() { Vec2::ZERO } else { Vec2::new((i % 7) as f32 - 3.0, (i % 5) as f32) * 40.0 })
        .collect();
    cpu.set_external_force(0, Some(f.clone()));
    gpu.set_external_force(Some(&f)).unwrap_or_else(|e| panic!("{e}"));
    cpu.step();
    gpu.step().unwrap_or_else(|e| panic!("{e}"));
    let (sc_, sg) = (by_id(&cpu.agents), by_id(gpu.read_agents().unwrap_or_else(|e| panic!("{e}"))));
    // verify's tolerance for the integrate pass: within REL_TOL of the buffer's scale.
    let scale = sc_.iter().map(|(p, _)| p.abs().max_element()).fold(0.0f32, f32::max) as f64;
    let worst = sc_.iter().zip(&sg).map(|((p, _), (q, _))| (*p - *q).abs().max_element() as f64).fold(0.0, f64::max);
    assert!(worst <= REL_TOL * scale, "max |pos diff| {worst} > {REL_TOL} x scale {scale}");
    // The comparison sees the force: a GPU step that ignored it would be off by far more.
    let sp = by_id(&plain.agents);
    let effect = sc_.iter().zip(&sp).map(|((p, _), (q, _))| (*p - *q).abs().max_element() as f64).fold(0.0, f64::max);
    assert!(effect > 100.0 * REL_TOL * scale, "the force moved agents by only {effect}");
}
