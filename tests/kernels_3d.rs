//! The dimension-free CPU kernels at `Vec3A` (the grid's 3-D instance, which
//! no step runs yet): on a planar state embedded at z = 0 they give the 2-D
//! kernels' results bit for bit (the 3-D visit order restricted to one z
//! layer is the 2-D order, and every length gains an exact `+ 0`); on a
//! genuinely 3-D state the contact force along z is the hand-derived value,
//! and the `alpha` pair sum is the direct O(N^2) sum over all pairs. The
//! whole kernels (leader terms, skin, integration) are checked the same way in
//! the plane.

use glam::{Vec2, Vec3A};
use skinswarm::analysis::Front;
use skinswarm::cpu::alpha::{alpha, alpha_pairs};
use skinswarm::cpu::barrier::{barrier_push, barrier_reaction};
use skinswarm::cpu::build_grid::{build_grid, Grid};
use skinswarm::cpu::integrate::integrate_agent;
use skinswarm::cpu::olfati_saber::{olfati_saber, os_law, os_pairs};
use skinswarm::cpu::skin::skin;
use skinswarm::cpu::{contact::contact, detect::detect, propagate::propagate, View};
use skinswarm::kernel::params::{GpuParams, MemberLayout};
use skinswarm::model::{bump, phi_skin, soft_core};
use skinswarm::params::{SkinExponent, THREAT_CLASS};
use skinswarm::rng::mix32;
use skinswarm::space::Vector;
use skinswarm::state::{Leaders, ThreatLeader};
use skinswarm::Scenario;

/// One member's inputs in dimension `V`: agents, classes, grid and parameters.
struct Case<V: Vector> {
    params: GpuParams,
    pos: Vec<V>,
    vel: Vec<V>,
    class: Vec<u32>,
    n_def: usize,
    grid: Grid<V>,
    leaders: Leaders<V>,
}

impl<V: Vector> Case<V> {
    fn new(sc: &Scenario, pos: Vec<V>, vel: Vec<V>, class: Vec<u32>, n_def: usize, leaders: Leaders<V>) -> Self {
        let n = pos.len();
        let mut grid = Grid::<V>::with_coarse(n, sc.cell_size(), sc.coarse_cell_size());
        build_grid(&mut grid, &pos, n_def);
        grid.gather_agents(&vel, &class);
        let layout = MemberLayout::alone(n_def, n, Grid::table_size(n) as u32, Grid::coarse_size(n) as u32);
        Case { params: GpuParams::new(sc, &layout), pos, vel, class, n_def, grid, leaders }
    }

    fn view(&self) -> View<'_, V> {
        View {
            p: &self.params,
            pos: &self.pos,
            vel: &self.vel,
            class: &self.class,
            n_defense: self.n_def,
            grid: &self.grid,
            leaders: self.leaders,
        }
    }
}

fn rnd(seed: &mut u32) -> f32 {
    *seed = mix32(seed.wrapping_add(0x9e37_79b9));
    *seed as f32 / u32::MAX as f32
}

/// A crowded planar state (a third threats, some defense and threats close
/// enough for contact and detection); `outlier` puts one agent of group
/// `outlier - 1` far away (its group then reads the hashed table).
fn planar(sc: &Scenario, seed: u32, n: usize, outlier: usize) -> (Vec<Vec2>, Vec<Vec2>, Vec<u32>, usize) {
    let mut s = seed;
    let n_def = 2 * n / 3;
    let side = sc.threat.r * ((n - n_def) as f32 * std::f32::consts::PI / 14.0).sqrt();
    let mut pos: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd(&mut s) - 0.5, rnd(&mut s) - 0.5) * side).collect();
    let vel: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd(&mut s) - 0.5, rnd(&mut s) - 0.5) * 3.0).collect();
    let class: Vec<u32> = (0..n).map(|i| if i < n_def { (3 * i / n_def) as u32 } else { THREAT_CLASS }).collect();
    pos[n_def / 2 + 1] = pos[n_def / 2];
    match outlier {
        1 => pos[n_def / 3] = Vec2::new(1e7, -3e6),
        2 => pos[n - 2] = Vec2::new(-2e7, 5e6),
        _ => {}
    }
    (pos, vel, class, n_def)
}

fn lift(v: &[Vec2]) -> Vec<Vec3A> {
    v.iter().map(|&p| lift1(p)).collect()
}

fn lift1(p: Vec2) -> Vec3A {
    Vec3A::new(p.x, p.y, 0.0)
}

