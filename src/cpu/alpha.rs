//! Pass `alpha`: the adaptive defense's pair force `F_alpha` (skin pair
//! potential with class couplings, soft core, velocity alignment) plus
//! `alpha_gamma F_gamma` toward the virtual leader (MODEL.md 2.1, 2.2).
//!
//! The loop is the WGSL twin's, with one difference of scheduling only: the
//! neighbours that pass the distance tests are buffered in small batches; the
//! soft-core roots of a batch are computed together (SIMD lanes, no branch
//! between them), then the pair terms are added in visit order. Each term is
//! the same IEEE expression, so the sum is bit for bit the same.

use glam::Vec2;

use super::View;
use crate::model::{bump, gamma_force, phi_skin};
use crate::params::Alignment;

/// Neighbours per batch.
const BATCH: usize = 8;

/// Accepted neighbours waiting for their pair terms.
struct Pending {
    n: usize,
    vj: [Vec2; BATCH],
    l: [u8; BATCH],
    e: [Vec2; BATCH],
    z: [f32; BATCH],
}

/// Adds the pair terms of the pending neighbours of agent `i` (class `k`) to `f`, in order.
#[inline]
fn flush(p: &mut Pending, f: &mut Vec2, v: &View, k: usize, vel: Vec2) {
    let d = &v.sc.defense;
    // soft_core(z, eps), lane-wise; lanes past `n` are stale and ignored.
    let mut soft = [0.0f32; BATCH];
    for (s, &z) in soft.iter_mut().zip(&p.z) {
        *s = 1.0 / (1.0 + d.eps * z * z).sqrt();
    }
    for (t, &soft) in soft.iter().enumerate().take(p.n) {
        let (l, z) = (p.l[t] as usize, p.z[t]);
        let pair = &v.derived.skin_pair[k][l];
        *f += d.c1a[k][l] * phi_skin(z, pair) * soft * p.e[t];
        let a_ij = match d.alignment {
            Alignment::Uniform => 1.0,
            Alignment::Bump => bump(z / pair.r, d.bump_h),
        };
        *f += d.c2a[k][l] * a_ij * (p.vj[t] - vel);
    }
    p.n = 0;
}

/// Defense agent `i`: `F_alpha,i + alpha_gamma F_gamma,i`.
#[inline]
pub fn alpha(i: usize, v: &View) -> Vec2 {
    let d = &v.sc.defense;
    let k = v.class[i] as usize;
    let (p, vel) = (v.pos[i], v.vel[i]);
    let mut f = Vec2::ZERO;
    let query = v.derived.pair_query[k];
    // The query radius is the largest pair range of class k, so beyond it (by
    // the same rounding margin as below) every pair test rejects too: a reject
    // before the neighbour's class is read. Rounding is monotone, so
    // `query >= r` gives `query^2 (1 + 1e-6) >= r^2 (1 + 1e-6)` in f32 as well.
    let q2 = query * query * 1.000_001;
    let mut pending = Pending { n: 0, vj: [Vec2::ZERO; BATCH], l: [0; BATCH], e: [Vec2::ZERO; BATCH], z: [0.0; BATCH] };
    v.grid.visit_near_vc(p, query, q2, 0, (v.vel, v.class), |j, pj, vj, cj| {
        if j >= v.n_defense || j == i {
            return;
        }
        let e = pj - p;
        let d2 = e.length_squared();
        if d2 > q2 {
            return;
        }
        let l = cj as usize;
        let pair = &v.derived.skin_pair[k][l];
        // Cheap reject before the square root: beyond r by more than the f32
        // rounding of both squares (1e-6 >> 2 x 6e-8), so the exact test below decides alone.
        if d2 > pair.r * pair.r * 1.000_001 {
            return;
        }
        let z = e.length();
        if z >= pair.r {
            return;
        }
        let t = pending.n;
        pending.vj[t] = vj;
        pending.l[t] = l as u8;
        pending.e[t] = e;
        pending.z[t] = z;
        pending.n += 1;
        if pending.n == BATCH {
            flush(&mut pending, &mut f, v, k, vel);
        }
    });
    flush(&mut pending, &mut f, v, k, vel);
    let g = gamma_force(p, vel, v.leaders.q_d, v.leaders.p_d, d.c1g[k], d.c2g[k]);
    f + d.alpha_gamma * g
}
