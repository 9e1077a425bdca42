//! Pass `olfati_saber`: the classic Olfati-Saber (2006) alpha/gamma-agent law
//! (Algorithm 2), used by the threat swarm and by the traditional baseline
//! defense (MODEL.md 4):
//! `u_i = sum phi_alpha(|q_j - q_i|_sigma) n_ij + sum a_ij (p_j - p_i) + f_gamma`.
//!
//! The loop is the WGSL twin's (visit, reject, pair term, accumulate),
//! reading `v.p` where the shader reads `P`. The grid hands the accepted
//! neighbours over in lanes; their pair scalars are computed together by
//! [`model::os_pair_x8`] (the square roots and divisions of independent pairs
//! side by side, no branch between lanes), and the forces are then added in
//! visit order. Every lane is [`model::os_pair_terms`], the expression of
//! `os_pair`, so the result is bit for bit that of the one-pair-at-a-time loop.
//!
//! Generic over the dimension, as its pair sum ([`os_pairs`]).

use super::view::View;
use crate::kernel::params::{GpuLaw, GpuParams};
use crate::model::{self, os_navigation, OsRanges};
use crate::space::Vector;

/// Agent `i`: its Olfati-Saber control input, with neighbours from its own
/// group within its range (defense with defense; a threat with the agents of
/// its own threat group), navigating toward its group's leader.
#[inline]
pub fn olfati_saber<V: Vector>(i: usize, v: &View<V>) -> V {
    let (pos, vel) = (v.pos[i], v.vel[i]);
    let ci = v.class[i];
    let (law, rg) = os_law(i, v);
    let (q_r, p_r) = if i < v.n_defense {
        (v.leaders.q_d, v.leaders.p_d)
    } else {
        let l = &v.leaders.threat[(ci - crate::params::THREAT_CLASS) as usize];
        (l.q, l.p)
    };
    let f = os_pairs(i, v, law, rg);
    f + os_navigation(pos, vel, q_r, p_r, &law.navigation())
}

/// The law and ranges of agent `i` (its defense class's, or its threat group's).
#[inline]
pub fn os_law<'a, V: Vector>(i: usize, v: &View<'a, V>) -> (&'a GpuLaw, OsRanges) {
    let ci = v.class[i];
    if i < v.n_defense {
        (&v.p.defense_law, v.p.os_defense(ci as usize))
    } else {
        let t = v.p.threat_group(ci);
        (&t.law, t.os_ranges())
    }
}

/// The largest radius agent `i` queries its own group with in a step's pair
/// forces (the neighbour lists' radius, [`crate::cpu::build_grid::Grid::refresh_lists`]):
/// `alpha`'s query radius for the adaptive defense, the Olfati-Saber range
/// otherwise (the traditional defense, a threat's group).
#[inline]
pub fn pair_radius(i: usize, p: &GpuParams, class: &[u32], n_defense: usize, adaptive: bool) -> f32 {
    let ci = class[i];
    match (i < n_defense, adaptive) {
        (true, true) => p.pair_query[ci as usize],
        (true, false) => p.os_defense(ci as usize).r,
        (false, _) => p.threat_group(ci).os_ranges().r,
    }
}

/// Agent `i`: the pair terms of its Olfati-Saber input alone (law and ranges
/// from [`os_law`]), in any dimension.
#[inline]
pub fn os_pairs<V: Vector>(i: usize, v: &View<V>, law: &GpuLaw, rg: OsRanges) -> V {
    let vel = v.vel[i];
    let defense = i < v.n_defense;
    let ci = v.class[i];
    let pair_law = law.pair_law();
    let mut f = V::ZERO;
    let r2 = rg.r * rg.r * crate::kernel::consts::RANGE_SLACK;
    let n_def = v.n_defense;
    let range = |j: usize, cj: u32| ((j < n_def) == defense && j != i && (defense || cj == ci)).then_some(rg.r);
    v.grid.for_each_near_batch_of(i, &v.by_id(), (rg.r, r2, !defense as u32), range, |b| {
        let (phi_a, a_ij, root) = model::os_pair_x8(&b.z, &pair_law, &rg);
        for t in 0..b.n {
            // Vector times scalar: the planar `s * e`, component by component.
            f += b.e[t] * (phi_a[t] / root[t]);
            f += (b.vel[t] - vel) * a_ij[t];
        }
    });
    f
}
