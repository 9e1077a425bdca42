//! Pass `olfati_saber`: the classic Olfati-Saber (2006) alpha/gamma-agent law
//! (Algorithm 2), used by the threat swarm and by the traditional baseline
//! defense (MODEL.md 4):
//! `u_i = sum phi_alpha(|q_j - q_i|_sigma) n_ij + sum a_ij (p_j - p_i) + f_gamma`.
//!
//! The loop is the WGSL twin's (visit, reject, pair term, accumulate), with
//! one difference of scheduling only: the neighbours that pass the distance
//! tests are buffered in small batches and their pair scalars computed
//! together, so the square roots and divisions of independent pairs run side
//! by side (SIMD lanes, no branch between them); the forces are then added in
//! visit order. Every scalar is the same IEEE expression as `os_pair`'s, so
//! the result is bit for bit that of the one-pair-at-a-time loop.

use glam::Vec2;

use super::View;
use crate::model::{bump, os_navigation, OsRanges};
use crate::params::{OlfatiSaberParams, OsDistance};

/// Neighbours per batch (two 4-lane SIMD vectors; most agents have about 6).
const BATCH: usize = 8;

/// Accepted neighbours waiting for their pair terms.
struct Pending {
    n: usize,
    vj: [Vec2; BATCH],
    e: [Vec2; BATCH],
    z: [f32; BATCH],
}

/// Per-agent constants of the pair terms.
struct Consts<'a> {
    law: &'a OlfatiSaberParams,
    rg: OsRanges,
    /// `os_phi`'s offset `c = |a - b| / sqrt(4 a b)` (the same expression, once).
    c: f32,
    sigma: bool,
}

/// Adds the pair terms of the pending neighbours to `f`, in order, and empties the batch.
#[inline]
fn flush(p: &mut Pending, f: &mut Vec2, k: &Consts, vel: Vec2) {
    let (law, rg) = (k.law, &k.rg);
    let (eps, h) = (law.eps, law.h);
    // Lane-wise, branch-free: sigma_norm with its root kept (the soft core
    // divides by the same root), the bumps (a polynomial cosine), and os_phi. Lanes past
    // `n` hold stale values and are ignored.
    let mut root = [0.0f32; BATCH];
    let mut b_phi = [0.0f32; BATCH];
    let mut b_a = [0.0f32; BATCH];
    let mut phi = [0.0f32; BATCH];
    for t in 0..BATCH {
        let z = p.z[t];
        let r = (1.0 + eps * z * z).sqrt();
        let zs = (r - 1.0) / eps;
        let sa = zs / rg.r_alpha;
        let (s, x) = if k.sigma { (sa, zs - rg.d_alpha) } else { (z / rg.r, z - rg.d) };
        // os_phi(x, a, b) = 0.5 [(a + b) sigma_1(x + c) + (a - b)].
        let y = x + k.c;
        let sig = y / (1.0 + y * y).sqrt();
        root[t] = r;
        b_phi[t] = bump(s, h);
        b_a[t] = if k.sigma { b_phi[t] } else { bump(sa, h) };
        phi[t] = 0.5 * ((law.a + law.b) * sig + (law.a - law.b));
    }
    for t in 0..p.n {
        let phi_a = b_phi[t] * phi[t];
        *f += phi_a / root[t] * p.e[t];
        *f += b_a[t] * (p.vj[t] - vel);
    }
    p.n = 0;
}

/// Agent `i`: its Olfati-Saber control input, with neighbours from its own
/// group within its range, navigating toward its group's leader.
#[inline]
pub fn olfati_saber(i: usize, v: &View) -> Vec2 {
    let (p, vel) = (v.pos[i], v.vel[i]);
    let defense = i < v.n_defense;
    let (law, rg, q_r, p_r) = if defense {
        let k = v.class[i] as usize;
        (&v.sc.traditional.law, v.derived.os_defense[k], v.leaders.q_d, v.leaders.p_d)
    } else {
        (&v.sc.threat.law, v.derived.os_threat, v.leaders.q_r, v.leaders.p_r)
    };
    let k = Consts {
        law,
        rg,
        c: (law.a - law.b).abs() / (4.0 * law.a * law.b).sqrt(),
        sigma: law.distance == OsDistance::Sigma,
    };
    let mut f = Vec2::ZERO;
    let mut pending = Pending { n: 0, vj: [Vec2::ZERO; BATCH], e: [Vec2::ZERO; BATCH], z: [0.0; BATCH] };
    let r2 = rg.r * rg.r * 1.000_001;
    v.grid.visit_near_vc(p, rg.r, r2, !defense as u32, (v.vel, v.class), |j, pj, vj, _| {
        if (j < v.n_defense) != defense || j == i {
            return;
        }
        let e = pj - p;
        // Cheap reject before the square root: beyond r by more than the f32
        // rounding of both squares (1e-6 >> 2 x 6e-8), so the exact test below
        // decides alone. (`visit_near` has already applied it, branch-free.)
        if e.length_squared() > r2 {
            return;
        }
        let z = e.length();
        if z >= rg.r {
            return;
        }
        let t = pending.n;
        pending.vj[t] = vj;
        pending.e[t] = e;
        pending.z[t] = z;
        pending.n += 1;
        if pending.n == BATCH {
            flush(&mut pending, &mut f, &k, vel);
        }
    });
    flush(&mut pending, &mut f, &k, vel);
    f + os_navigation(p, vel, q_r, p_r, law)
}
