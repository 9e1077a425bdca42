//! Threat analysis and barrier selection on hand-built configurations
//! (MODEL.md 3.2, 3.3). Expected numbers are worked out in the comments.
#![allow(clippy::excessive_precision, reason = "hand-computed constants keep the digits they were worked out to")]

use approx::assert_relative_eq;
use glam::Vec2;
use proptest::prelude::*;
use skinswarm::analysis::{analyse_threats, centroid};
use skinswarm::cpu::reduce_threats::{reduce_spread, reduce_threats, SpreadSums, ThreatSums};
use skinswarm::cpu::select_barrier::{alignment, order_key, select_toward};
use skinswarm::params::{ResponseParams, OUTER, THREAT_CLASS};

/// Single-precision results of formulas evaluated in f64: 1e-6 relative.
const REL: f32 = 1e-6;

/// Runs both reductions over the threats `pts` (all perceived) and the analysis.
fn analyse_points(
    pts: &[Vec2],
    n_alerted: u32,
    n_alerted_outer: u32,
    n_def: usize,
    r: &ResponseParams,
) -> skinswarm::analysis::ThreatAnalysis {
    let mut pos = vec![Vec2::ZERO; n_def];
    pos.extend_from_slice(pts);
    let mut class = vec![OUTER as u32; n_def];
    class.extend(std::iter::repeat_n(THREAT_CLASS, pts.len()));
    let mut alert = vec![0u32; pos.len()];
    for a in alert.iter_mut().take(n_alerted as usize) {
        *a = 1;
    }
    let sensed: Vec<u32> = (0..pos.len()).map(|i| (i >= n_def) as u32).collect();
    let mut scratch = Vec::new();
    let mut sums = reduce_threats(&pos, &class, &alert, &sensed, n_def, &mut scratch);
    sums.n_alerted_outer = n_alerted_outer;
    let p_c = centroid(&sums).unwrap_or(Vec2::ZERO);
    let spread = reduce_spread(&pos, &sensed, n_def, p_c, &mut scratch);
    analyse_threats(&sums, &spread, n_def, Vec2::ZERO, r)
}

#[test]
fn kappa_of_a_ring_of_threats() {
    // Four threats at unit distance around (100, 0): p_c = (100, 0), mu_d = 1,
    // sigma_d = 0, kappa = 1 * min(1, 4 / 50) = 0.08.
    let pts = [Vec2::new(101.0, 0.0), Vec2::new(99.0, 0.0), Vec2::new(100.0, 1.0), Vec2::new(100.0, -1.0)];
    let r = ResponseParams::default();
    let an = analyse_points(&pts, 10, 5, 10, &r);
    assert_eq!(an.n_p, 4);
    assert_eq!(an.p_c, Vec2::new(100.0, 0.0));
    assert_relative_eq!(an.mu_d, 1.0, max_relative = REL);
    assert_eq!(an.sigma_d, 0.0);
    assert_relative_eq!(an.kappa, 0.08, max_relative = REL);
    // I_threat = min(1, 4/100) (0.3 + 0.7 * 0.08) = 0.04 * 0.356 = 0.01424
    assert_relative_eq!(an.i_threat, 0.014_24, max_relative = REL);
    assert_relative_eq!(an.sigma_repel, 1.0 + 1.5 * 0.014_24, max_relative = REL);
    assert_relative_eq!(an.beta_barrier, 0.2 + 0.6 * 0.014_24, max_relative = REL);
    assert_relative_eq!(an.sigma_strength, 1.0 + 0.4 * 0.014_24, max_relative = REL);
    assert_eq!(an.d_threat, Vec2::X);
}

#[test]
fn kappa_of_a_line_of_threats() {
    // (0,0), (2,0), (4,0) shifted to x = 50: p_c = (52, 0), distances 2, 0, 2:
    // mu = 4/3, sigma^2 = 8/3 - 16/9 = 8/9, sigma/mu = sqrt(8/9) * 3/4 = 0.70710678,
    // kappa = 1 / 1.70710678 * 3/50 = 0.035147186.
    let pts = [Vec2::new(50.0, 0.0), Vec2::new(52.0, 0.0), Vec2::new(54.0, 0.0)];
    let an = analyse_points(&pts, 1, 1, 4, &ResponseParams::default());
    assert_relative_eq!(an.mu_d, 4.0 / 3.0, max_relative = REL);
    assert_relative_eq!(an.sigma_d, (8.0f32 / 9.0).sqrt(), max_relative = 1e-5);
    assert_relative_eq!(an.kappa, 0.035_147_186, max_relative = 1e-5);
}

