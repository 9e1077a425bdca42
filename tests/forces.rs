//! Each force term against values worked out by hand from MODEL.md's
//! formulas (the numbers in the comments), and the Olfati-Saber (2006)
//! functions against the definitions of that paper.
//!
//! Tolerance: these are single f32 evaluations of exp/sqrt/cos, accurate to a
//! few ulp, so a relative error of 1e-5 (about 100 ulp) is ample; exact
//! comparisons are used where the formula is exact in binary floating point.
#![allow(clippy::excessive_precision, reason = "hand-computed constants keep the digits they were worked out to")]

use approx::assert_relative_eq;
use glam::Vec2;
use skinswarm::cpu::CpuSim;
use skinswarm::model::*;
use skinswarm::params::{OlfatiSaberParams, SkinExponent, OUTER, THREAT_CLASS};
use skinswarm::state::{Agents, Leaders};
use skinswarm::Scenario;

const REL: f32 = 1e-5;

fn outer_pair(exponent: SkinExponent) -> SkinPair {
    // Outer class: d = 4, r = 1.2 d = 4.8; a = 4, b = 10, lambda = 1.2.
    SkinPair { a: 4.0, b: 10.0, lambda: 1.2, d: 4.0, r: 4.8, exponent }
}

#[test]
fn phi_skin_repulsive_branch() {
    let p = outer_pair(SkinExponent::Normalised);
    // z = 2: -a exp(lambda (d - z) / d) (d - z) = -4 e^0.6 * 2 = -14.576950
    assert_relative_eq!(phi_skin(2.0, &p), -8.0 * 0.6f32.exp(), max_relative = REL);
    assert_relative_eq!(phi_skin(2.0, &p), -14.576_95, max_relative = REL);
    // z = 0: -4 e^1.2 * 4 = -53.121870 (finite: the /d normalisation)
    assert_relative_eq!(phi_skin(0.0, &p), -53.121_87, max_relative = REL);
    // Just below d the repulsion vanishes linearly: -4 e^(1.2 * 1e-3 / 4) 1e-3.
    assert_relative_eq!(phi_skin(3.999, &p), -4.0 * (1.2f32 * 0.001 / 4.0).exp() * 0.001, max_relative = 1e-3);
}

#[test]
fn phi_skin_literal_exponent_is_the_same_shape_times_e_minus_lambda() {
    let n = outer_pair(SkinExponent::Normalised);
    let l = outer_pair(SkinExponent::Literal);
    // z = 2: -4 e^(-0.6) * 2 = -4.390493
    assert_relative_eq!(phi_skin(2.0, &l), -4.390_493, max_relative = REL);
    for z in [0.0f32, 0.5, 1.0, 2.0, 3.5] {
        assert_relative_eq!(phi_skin(z, &l), phi_skin(z, &n) * (-1.2f32).exp(), max_relative = REL);
    }
}

#[test]
fn phi_skin_attractive_branch_and_boundaries() {
    let p = outer_pair(SkinExponent::Normalised);
    // z = d: both branches are zero there (continuity), exactly.
    assert_eq!(phi_skin(4.0, &p), 0.0);
    // z = 4.4: b (1 - exp(-(z - d)/(r - d))) (z - d) = 10 (1 - e^-0.5) 0.4 = 1.5738774
    assert_relative_eq!(phi_skin(4.4, &p), 1.573_877_4, max_relative = REL);
    // z = r (inclusive): 10 (1 - e^-1) 0.8 = 5.0569645
    assert_relative_eq!(phi_skin(4.8, &p), 5.056_964_5, max_relative = REL);
    // beyond r: zero.
    assert_eq!(phi_skin(4.800_001, &p), 0.0);
    assert_eq!(phi_skin(100.0, &p), 0.0);
    // positive attracts, negative repels.
    assert!(phi_skin(4.5, &p) > 0.0 && phi_skin(3.5, &p) < 0.0);
}

#[test]
fn soft_core_factor() {
    // 1 / sqrt(1 + 0.1 * 4^2) = 1 / sqrt(2.6) = 0.6201737
    assert_relative_eq!(soft_core(4.0, 0.1), 0.620_173_7, max_relative = REL);
    assert_eq!(soft_core(0.0, 0.1), 1.0);
}

