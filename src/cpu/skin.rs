//! Pass `skin`: the skin-effect radial force that layers the classes into
//! rings, plus the adaptive damping (MODEL.md 2.3).

use super::view::View;
use crate::model::{damping_xi, radial_unit, skin_force};
use crate::space::Vector;

/// Defense agent `i`: `F_skin,i + F_damping,i`.
#[inline]
pub fn skin<V: Vector>(i: usize, v: &View<V>) -> V {
    let s = v.p;
    let k = v.class[i] as usize;
    let (p, vel) = (v.pos[i], v.vel[i]);
    let q = v.leaders.q_d;
    let r_hat = radial_unit(p, q);
    let r_diff = (p - q).length() - s.r_target[k];
    let xi = damping_xi(r_diff, s.w_skin, s.xi_base, s.k_damp);
    skin_force(r_diff, r_hat, s.f_scale, s.w_skin, s.a_fine) - vel * (xi * s.f_scale)
}
