//! The CPU pair-force kernels (`alpha`, `olfati_saber`), which take their
//! neighbours in lanes from `Grid::for_each_near_batch` and their pair scalars
//! from the model's `*_x8` lane functions, against loops of the WGSL shape: one
//! pair at a time, neighbours from `Grid::visit`, velocities and classes read
//! from the agent arrays, the model's scalar functions. The arithmetic of each
//! term is the same IEEE expression in the same order, so the tolerance is
//! zero: identical bits.

use glam::Vec2;
use skinswarm::cpu::build_grid::{build_grid, Grid, LANES};
use skinswarm::cpu::olfati_saber::pair_radius;
use skinswarm::cpu::{alpha::alpha, olfati_saber::olfati_saber, View};
use skinswarm::kernel::params::{GpuParams, MemberLayout};
use skinswarm::model::*;
use skinswarm::params::{Alignment, OsDistance, THREAT_CLASS};
use skinswarm::rng::mix32;
use skinswarm::state::Leaders;
use skinswarm::Scenario;

/// A crowded state: `n` agents (a third threats) uniformly in a box where a
/// threat has about 14 threat neighbours in range (so most batches fill all
/// [`LANES`]), and, with `outlier`, one agent of group `outlier - 1` far away
/// (its group's dense table is then off and the hashed table serves it).
struct Case {
    sc: Scenario,
    params: GpuParams,
    pos: Vec<Vec2>,
    vel: Vec<Vec2>,
    class: Vec<u32>,
    n_def: usize,
    grid: Grid,
    leaders: Leaders,
}

impl Case {
    fn new(seed: u32, n: usize, outlier: usize, sc: Scenario) -> Case {
        Case::with_lists(seed, n, outlier, sc, None)
    }

    /// The case with neighbour lists of skin `skin` (None: none) for both
    /// kernels' queries (the defense's list covers both of its radii).
    fn with_lists(seed: u32, n: usize, outlier: usize, sc: Scenario, skin: Option<f32>) -> Case {
        let mut s = seed;
        let mut rnd = || {
            s = mix32(s.wrapping_add(0x9e37_79b9));
            s as f32 / u32::MAX as f32
        };
        let n_def = 2 * n / 3;
        let side = sc.threat.r * ((n - n_def) as f32 * std::f32::consts::PI / 14.0).sqrt();
        let mut pos: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd() - 0.5, rnd() - 0.5) * side).collect();
        let vel: Vec<Vec2> = (0..n).map(|_| Vec2::new(rnd() - 0.5, rnd() - 0.5) * 3.0).collect();
        let class: Vec<u32> = (0..n).map(|i| if i < n_def { (3 * i / n_def) as u32 } else { THREAT_CLASS }).collect();
        // Coincident agents: a pair at distance zero.
        pos[n_def / 2 + 1] = pos[n_def / 2];
        match outlier {
            1 => pos[n_def / 3] = Vec2::new(1e7, -3e6),
            2 => pos[n - 2] = Vec2::new(-2e7, 5e6),
            _ => {}
        }
        let mut grid = Grid::with_coarse(n, sc.cell_size(), sc.coarse_cell_size());
        build_grid(&mut grid, &pos, n_def);
        grid.gather_agents(&vel, &class);
        let layout = MemberLayout::alone(n_def, n, Grid::table_size(n) as u32, Grid::coarse_size(n) as u32);
        let params = GpuParams::new(&sc, &layout);
        grid.set_skin(skin);
        grid.refresh_lists(&pos, |i| {
            let (a, b) = (pair_radius(i, &params, &class, n_def, true), pair_radius(i, &params, &class, n_def, false));
            a.max(b)
        });
        let mut leaders = Leaders { q_d: Vec2::new(3.0, -2.0), p_d: Vec2::X, ..Leaders::initial(&sc) };
        leaders.threat[0].q = Vec2::new(-5.0, 1.0);
        Case { sc, params, pos, vel, class, n_def, grid, leaders }
    }

    fn view(&self) -> View<'_> {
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

