//! The paper's behaviours (MODEL.md section 7) as assertions on the metrics of
//! real runs of the shipped scenarios, on the CPU backend.

use std::path::Path;

use glam::Vec2;
use skinswarm::metrics::StepMetrics;
use skinswarm::params::NUM_CLASSES;
use skinswarm::run::{simulate_cpu, Summary};
use skinswarm::Scenario;

fn load(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"));
    Scenario::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// Per step: the metrics row, the mean azimuth of the barrier units and the
/// azimuth of the threat group's centre (both about q_d, radians; NaN when undefined).
struct Trace {
    rows: Vec<StepMetrics>,
    barrier_azimuth: Vec<f32>,
    threat_azimuth: Vec<f32>,
}

fn run(sc: &Scenario) -> (Trace, Summary) {
    let mut t = Trace { rows: Vec::new(), barrier_azimuth: Vec::new(), threat_azimuth: Vec::new() };
    let summary = simulate_cpu(sc, |m, a, leaders| {
        t.rows.push(*m);
        let q = leaders.q_d;
        let mean_dir = |ids: &mut dyn Iterator<Item = usize>| {
            let s: Vec2 = ids.map(|i| (a.pos[i] - q).normalize_or_zero()).sum();
            if s == Vec2::ZERO {
                f32::NAN
            } else {
                s.y.atan2(s.x)
            }
        };
        t.barrier_azimuth.push(mean_dir(&mut (0..a.n_defense).filter(|&i| a.barrier[i] != 0)));
        t.threat_azimuth.push(mean_dir(&mut (a.n_defense..a.len())));
        true
    });
    (t, summary)
}

fn mean(xs: impl Iterator<Item = f32>) -> f32 {
    let v: Vec<f32> = xs.collect();
    v.iter().sum::<f32>() / v.len() as f32
}

#[test]
fn layering_converges_to_three_rings() {
    let sc = load("layering");
    let (t, s) = run(&sc);
    let last = t.rows.last().unwrap();
    assert!(last.lqi > 0.9, "final LQI {}", last.lqi);
    assert!(s.ct.is_some_and(|c| c <= 100), "CT {:?}", s.ct);
    // LQI starts low (a random scatter in a disk of radius 45).
    assert!(t.rows[0].lqi < 0.6, "initial LQI {}", t.rows[0].lqi);
    for k in 0..NUM_CLASSES {
        let err = (s.mean_radius_by_class[k] - sc.skin.r_target[k]).abs();
        assert!(
            err <= sc.skin.w_skin / 2.0,
            "class {k}: mean radius {} vs target {}",
            s.mean_radius_by_class[k],
            sc.skin.r_target[k]
        );
    }
    // Radially symmetric rings.
    assert!(last.psi_radial > 0.8, "psi_radial {}", last.psi_radial);
    assert_eq!(last.n_barrier, 0);
}

#[test]
fn traditional_defense_suffers_core_intrusion() {
    let (t, _) = run(&load("traditional"));
    let last = t.rows.last().unwrap();
    assert!(last.caip > 0.0, "CAIP {}", last.caip);
    assert!(last.dsr < 1.0);
    assert!(t.rows.iter().any(|m| m.core_intrusion > 0));
    // No adaptive response in the baseline.
    assert!(t.rows.iter().all(|m| m.n_barrier == 0 && m.rho_perception == 0.0));
}

/// The adaptive defense's guarantees, common to simulations 3, 4 and 5.
fn check_adaptive_defense(t: &Trace) {
    for m in &t.rows {
        assert_eq!(m.dsr, 1.0, "step {}: DSR {}", m.step, m.dsr);
        assert_eq!(m.caip, 0.0, "step {}: CAIP {}", m.step, m.caip);
        assert_eq!(m.core_intrusion, 0);
    }
    assert_eq!(t.rows[0].rho_perception, 0.0);
    let max_rho = t.rows.iter().map(|m| m.rho_perception).fold(0.0, f32::max);
    assert!(max_rho > 0.9, "max rho_perception {max_rho}");
    let first = t.rows.iter().position(|m| m.n_barrier > 0).expect("barrier units are deployed");
    // Symmetry breaking: angular symmetry over the last 50 steps is clearly below
    // its value over the 20 steps before the barrier formed; radial symmetry stays high.
    let before_a = mean(t.rows[first - 20..first].iter().map(|m| m.psi_angular));
    let after_a = mean(t.rows[t.rows.len() - 50..].iter().map(|m| m.psi_angular));
    assert!(after_a < before_a - 0.1, "psi_angular before {before_a} after {after_a}");
    let before_r = mean(t.rows[first - 20..first].iter().map(|m| m.psi_radial));
    let after_r = mean(t.rows[t.rows.len() - 50..].iter().map(|m| m.psi_radial));
    assert!(after_r > 0.75 && after_r > before_r - 0.1, "psi_radial before {before_r} after {after_r}");
}

/// Angle between two azimuths, in degrees, in [0, 180].
fn angle_deg(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::TAU);
    d.min(std::f32::consts::TAU - d).to_degrees()
}

#[test]
fn adaptive_barrier_blocks_the_threat() {
    let (t, _) = run(&load("barrier"));
    check_adaptive_defense(&t);
    // The barrier faces the threat: mean barrier azimuth within 30 degrees of the threat's.
    for s in [150usize, 210, 300] {
        let d = angle_deg(t.barrier_azimuth[s - 1], t.threat_azimuth[s - 1]);
        assert!(d < 30.0, "step {s}: barrier {d} degrees off the threat direction");
    }
}

#[test]
fn barrier_reforms_when_the_threat_turns() {
    let (t, _) = run(&load("threat_turn"));
    check_adaptive_defense(&t);
    // The threat direction swings (its leader goes (295,0) -> (160,0) -> (45,75) -> (0,0));
    // the barrier follows it to within 30 degrees once the threat has closed in.
    let early = t.threat_azimuth[130];
    let late = t.threat_azimuth[t.rows.len() - 1];
    assert!(angle_deg(early, late) > 20.0, "threat direction hardly changed: {early} -> {late}");
    for s in [160usize, 210, 300] {
        let d = angle_deg(t.barrier_azimuth[s - 1], t.threat_azimuth[s - 1]);
        assert!(d < 30.0, "step {s}: barrier {d} degrees off the threat direction");
    }
}

#[test]
fn reordering_keeps_the_barrier_behaviour() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/barrier.toml");
    let sc = Scenario::load(&path, &["grid.reorder_every=10".into()]).unwrap();
    let (t, _) = run(&sc);
    check_adaptive_defense(&t);
}