/// The scenario's (planar) leaders at z = 0.
fn lift_leaders(l: Leaders) -> Leaders<Vec3A> {
    let t =
        |t: ThreatLeader| ThreatLeader { q: lift1(t.q), p: lift1(t.p), next_waypoint: t.next_waypoint, wait: t.wait };
    Leaders { q_d: lift1(l.q_d), p_d: lift1(l.p_d), threat: l.threat.map(t), n_groups: l.n_groups }
}

/// Leaders at the origin, at rest (a test's own 3-D configurations).
fn still<V: Vector>() -> Leaders<V> {
    let t = ThreatLeader { q: V::ZERO, p: V::ZERO, next_waypoint: 1, wait: 0 };
    Leaders { q_d: V::ZERO, p_d: V::ZERO, threat: [t; skinswarm::params::MAX_THREAT_GROUPS], n_groups: 1 }
}

/// `a` (3-D) is `b` (2-D) at z = 0: x and y bit for bit, z zero (of either sign).
fn same(a: Vec3A, b: Vec2, what: &str) {
    assert_eq!([a.x.to_bits(), a.y.to_bits()], [b.x.to_bits(), b.y.to_bits()], "{what}: {a} vs {b}");
    assert_eq!(a.z, 0.0, "{what}: {a}");
}

/// Every dimension-free kernel on the planar state lifted to 3-D equals the
/// 2-D kernel bit for bit, on the dense tables and on the hashed fallback.
#[test]
fn planar_states_give_the_2d_results_bit_for_bit() {
    let sc = Scenario::default();
    for (seed, outlier) in [(1u32, 0usize), (2, 1), (3, 2)] {
        let (pos, vel, class, n_def) = planar(&sc, seed, 240, outlier);
        let n = pos.len();
        let leaders = Leaders::initial(&sc);
        let c2 = Case::new(&sc, pos.clone(), vel.clone(), class.clone(), n_def, leaders);
        let c3 = Case::new(&sc, lift(&pos), lift(&vel), class, n_def, lift_leaders(leaders));
        let (v2, v3) = (c2.view(), c3.view());
        let alert: Vec<u32> = (0..n).map(|j| (mix32(j as u32 ^ seed) % 9 == 0) as u32).collect();
        let front = Front { sigma_repel: 1.0, ..Default::default() };
        let front3 = Front::<Vec3A> { sigma_repel: 1.0, ..Default::default() };
        let (mut target, mut push2, mut push3) = (vec![u32::MAX; n], vec![Vec2::ZERO; n], vec![Vec3A::ZERO; n]);
        let mut touched = 0;
        for i in 0..n {
            let what = format!("seed {seed} agent {i}");
            same(contact(i, &v3), contact(i, &v2), &format!("contact, {what}"));
            touched += (contact(i, &v2) != Vec2::ZERO) as usize;
            let ids: Vec<u32> = (0..n as u32).collect();
            let reports = skinswarm::network::Reports { p: v2.p, orig: &ids, step: 0 };
            assert_eq!(
                detect(i, &v3, &alert, None, &reports),
                detect(i, &v2, &alert, None, &reports),
                "detect, {what}"
            );
            let (law, rg) = os_law(i, &v2);
            same(os_pairs(i, &v3, law, rg), os_pairs(i, &v2, law, rg), &format!("os_pairs, {what}"));
            same(olfati_saber(i, &v3), olfati_saber(i, &v2), &format!("olfati_saber, {what}"));
            let f = Vec2::new(0.3 * i as f32, -1.7);
            let ((p3, u3), (p2, u2)) = (integrate_agent(i, &v3, lift1(f)), integrate_agent(i, &v2, f));
            same(p3, p2, &format!("integrate position, {what}"));
            same(u3, u2, &format!("integrate velocity, {what}"));
            if i < n_def {
                same(alpha_pairs(i, &v3), alpha_pairs(i, &v2), &format!("alpha_pairs, {what}"));
                same(alpha(i, &v3), alpha(i, &v2), &format!("alpha, {what}"));
                same(skin(i, &v3), skin(i, &v2), &format!("skin, {what}"));
                assert_eq!(propagate(i, &v3, &alert, None), propagate(i, &v2, &alert, None), "propagate, {what}");
                match (barrier_push(i, &v3, &front3), barrier_push(i, &v2, &front)) {
                    (Some((t3, p3)), Some((t2, p2))) => {
                        assert_eq!(t3, t2, "barrier target, {what}");
                        same(p3, p2, &format!("barrier push, {what}"));
                        (target[i], push2[i], push3[i]) = (t2, p2, p3);
                    }
                    (a, b) => assert_eq!(a.is_none(), b.is_none(), "barrier target, {what}"),
                }
            }
        }
        assert!(touched > 0, "seed {seed}: some contact");
        for j in n_def..n {
            same(barrier_reaction(j, &v3, &target, &push3), barrier_reaction(j, &v2, &target, &push2), "reaction");
        }
    }
}

