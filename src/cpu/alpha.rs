//! Pass `alpha`: the adaptive defense's pair force `F_alpha` (skin pair
//! potential with class couplings, soft core, velocity alignment) plus
//! `alpha_gamma F_gamma` toward the virtual leader (MODEL.md 2.1, 2.2).

use glam::Vec2;

use super::View;
use crate::model::{bump, gamma_force, phi_skin, soft_core};
use crate::params::Alignment;

/// Defense agent `i`: `F_alpha,i + alpha_gamma F_gamma,i`.
#[inline]
pub fn alpha(i: usize, v: &View) -> Vec2 {
    let d = &v.sc.defense;
    let k = v.class[i] as usize;
    let (p, vel) = (v.pos[i], v.vel[i]);
    let mut f = Vec2::ZERO;
    v.grid.visit(p, v.derived.pair_query[k], 0, |j, pj| {
        if j >= v.n_defense || j == i {
            return;
        }
        let l = v.class[j] as usize;
        let pair = &v.derived.skin_pair[k][l];
        let e = pj - p;
        // Cheap reject before the square root: beyond r by more than the f32
        // rounding of both squares (1e-6 >> 2 x 6e-8), so the exact test below decides alone.
        if e.length_squared() > pair.r * pair.r * 1.000_001 {
            return;
        }
        let z = e.length();
        if z >= pair.r {
            return;
        }
        f += d.c1a[k][l] * phi_skin(z, pair) * soft_core(z, d.eps) * e;
        let a_ij = match d.alignment {
            Alignment::Uniform => 1.0,
            Alignment::Bump => bump(z / pair.r, d.bump_h),
        };
        f += d.c2a[k][l] * a_ij * (v.vel[j] - vel);
    });
    let g = gamma_force(p, vel, v.leaders.q_d, v.leaders.p_d, d.c1g[k], d.c2g[k]);
    f + d.alpha_gamma * g
}
