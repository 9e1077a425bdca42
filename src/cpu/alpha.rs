//! Pass `alpha`: the adaptive defense's pair force `F_alpha` (skin pair
//! potential with class couplings, soft core, velocity alignment) plus
//! `alpha_gamma F_gamma` toward the virtual leader (MODEL.md 2.1, 2.2).
//!
//! The loop is the WGSL twin's: the same visit, rejects and pair terms,
//! reading `v.p` where the shader reads `P`. The grid hands the accepted
//! neighbours over in lanes ([`crate::cpu::build_grid::NearBatch`]); the
//! soft-core factors of a batch are computed together
//! ([`model::soft_core_x8`]), then the pair terms are added in visit order.
//! Each term is the same IEEE expression, so the sum is bit for bit the same.
//!
//! Generic over the dimension, as its pair sum ([`alpha_pairs`]).

use super::view::View;
use crate::model::{self, bump, gamma_force, phi_skin};
use crate::space::Vector;

/// Defense agent `i`: `F_alpha,i + alpha_gamma F_gamma,i`.
#[inline]
pub fn alpha<V: Vector>(i: usize, v: &View<V>) -> V {
    let p = v.p;
    let k = v.class[i] as usize;
    let (pos, vel) = (v.pos[i], v.vel[i]);
    let f = alpha_pairs(i, v);
    let g = gamma_force(pos, vel, v.leaders.q_d, v.leaders.p_d, p.c1g[k], p.c2g[k]);
    // Vector times scalar: the planar `alpha_gamma * g`, component by component.
    f + g * p.alpha_gamma
}

/// Defense agent `i`: the pair force `F_alpha,i` alone (in any dimension).
#[inline]
pub fn alpha_pairs<V: Vector>(i: usize, v: &View<V>) -> V {
    let p = v.p;
    let k = v.class[i] as usize;
    let vel = v.vel[i];
    let mut f = V::ZERO;
    let query = p.pair_query[k];
    // The query radius is the largest pair range of class k, so beyond it (by
    // the same rounding margin as the pair test) every pair test rejects too:
    // a reject before the neighbour's class is read. Rounding is monotone, so
    // `query >= r` gives `query^2 (1 + 1e-6) >= r^2 (1 + 1e-6)` in f32 as well.
    let q2 = query * query * crate::kernel::consts::RANGE_SLACK;
    let n_def = v.n_defense;
    let range = |j: usize, l: u32| (j < n_def && j != i).then(|| p.pair_r[k][l as usize]);
    v.grid.for_each_near_batch_of(i, &v.by_id(), (query, q2, 0), range, |b| {
        let soft = model::soft_core_x8(&b.z, p.eps);
        for (t, &soft) in soft.iter().enumerate().take(b.n) {
            let (l, z) = (b.class[t] as usize, b.z[t]);
            let pair = p.skin_pair(k, l);
            // Vector times scalar: the planar `s * e`, component by component.
            f += b.e[t] * (p.c1a[k][l] * phi_skin(z, &pair) * soft);
            let a_ij = if p.alignment == 1 { bump(z / pair.r, p.bump_h) } else { 1.0 };
            f += (b.vel[t] - vel) * (p.c2a[k][l] * a_ij);
        }
    });
    f
}