#[test]
fn skin_force_three_bands() {
    let (f, w, a) = (12.0, 6.0, 0.8);
    let r_hat = Vec2::new(0.6, 0.8);
    // Outside, beyond the ring (r_diff = 5 > w/2): pulled in with F_scale |r_diff| = 60.
    assert_relative_eq!(skin_force(5.0, r_hat, f, w, a).x, -60.0 * 0.6, max_relative = REL);
    assert_relative_eq!(skin_force(5.0, r_hat, f, w, a).y, -60.0 * 0.8, max_relative = REL);
    // Inside the ring (r_diff = -5 < -w/2): pushed out with 60.
    assert_relative_eq!(skin_force(-5.0, r_hat, f, w, a).y, 60.0 * 0.8, max_relative = REL);
    // In the band: -F_scale r_diff a_fine: r_diff = 1 -> -9.6; r_diff = -1 -> +9.6.
    assert_relative_eq!(skin_force(1.0, Vec2::X, f, w, a).x, -9.6, max_relative = REL);
    assert_relative_eq!(skin_force(-1.0, Vec2::X, f, w, a).x, 9.6, max_relative = REL);
    // Band edges are inside the band (|r_diff| <= w/2): -12 * 3 * 0.8 = -28.8 ...
    assert_relative_eq!(skin_force(3.0, Vec2::X, f, w, a).x, -28.8, max_relative = REL);
    assert_relative_eq!(skin_force(-3.0, Vec2::X, f, w, a).x, 28.8, max_relative = REL);
    // ... and just outside they jump to the full F_scale |r_diff| (the paper's discontinuity).
    assert_relative_eq!(skin_force(3.001, Vec2::X, f, w, a).x, -36.012, max_relative = REL);
    // On the ring: no force.
    assert_eq!(skin_force(0.0, Vec2::X, f, w, a), Vec2::ZERO);
}

#[test]
fn radial_unit_at_the_centre_is_zero_not_nan() {
    assert_eq!(radial_unit(Vec2::new(2.0, 3.0), Vec2::new(2.0, 3.0)), Vec2::ZERO);
    let f = skin_force(-35.0, radial_unit(Vec2::ZERO, Vec2::ZERO), 12.0, 6.0, 0.8);
    assert!(f.is_finite());
}

#[test]
fn adaptive_damping() {
    // xi = xi_base + k_damp min(1, |r_diff| / w): 0.15, 0.15 + 0.65 / 2, 0.8, clamped 0.8.
    assert_eq!(damping_xi(0.0, 6.0, 0.15, 0.65), 0.15);
    assert_relative_eq!(damping_xi(3.0, 6.0, 0.15, 0.65), 0.475, max_relative = REL);
    assert_relative_eq!(damping_xi(-6.0, 6.0, 0.15, 0.65), 0.8, max_relative = REL);
    assert_relative_eq!(damping_xi(60.0, 6.0, 0.15, 0.65), 0.8, max_relative = REL);
}

#[test]
fn virtual_leader_force() {
    // -0.02 (3, 4) - 0.3 ((1, 0) - 0) = (-0.36, -0.08)
    let g = gamma_force(Vec2::new(3.0, 4.0), Vec2::new(1.0, 0.0), Vec2::ZERO, Vec2::ZERO, 0.02, 0.3);
    assert_relative_eq!(g.x, -0.36, max_relative = REL);
    assert_relative_eq!(g.y, -0.08, max_relative = REL);
}

#[test]
fn tangential_force_slides_toward_the_threat_axis() {
    // Agent on +x (r_hat = (1, 0)), t_hat = (0, 1). Threat toward (0.6, 0.8):
    // t_hat . d = 0.8 > 0, so the force is +F_tan sigma_strength t_hat = (0, 14.4).
    let f = tangential_force(Vec2::X, Vec2::new(0.6, 0.8), 12.0, 1.2);
    assert_relative_eq!(f.y, 14.4, max_relative = REL);
    assert_eq!(f.x, 0.0);
    // Threat below: slides the other way.
    assert_relative_eq!(tangential_force(Vec2::X, Vec2::new(0.6, -0.8), 12.0, 1.2).y, -14.4, max_relative = REL);
    // On the axis: sign(0) = 0, no force.
    assert_eq!(tangential_force(Vec2::X, Vec2::X, 12.0, 1.2), Vec2::ZERO);
    // Agent on +y (r_hat = (0, 1)): t_hat = (-1, 0); threat at +x, so it slides to -(-1, 0) = +x.
    assert_relative_eq!(tangential_force(Vec2::Y, Vec2::X, 12.0, 1.0).x, 12.0, max_relative = REL);
}