#[test]
fn i_threat_saturates_above_n_i() {
    // 150 perceived threats all at distance 3 from their centre: sigma = 0 and
    // N_p >= N_sat, so kappa = 1; N_p >= N_I, so I_threat = 1 * (0.3 + 0.7) = 1.
    let sums = ThreatSums {
        n_perceived: 150,
        sum_pos: Vec2::new(150.0 * 80.0, 0.0),
        n_alerted: 126,
        n_alerted_outer: 62,
        ..Default::default()
    };
    let spread = SpreadSums { sum_dist: 150.0 * 3.0, sum_dist2: 150.0 * 9.0 };
    let r = ResponseParams::default();
    let an = analyse_threats(&sums, &spread, 126, Vec2::ZERO, &r);
    assert_relative_eq!(an.kappa, 1.0, max_relative = REL);
    assert_relative_eq!(an.i_threat, 1.0, max_relative = REL);
    // sigma_repel = 1 + 1.5 = 2.5, beta = 0.2 + 0.6 = 0.8, sigma_strength = 1.4.
    assert_relative_eq!(an.sigma_repel, 2.5, max_relative = REL);
    assert_relative_eq!(an.beta_barrier, 0.8, max_relative = REL);
    assert_relative_eq!(an.sigma_strength, 1.4, max_relative = REL);
    // ceil(0.8 * 62) = ceil(49.6) = 50 barrier units.
    assert!(an.barrier_active);
    assert_eq!(an.n_barrier, 50);
    // No threats perceived: kappa = I = 0, no barrier, no direction.
    let none = analyse_threats(&ThreatSums::default(), &SpreadSums::default(), 126, Vec2::ZERO, &r);
    assert_eq!((none.kappa, none.i_threat, none.n_barrier, none.barrier_active), (0.0, 0.0, 0, false));
    assert_eq!(none.d_threat, Vec2::ZERO);
    assert_relative_eq!(none.sigma_repel, 1.0);
}

#[test]
fn barrier_count_is_a_ceiling_and_needs_rho_above_theta() {
    let mut r = ResponseParams::default();
    let sums = |n_alerted: u32| ThreatSums {
        n_perceived: 1,
        sum_pos: Vec2::new(100.0, 0.0),
        n_alerted,
        n_alerted_outer: 10,
        ..Default::default()
    };
    let spread = SpreadSums::default();
    // N_p = 1: kappa = 0.02, I = 0.01 * (0.3 + 0.014) = 0.00314, beta = 0.201884,
    // ceil(2.01884) = 3.
    let an = analyse_threats(&sums(126), &spread, 126, Vec2::ZERO, &r);
    assert_relative_eq!(an.beta_barrier, 0.201_884, max_relative = REL);
    assert_eq!(an.n_barrier, 3);
    // With I_threat weights zero, beta = 0.2 exactly and ceil(0.2 * 10) = 2 (not 3:
    // the f32 0.2 is 0.2000000030, which must not round the count up).
    r.w_base = 0.0;
    r.w_kappa = 0.0;
    let an = analyse_threats(&sums(126), &spread, 126, Vec2::ZERO, &r);
    assert_eq!(an.n_barrier, 2);
    // rho_perception must exceed theta_barrier = 0.2 strictly: 25/125 = 0.2 is not enough.
    let an = analyse_threats(&sums(25), &spread, 125, Vec2::ZERO, &r);
    assert!(!an.barrier_active);
    assert_eq!(an.n_barrier, 0);
    let an = analyse_threats(&sums(26), &spread, 125, Vec2::ZERO, &r);
    assert!(an.barrier_active);
}

