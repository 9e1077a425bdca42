//! Pass `contact`: repulsion between the groups (\[choice\], MODEL.md 3.4). A
//! defense agent of class k and a threat closer than `d_k` repel each other
//! with magnitude `k_contact |phi_rep(z; d_k)|` along the line between them,
//! equal and opposite (both ends compute the same vector `p_threat - p_defense`).

use super::view::View;
use crate::model::phi_repulsive;
use crate::space::Vector;

#[inline]
fn contact_push<V: Vector>(v: &View<V>, z: f32, k: usize) -> f32 {
    v.p.k_contact * phi_repulsive(z, v.p.a, v.p.lambda, v.p.d[k], v.p.skin_exponent())
}

/// Agent `i` (either group): the contact force from the other group (in any
/// dimension).
#[inline]
pub fn contact<V: Vector>(i: usize, v: &View<V>) -> V {
    if v.p.k_contact == 0.0 {
        return V::ZERO;
    }
    let p = v.pos[i];
    let mut f = V::ZERO;
    // Most of the time the groups are apart: the coarse table says so at once.
    let other = (i < v.n_defense) as u32;
    if !v.grid.may_have(p, v.p.d_max, other) {
        return f;
    }
    if i < v.n_defense {
        let k = v.class[i] as usize;
        let dk = v.p.d[k];
        v.grid.visit(p, dk, 1, |j, pj| {
            if j >= v.n_defense {
                let e = pj - p;
                let z = e.length();
                if z < dk && z > 0.0 {
                    // `e (push / z)`: the product `push / z * e` of the planar code, component by component.
                    f -= e * (contact_push(v, z, k) / z);
                }
            }
        });
    } else {
        v.grid.visit(p, v.p.d_max, 0, |j, pj| {
            if j < v.n_defense {
                let k = v.class[j] as usize;
                let e = p - pj;
                let z = e.length();
                if z < v.p.d[k] && z > 0.0 {
                    f += e * (contact_push(v, z, k) / z);
                }
            }
        });
    }
    f
}