/// `alpha` one pair at a time, as `shaders/alpha.wgsl` loops.
fn alpha_scalar(i: usize, v: &View) -> Vec2 {
    let p = v.p;
    let k = v.class[i] as usize;
    let (pos, vel) = (v.pos[i], v.vel[i]);
    let mut f = Vec2::ZERO;
    v.grid.visit(pos, p.pair_query[k], 0, |j, pj| {
        if j >= v.n_defense || j == i {
            return;
        }
        let l = v.class[j] as usize;
        let pair = p.skin_pair(k, l);
        let e = pj - pos;
        if e.length_squared() > pair.r * pair.r * skinswarm::kernel::consts::RANGE_SLACK {
            return;
        }
        let z = e.length();
        if z >= pair.r {
            return;
        }
        f += p.c1a[k][l] * phi_skin(z, &pair) * soft_core(z, p.eps) * e;
        let a_ij = if p.alignment == 1 { bump(z / pair.r, p.bump_h) } else { 1.0 };
        f += p.c2a[k][l] * a_ij * (v.vel[j] - vel);
    });
    f + p.alpha_gamma * gamma_force(pos, vel, v.leaders.q_d, v.leaders.p_d, p.c1g[k], p.c2g[k])
}

/// `olfati_saber` one pair at a time, as `shaders/olfati_saber.wgsl` loops.
fn olfati_saber_scalar(i: usize, v: &View) -> Vec2 {
    let (pos, vel) = (v.pos[i], v.vel[i]);
    let defense = i < v.n_defense;
    let ci = v.class[i];
    let (law, rg, q, pv) = if defense {
        (&v.p.defense_law, v.p.os_defense(ci as usize), v.leaders.q_d, v.leaders.p_d)
    } else {
        let l = &v.leaders.threat[(ci - THREAT_CLASS) as usize];
        (&v.p.threat_group(ci).law, v.p.threat_group(ci).os_ranges(), l.q, l.p)
    };
    let mut f = Vec2::ZERO;
    v.grid.visit(pos, rg.r, !defense as u32, |j, pj| {
        if (j < v.n_defense) != defense || j == i || (!defense && v.class[j] != ci) {
            return;
        }
        let e = pj - pos;
        if e.length_squared() > rg.r * rg.r * skinswarm::kernel::consts::RANGE_SLACK {
            return;
        }
        let z = e.length();
        if z >= rg.r {
            return;
        }
        let (phi_a, a_ij) = os_pair(z, &law.pair_law(), &rg);
        f += phi_a / (1.0 + law.eps * z * z).sqrt() * e;
        f += a_ij * (v.vel[j] - vel);
    });
    f + os_navigation(pos, vel, q, pv, &law.navigation())
}

fn bits(v: Vec2) -> [u32; 2] {
    v.to_array().map(f32::to_bits)
}