/// A defense agent and a threat `h` apart along z only: the contact force is
/// `k_contact phi_rep(h; d_k)` along z, away from each other (MODEL.md 3.4),
/// with `phi_rep(z) = a e^x (d - z)`, `x = lambda (d - z) / d` (normalised
/// form) or `-lambda z / d` (literal form).
/// Tolerance: `exp_poly` is within 3e-7 relative of `e^x`, and the few
/// roundings of the product add a few f32 ulps: 2e-6 relative.
#[test]
fn contact_along_z_is_the_hand_derived_force() {
    let sc = Scenario::default();
    let d0 = sc.defense.safety_radius[0];
    let h = 0.4 * d0;
    // A third agent too far for contact (beyond every d_k), in another z layer.
    let pos = vec![Vec3A::new(1.0, -2.0, 3.0), Vec3A::new(1.0, -2.0, 3.0 + h), Vec3A::new(1.0, -2.0, 3.0 - 4.0 * d0)];
    let case = Case::new(&sc, pos, vec![Vec3A::ZERO; 3], vec![0, THREAT_CLASS, THREAT_CLASS], 1, still());
    let v = case.view();
    let (a, lambda) = (v.p.a, v.p.lambda);
    assert!(v.p.k_contact > 0.0 && h < v.p.d[0]);
    let d = v.p.d[0];
    let x = match v.p.skin_exponent() {
        SkinExponent::Normalised => lambda * (d - h) / d,
        SkinExponent::Literal => -lambda * h / d,
    };
    let want = v.p.k_contact * a * x.exp() * (d - h);
    let (on_defense, on_threat) = (contact(0, &v), contact(1, &v));
    let tol = 2e-6 * want;
    assert!(
        on_defense.x == 0.0 && on_defense.y == 0.0 && (on_defense.z + want).abs() <= tol,
        "{on_defense} vs -{want}"
    );
    assert!(on_threat.x == 0.0 && on_threat.y == 0.0 && (on_threat.z - want).abs() <= tol, "{on_threat} vs {want}");
    assert_eq!(contact(2, &v), Vec3A::ZERO);
}

/// `alpha_pairs` on a random 3-D defense swarm equals the direct sum over all
/// other defense agents within their pair range (id order, no grid). The two
/// sums add the same terms in different orders: each rounding is within
/// 2^-24 of the partial sum, so the difference is within about
/// `n_terms 2^-24 sum |terms|`; 1e-5 of `sum |terms|` covers the ~30 terms.
#[test]
fn alpha_pairs_in_3d_equal_the_direct_sum() {
    let sc = Scenario::default();
    let mut s = 99u32;
    let n = 120;
    let side = 2.0 * sc.defense.safety_radius[0];
    let pos: Vec<Vec3A> = (0..n)
        .map(|_| Vec3A::new(rnd(&mut s) - 0.5, rnd(&mut s) - 0.5, rnd(&mut s) - 0.5) * side - Vec3A::splat(30.0))
        .collect();
    let vel: Vec<Vec3A> =
        (0..n).map(|_| Vec3A::new(rnd(&mut s), rnd(&mut s), rnd(&mut s)) - Vec3A::splat(0.5)).collect();
    let class: Vec<u32> = (0..n).map(|i| (i % 3) as u32).collect();
    let case = Case::new(&sc, pos, vel, class, n, still());
    let v = case.view();
    let p = v.p;
    let mut pairs = 0;
    for i in 0..n {
        let k = v.class[i] as usize;
        let (mut want, mut scale) = (Vec3A::ZERO, 0.0f32);
        for j in (0..n).filter(|&j| j != i) {
            let l = v.class[j] as usize;
            let pair = p.skin_pair(k, l);
            let e = v.pos[j] - v.pos[i];
            let z = e.length();
            if z >= pair.r {
                continue;
            }
            pairs += 1;
            let a_ij = if p.alignment == 1 { bump(z / pair.r, p.bump_h) } else { 1.0 };
            let t1 = p.c1a[k][l] * phi_skin(z, &pair) * soft_core(z, p.eps) * e;
            let t2 = p.c2a[k][l] * a_ij * (v.vel[j] - v.vel[i]);
            want += t1 + t2;
            scale += t1.abs().max_element() + t2.abs().max_element();
        }
        let got = alpha_pairs(i, &v);
        assert!((got - want).abs().max_element() <= 1e-5 * scale + f32::MIN_POSITIVE, "agent {i}: {got} vs {want}");
    }
    assert!(pairs > 10 * n, "a crowded swarm: {pairs} pairs");
}