#[test]
fn selection_takes_the_best_aligned_alerted_outer_agents_ties_to_lower_id() {
    // Threat direction +x. Outer agents on a circle of radius 35 at angles (deg):
    // id 0: 90, 1: 10, 2: 10 (tie with 1), 3: -5, 4: 0 but not alerted,
    // 5: 0 but middle class, 6: 180, 7: 30.
    let at = |deg: f32| 35.0 * Vec2::new(deg.to_radians().cos(), deg.to_radians().sin());
    let pos = vec![at(90.0), at(10.0), at(10.0), at(-5.0), at(0.0), at(0.0), at(180.0), at(30.0)];
    let mut class = vec![OUTER as u32; 8];
    class[5] = 1;
    let mut alert = vec![1u32; 8];
    alert[4] = 0;
    let mut barrier = vec![7u32; 8];
    let mut keys = vec![0u32; 8];
    let cand = 6; // ids 0, 1, 2, 3, 6, 7
    let mut select = |n: u32| {
        select_toward(&mut barrier, &mut keys, &pos, &class, &alert, Vec2::ZERO, Vec2::X, n, cand);
        barrier.clone()
    };
    // Best three: id 3 (cos 5 deg), then ids 1 and 2 (cos 10 deg, tied).
    assert_eq!(select(3), vec![0, 1, 1, 1, 0, 0, 0, 0]);
    // Best two: id 3, then the tie 1/2 goes to the lower id, 1.
    assert_eq!(select(2), vec![0, 1, 0, 1, 0, 0, 0, 0]);
    assert_eq!(select(1), vec![0, 0, 0, 1, 0, 0, 0, 0]);
    assert_eq!(select(0), vec![0; 8]);
    // More requested than candidates: every alerted outer agent, nobody else.
    assert_eq!(select(50), vec![1, 1, 1, 1, 0, 0, 1, 1]);
}

/// The oracle: sort the candidates by (alignment key descending, id ascending).
fn oracle(pos: &[Vec2], class: &[u32], alert: &[u32], d: Vec2, n: usize) -> Vec<u32> {
    let mut c: Vec<(u32, u32)> = (0..pos.len())
        .filter(|&i| class[i] == OUTER as u32 && alert[i] != 0)
        .map(|i| (order_key(alignment(pos[i], Vec2::ZERO, d)), i as u32))
        .collect();
    c.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut out = vec![0u32; pos.len()];
    for &(_, i) in c.iter().take(n) {
        out[i as usize] = 1;
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// The radix select equals a full sort, including many exact ties (agents
    /// on a few shared points) and every n from 0 to all candidates.
    #[test]
    fn radix_select_equals_sorting(
        pts in prop::collection::vec((0u8..12, any::<bool>(), 0u8..3), 1..120),
        angle in 0.0f32..std::f32::consts::TAU,
        n_frac in 0.0f64..1.2,
    ) {
        let pos: Vec<Vec2> = pts.iter().map(|&(k, _, _)| {
            let a = k as f32 * 0.5;
            Vec2::new(a.cos(), a.sin()) * (30.0 + k as f32)
        }).collect();
        let alert: Vec<u32> = pts.iter().map(|&(_, a, _)| a as u32).collect();
        let class: Vec<u32> = pts.iter().map(|&(_, _, c)| c as u32).collect();
        let cand = (0..pos.len()).filter(|&i| class[i] == OUTER as u32 && alert[i] != 0).count() as u32;
        let n = ((cand as f64) * n_frac).round() as u32;
        let d = Vec2::new(angle.cos(), angle.sin());
        let mut barrier = vec![0u32; pos.len()];
        let mut keys = vec![0u32; pos.len()];
        select_toward(&mut barrier, &mut keys, &pos, &class, &alert, Vec2::ZERO, d, n, cand);
        prop_assert_eq!(barrier, oracle(&pos, &class, &alert, d, n as usize));
    }
}

#[test]
fn order_key_preserves_float_order() {
    let xs = [-1.0f32, -0.5, -1e-30, -0.0, 0.0, 1e-30, 0.25, 1.0];
    for w in xs.windows(2) {
        assert!(order_key(w[0]) <= order_key(w[1]), "{} vs {}", w[0], w[1]);
    }
    assert!(order_key(-0.5) < order_key(0.25));
}