/// Batched kernels equal the scalar loops bit for bit, with both groups'
/// dense tables and with each group on the hashed fallback, for both
/// alignments and both Olfati-Saber distances; and the scenario is crowded
/// enough that full batches occur.
#[test]
fn batched_pair_forces_equal_the_scalar_loops_bit_for_bit() {
    let mut full_batches = 0usize;
    let mut listed = 0usize;
    // Cases 4 and 5: over neighbour lists (skin 1.5), with dense tables and
    // with the defense on the hashed fallback.
    for (case, outlier) in [0, 1, 2, 0, 0, 1].into_iter().enumerate() {
        let mut sc = Scenario::default();
        if case == 3 || case == 5 {
            sc.defense.alignment = Alignment::Bump;
            sc.threat.law.distance = OsDistance::Euclidean;
            sc.traditional.law.distance = OsDistance::Euclidean;
        }
        let c = Case::with_lists(77 + case as u32, 900, outlier, sc, (case >= 4).then_some(1.5));
        let v = c.view();
        for i in 0..c.pos.len() {
            let g = (i >= c.n_def) as u32;
            listed +=
                c.grid.neighbour_list(i, pair_radius(i, &c.params, &c.class, c.n_def, true), g).is_some() as usize;
            if i < c.n_def {
                assert_eq!(bits(alpha(i, &v)), bits(alpha_scalar(i, &v)), "alpha: case {case} agent {i}");
            }
            assert_eq!(bits(olfati_saber(i, &v)), bits(olfati_saber_scalar(i, &v)), "os: case {case} agent {i}");
            let mut full = false;
            let rg = c.params.threat[0].os_ranges();
            if i >= c.n_def {
                let range = |j: usize, _| (j >= c.n_def && j != i).then_some(rg.r);
                let r2 = rg.r * rg.r * skinswarm::kernel::consts::RANGE_SLACK;
                c.grid.for_each_near_batch(c.pos[i], (rg.r, r2, 1), range, |b| full |= b.n == LANES);
                full_batches += full as usize;
            }
        }
        assert!(c.sc.threat.count > 0);
    }
    assert!(full_batches > 200, "only {full_batches} threats had a full batch");
    // Both groups over lists in case 4, the threats in case 5.
    assert_eq!(listed, 900 + 300, "queries served by neighbour lists");
}

/// The lane functions give each lane the bits of the scalar function, and
/// `os_pair` the bits of its definition from sigma_norm, bump and os_phi.
#[test]
fn lane_functions_equal_the_scalar_functions_bit_for_bit() {
    let mut s = 5u32;
    for sigma in [true, false] {
        let law = OsPairLaw::new(5.0, 5.5, 0.1, 0.2, sigma);
        let rg = OsRanges::new(6.0, 7.2, law.eps);
        for _ in 0..200 {
            let z: [f32; 8] = std::array::from_fn(|_| {
                s = mix32(s.wrapping_add(1));
                (s as f32 / u32::MAX as f32) * 7.5
            });
            let (phi_a, a_ij, root) = os_pair_x8(&z, &law, &rg);
            // The dispatch (AVX where the processor has it) and the baseline lanes: the same bits.
            let bits = |a: [f32; 8]| a.map(f32::to_bits);
            let base = os_pair_x8_lanes(&z, &law, &rg);
            assert_eq!((bits(phi_a), bits(a_ij), bits(root)), (bits(base.0), bits(base.1), bits(base.2)));
            let soft = soft_core_x8(&z, law.eps);
            for t in 0..8 {
                let (pa, aij) = os_pair(z[t], &law, &rg);
                assert_eq!((phi_a[t].to_bits(), a_ij[t].to_bits()), (pa.to_bits(), aij.to_bits()), "z {}", z[t]);
                assert_eq!(soft[t].to_bits(), soft_core(z[t], law.eps).to_bits());
                assert_eq!(root[t].to_bits(), (1.0 + law.eps * z[t] * z[t]).sqrt().to_bits());
                // The definition, function by function (MODEL.md 4).
                let zs = sigma_norm(z[t], law.eps);
                let def = if sigma {
                    bump(zs / rg.r_alpha, law.h) * os_phi(zs - rg.d_alpha, law.a, law.b)
                } else {
                    bump(z[t] / rg.r, law.h) * os_phi(z[t] - rg.d, law.a, law.b)
                };
                assert_eq!(pa.to_bits(), def.to_bits(), "z {}", z[t]);
                assert_eq!(aij.to_bits(), bump(zs / rg.r_alpha, law.h).to_bits());
            }
        }
    }
}

/// A pair-force query reads only the copies gathered for the current build:
/// after a new build it refuses to run until they are gathered again.
#[test]
#[should_panic(expected = "gather_agents")]
fn batched_queries_refuse_copies_of_an_earlier_build() {
    let c = Case::new(3, 60, 0, Scenario::default());
    let mut grid = c.grid.clone();
    build_grid(&mut grid, &c.pos, c.n_def);
    grid.for_each_near_batch(c.pos[0], (5.0, 25.0, 0), |_, _| Some(5.0), |_| {});
}
