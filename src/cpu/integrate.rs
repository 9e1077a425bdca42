//! Pass `integrate`: semi-implicit Euler with an optional speed limit
//! (MODEL.md 1): `v += F / m dt`, `|v| <= v_max`, `p += v dt`.

use glam::Vec2;

/// New (position, velocity) of one agent.
#[inline]
pub fn integrate(p: Vec2, v: Vec2, force: Vec2, mass: f32, v_max: f32, dt: f32) -> (Vec2, Vec2) {
    let mut v = v + force / mass * dt;
    if v_max > 0.0 {
        let s = v.length();
        if s > v_max {
            v *= v_max / s;
        }
    }
    (p + v * dt, v)
}