#[test]
fn repulsion_magnitude_and_clamp() {
    // d_min = 20: 150 e^-4 = 2.7473459 (below F_max)
    assert_relative_eq!(repulsion_magnitude(20.0, 150.0, 25.0, 10.0, 1.0, 1.0), 2.747_345_9, max_relative = REL);
    // with sigma_repel = 2.5 and mass ratio 2: 150 e^-4 * 5 = 13.736729
    assert_relative_eq!(repulsion_magnitude(20.0, 150.0, 25.0, 10.0, 2.0, 2.5), 13.736_729, max_relative = REL);
    // d_min = 5: 150 e^-1 = 55.18 > F_max: clamped to 25 exactly.
    assert_eq!(repulsion_magnitude(5.0, 150.0, 25.0, 10.0, 1.0, 1.0), 25.0);
}

/// One outer barrier unit at the origin's right and one threat, every other
/// force switched off: after one step the pair's momentum is exactly zero and
/// the threat moved away with the stated F_rep.
#[test]
fn barrier_repulsion_conserves_the_pair_momentum_exactly() {
    let mut sc = Scenario::default();
    sc.defense.counts = [0, 0, 1];
    sc.defense.mass = [2.0, 2.0, 2.0];
    sc.defense.c1g = [0.0; 3];
    sc.defense.c2g = [0.0; 3];
    sc.skin.enabled = false;
    sc.threat.count = 1;
    sc.threat.law.c1 = 0.0;
    sc.threat.law.c2 = 0.0;
    sc.threat.waypoints = vec![[60.0, 0.0].into()];
    sc.response.k_contact = 0.0;
    sc.response.f_tan = 0.0;
    sc.defense.v_max = 0.0;
    sc.threat.v_max = 0.0;
    let agents = Agents {
        pos: vec![Vec2::new(40.0, 0.0), Vec2::new(60.0, 0.0)],
        class: vec![OUTER as u32, THREAT_CLASS],
        ..Agents::filled(2, 1)
    };
    let mut sim = CpuSim::from_state(&sc, agents, Leaders::initial(&sc));
    let an = sim.step()[0];
    assert!(an.barrier_active);
    assert_eq!(sim.agents.barrier[0], 1);
    let p = 2.0 * sim.agents.vel[0] + 1.0 * sim.agents.vel[1];
    assert_eq!(p, Vec2::ZERO, "pair momentum must cancel exactly");
    // N_p = 1: kappa = min(1, 1/50) = 0.02, I_threat = 0.01 (0.3 + 0.7 * 0.02) = 0.00314,
    // sigma_repel = 1 + 1.5 I = 1.00471; F_rep = 150 e^(-2*20/10) (2/1) 1.00471 = 5.520571.
    assert_relative_eq!(an.sigma_repel, 1.004_71, max_relative = REL);
    let f_rep = sim.agents.vel[1].x / sc.dt;
    assert_relative_eq!(f_rep, 5.520_571, max_relative = 1e-4);
    assert_eq!(sim.agents.vel[1].y, 0.0);
}

#[test]
fn sigma_norm_and_sigma_1() {
    // |10|_sigma with eps = 0.1: (sqrt(11) - 1) / 0.1 = 23.166248
    assert_relative_eq!(sigma_norm(10.0, 0.1), 23.166_248, max_relative = REL);
    assert_eq!(sigma_norm(0.0, 0.1), 0.0);
    // For small z it approaches z^2 / 2; for large z, z / sqrt(eps).
    assert_relative_eq!(sigma_norm(1e-2, 0.1), 5e-5, max_relative = 1e-2);
    assert_relative_eq!(sigma_1(1.0), std::f32::consts::FRAC_1_SQRT_2, max_relative = REL);
}

