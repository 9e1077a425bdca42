//! Pass `olfati_saber`: the classic Olfati-Saber (2006) alpha/gamma-agent law
//! (Algorithm 2), used by the threat swarm and by the traditional baseline
//! defense (MODEL.md 4):
//! `u_i = sum phi_alpha(|q_j - q_i|_sigma) n_ij + sum a_ij (p_j - p_i) + f_gamma`.

use glam::Vec2;

use super::View;
use crate::model::{os_navigation, os_pair};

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
    let mut f = Vec2::ZERO;
    v.grid.visit(p, rg.r, !defense as u32, |j, pj| {
        if (j < v.n_defense) != defense || j == i {
            return;
        }
        let e = pj - p;
        // Cheap reject before the square root: beyond r by more than the f32
        // rounding of both squares (1e-6 >> 2 x 6e-8), so the exact test below decides alone.
        if e.length_squared() > rg.r * rg.r * 1.000_001 {
            return;
        }
        let z = e.length();
        if z >= rg.r {
            return;
        }
        let (phi_a, a_ij) = os_pair(z, law, &rg);
        f += phi_a / (1.0 + law.eps * z * z).sqrt() * e;
        f += a_ij * (v.vel[j] - vel);
    });
    f + os_navigation(p, vel, q_r, p_r, law)
}
