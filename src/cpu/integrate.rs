//! Pass `integrate`: semi-implicit Euler with an optional speed limit
//! (MODEL.md 1): `v += F / m dt`, `|v| <= v_max`, `p += v dt`; `F` may include
//! an external force set by the caller ([`with_external`]).

use super::view::View;
use crate::space::Vector;

/// Agent `i` under total force `force`: its new (position, velocity), with
/// the mass and speed limit of its group (and class) from `v.p`.
#[inline]
pub fn integrate_agent<V: Vector>(i: usize, v: &View<V>, force: V) -> (V, V) {
    let p = v.p;
    let (mass, v_max) = if i < v.n_defense {
        (p.mass[v.class[i] as usize], p.v_max_defense)
    } else {
        let t = p.threat_group(v.class[i]);
        (t.mass, t.v_max)
    };
    integrate(v.pos[i], v.vel[i], force, mass, v_max, p.dt)
}

/// New (position, velocity) of one agent.
#[inline]
pub fn integrate<V: Vector>(p: V, v: V, force: V, mass: f32, v_max: f32, dt: f32) -> (V, V) {
    let mut v = v + force / mass * dt;
    if v_max > 0.0 {
        let s = v.length();
        if s > v_max {
            v = v * (v_max / s);
        }
    }
    (p + v * dt, v)
}

/// `force` plus an external force, component by component; a component of
/// exactly zero adds nothing (not even `-0 + 0`), so a zero external force
/// leaves the step bit for bit as without one.
#[inline]
pub fn with_external<V: Vector>(force: V, external: V) -> V {
    force.zip_map(external, |f, e| if e == 0.0 { f } else { f + e })
}