#[test]
fn bump_function() {
    let h = 0.2;
    assert_eq!(bump(0.0, h), 1.0);
    assert_eq!(bump(0.1, h), 1.0);
    assert_eq!(bump(0.2, h), 1.0); // 0.5 (1 + cos 0)
                                   // s = 0.6: 0.5 (1 + cos(pi * 0.4 / 0.8)) = 0.5
    assert_relative_eq!(bump(0.6, h), 0.5, max_relative = REL);
    assert!(bump(1.0, h).abs() < 1e-7); // 0.5 (1 + cos pi)
    assert_eq!(bump(1.01, h), 0.0);
    assert_eq!(bump(-0.1, h), 0.0);
}

#[test]
fn polynomial_exponential_is_within_f32_rounding() {
    // exp_poly replaces libm's exp in the skin potential and the barrier force:
    // against f64 exp on [-87, 88], the error is the Taylor truncation
    // (< 6e-9) plus f32 rounding of the reduction and of ~9 operations (a few
    // ulp: < 3e-7 relative).
    let mut worst = 0.0f64;
    for k in 0..=350_000 {
        let x = (-87.0 + k as f32 * (175.0 / 350_000.0)).min(88.0);
        let exact = (x as f64).exp();
        worst = worst.max(((exp_poly(x) as f64 - exact) / exact).abs());
    }
    assert!(worst < 3e-7, "max relative |exp_poly - exp| = {worst:e}");
    assert_eq!(exp_poly(0.0), 1.0);
    assert!(exp_poly(-1e9) > 0.0 && exp_poly(1e9).is_finite());
}

#[test]
fn polynomial_cosine_is_within_f32_rounding() {
    // cos_pi replaces libm's cos in the bump: against f64 cos on a fine grid of
    // [0, 1], the error is the Taylor truncation (< 7e-9) plus f32 rounding of
    // about six operations on values below 5 (a few ulp of 1: < 2e-7).
    let mut worst = 0.0f64;
    for k in 0..=100_000 {
        let u = k as f32 / 100_000.0;
        let exact = (std::f64::consts::PI * u as f64).cos();
        worst = worst.max((cos_pi(u) as f64 - exact).abs());
    }
    assert!(worst < 2e-7, "max |cos_pi - cos| = {worst:e}");
    // The ends and the middle are exact or nearly so.
    assert_eq!(cos_pi(0.0), 1.0);
    assert_eq!(cos_pi(1.0), -1.0);
    assert!(cos_pi(0.5).abs() < 1e-7);
}

#[test]
fn olfati_saber_phi() {
    // phi(0) = 0 for every 0 < a <= b: c is chosen so that sigma_1(c) = (b - a) / (a + b).
    for (a, b) in [(5.0, 5.0), (4.0, 10.0), (1.0, 3.0)] {
        assert!(os_phi(0.0, a, b).abs() < 1e-5, "phi(0) for a={a} b={b}");
        // Bounds: attraction a at +inf, repulsion -b at -inf.
        assert_relative_eq!(os_phi(1e4, a, b), a, max_relative = 1e-4);
        assert_relative_eq!(os_phi(-1e4, a, b), -b, max_relative = 1e-4);
    }
    // a = b = 5: c = 0, phi(z) = 5 z / sqrt(1 + z^2): phi(1) = 3.5355339
    assert_relative_eq!(os_phi(1.0, 5.0, 5.0), 3.535_534, max_relative = REL);
}

#[test]
fn olfati_saber_action_function_vanishes_at_the_lattice_distance() {
    let law = OlfatiSaberParams::default();
    let rg = OsRanges::new(6.0, 7.2, law.eps);
    // r_alpha = |7.2|_sigma = (sqrt(1 + 0.1 * 51.84) - 1) / 0.1 = 14.870 (hand: sqrt(6.184) = 2.48676).
    assert_relative_eq!(rg.r_alpha, 14.867_6, max_relative = 1e-4);
    let pl = OsPairLaw::from(&law);
    let (phi_d, a_d) = os_pair(6.0, &pl, &rg);
    assert!(phi_d.abs() < 1e-6, "phi_alpha(d_alpha) = 0, got {phi_d}");
    // Closer than d: repulsive; farther (inside r): attractive; the bump is 1
    // below h r_alpha and 0 at r.
    assert!(os_pair(4.0, &pl, &rg).0 < 0.0);
    assert!(os_pair(6.8, &pl, &rg).0 > 0.0);
    assert_eq!(os_pair(1.0, &pl, &rg).1, 1.0);
    assert!(os_pair(7.2, &pl, &rg).1.abs() < 1e-6);
    assert!(a_d > 0.0 && a_d < 1.0);
}

#[test]
fn olfati_saber_navigation_terms() {
    let mut law = OlfatiSaberParams::default();
    // Linear: -0.05 (3, 4) - 0.2 ((1, 1) - (1, 0)) = (-0.15, -0.4)
    let f = os_navigation(Vec2::new(3.0, 4.0), Vec2::new(1.0, 1.0), Vec2::ZERO, Vec2::X, &OsNavigation::from(&law));
    assert_relative_eq!(f.x, -0.15, max_relative = REL);
    assert_relative_eq!(f.y, -0.4, max_relative = REL);
    // Bounded: -0.05 (3, 4) / sqrt(26) - ...
    law.navigation = skinswarm::params::Navigation::Bounded;
    let f = os_navigation(Vec2::new(3.0, 4.0), Vec2::X, Vec2::ZERO, Vec2::X, &OsNavigation::from(&law));
    assert_relative_eq!(f.x, -0.05 * 3.0 / 26f32.sqrt(), max_relative = REL);
}

/// The vector formulas are generic over the dimension (`skinswarm::space`): in
/// 3-D they give the values worked out by hand, and a 3-D vector with z = 0 gives
/// exactly the planar result in x and y (the same IEEE operations per component).
#[test]
fn the_vector_formulas_hold_in_three_dimensions() {
    use glam::Vec3A;
    // radial_unit((2, 3, 6), 0) = (2, 3, 6) / 7 (|(2, 3, 6)| = 7 exactly).
    let r = radial_unit(Vec3A::new(2.0, 3.0, 6.0), Vec3A::ZERO);
    assert_eq!(r, Vec3A::new(2.0 / 7.0, 3.0 / 7.0, 6.0 / 7.0));
    assert_eq!(radial_unit(Vec3A::ONE, Vec3A::ONE), Vec3A::ZERO);
    // gamma: -c1 (p - q) - c2 (v - pv) with p - q = (1, 2, -2), v - pv = (0, 0, 4),
    // c1 = 0.5, c2 = 0.25: (-0.5, -1, 1) - (0, 0, 1) = (-0.5, -1, 0) (exact in binary).
    let g = gamma_force(Vec3A::new(1.0, 2.0, -2.0), Vec3A::new(0.0, 0.0, 4.0), Vec3A::ZERO, Vec3A::ZERO, 0.5, 0.25);
    assert_eq!(g, Vec3A::new(-0.5, -1.0, 0.0));
    // skin: outside the band (r_diff = 5 > w/2 = 3): -F_scale |r_diff| r_hat = -60 e_z.
    assert_eq!(skin_force(5.0, Vec3A::Z, 12.0, 6.0, 0.8), Vec3A::new(0.0, 0.0, -60.0));
    // The planar embedding: z = 0 reproduces the 2-D values bit for bit.
    let (p2, v2, q2) = (Vec2::new(3.25, -1.5), Vec2::new(0.3, 0.7), Vec2::new(-2.0, 4.0));
    let lift = |v: Vec2| Vec3A::new(v.x, v.y, 0.0);
    let nav = OsNavigation { c1: 0.7, c2: 0.3, bounded: true };
    let (a2, a3) =
        (os_navigation(p2, v2, q2, Vec2::ZERO, &nav), os_navigation(lift(p2), lift(v2), lift(q2), Vec3A::ZERO, &nav));
    assert_eq!((a3.x, a3.y, a3.z), (a2.x, a2.y, 0.0));
    let (s2, s3) = (
        skin_force(1.0, radial_unit(p2, q2), 12.0, 6.0, 0.8),
        skin_force(1.0, radial_unit(lift(p2), lift(q2)), 12.0, 6.0, 0.8),
    );
    assert_eq!((s3.x, s3.y, s3.z), (s2.x, s2.y, 0.0));
}
