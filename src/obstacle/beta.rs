//! The beta-agents (Olfati-Saber 2006, algorithm 3) and the guarantee that no
//! agent ends a step inside an obstacle: the per-agent kernels of the passes
//! `obstacle` (after `contact`) and `obstacle_clamp` (after `integrate`),
//! whose twins in `src/cpu/passes.rs` call them, and whose shaders are
//! `shaders/beta.wgsl` (docs/model.md, "Obstacles (issue 22)").
//!
//! **The force.** For each obstacle `k` whose surface lies within `r_beta` of
//! agent `i` (position `q`, velocity `p`; not inside it), the closest point
//! `q_hat` of its surface and the velocity `p_hat` there act as a virtual
//! neighbour: with `z = q_hat - q`, `z_s = |z|_sigma`,
//! `n_hat = z / sqrt(1 + eps |z|^2)`, `b = rho_h(z_s / d_beta)`,
//!
//! `u_beta = c1 b (sigma_1(z_s - d_beta) - 1) n_hat + c2 b (p_hat - p)`,
//!
//! `p_hat = mu (I - a a^T) p` with `a = -z / |z|` the unit normal there and
//! `mu = R / |q - y|` for a ball of centre `y` and radius `R`, `mu = 1` for a
//! face, an edge or a wall. The first term only repels (`sigma_1 - 1 < 0`).
//!
//! **The clamp.** At 1-2 length units per step a force alone cannot promise
//! that no agent enters an obstacle, so `obstacle_clamp` does: an agent that
//! ended the step inside an obstacle grown by the band [`band`] (a
//! thousandth of a length unit, more far from the origin) is put back on the
//! closest point of the surface, moved out along the outward normal by twice
//! the band, and loses the inward normal component of its velocity; an agent
//! whose step crossed a wall (a segment), or ended within the band of one, is
//! put back on its side of it the same way. The band keeps every agent at
//! least a band away from every surface after the clamp, far beyond the
//! rounding of either backend, so both backends' strict tests [`super::inside`]
//! agree that no agent is inside. Up to [`CLAMP_ROUNDS`] rounds over the
//! nearby obstacles handle overlapping ones.

use super::{
    closest_on_segment, closest_point, cross2, inside, vec_of, GpuObstacle, ObstacleSet, BALL, POLYGON, SEGMENT,
};
use std::cmp::Ordering;

use crate::kernel::params::GpuParams;
use crate::model::{bump, sigma_1, sigma_norm};
use crate::space::Vector;

/// The clamp's band at the origin (length units).
pub const CLAMP_BAND: f32 = 1e-3;
/// How the band grows with the distance from the origin (per length unit):
/// a millionth of the largest coordinate, many times the f32 spacing there.
pub const CLAMP_BAND_SLOPE: f32 = 1e-6;
/// The clamp's rounds over the obstacles near an agent (one suffices unless
/// obstacles overlap or nearly touch).
pub const CLAMP_ROUNDS: u32 = 4;

/// The clamp's band at position `x`: `CLAMP_BAND + CLAMP_BAND_SLOPE max |x_i|`.
#[inline]
pub fn band<V: Vector>(x: V) -> f32 {
    let mut m = 0.0f32;
    for i in 0..V::DIM {
        m = m.max(x.component(i).abs());
    }
    CLAMP_BAND + CLAMP_BAND_SLOPE * m
}

/// The beta-agents' force on an agent at `q` with velocity `v` (either group).
#[inline]
pub fn beta_force<V: Vector>(set: &ObstacleSet, p: &GpuParams, q: V, v: V) -> V {
    let mut f = V::ZERO;
    set.near(q, p.beta_r, |k| {
        let o = set.get(k);
        if inside(o, &set.verts, q) {
            return; // the clamp's business
        }
        let z = closest_point(o, &set.verts, q) - q;
        let d = z.length();
        // Beyond the range, or not a number.
        if d.partial_cmp(&p.beta_r) != Some(Ordering::Less) || d == 0.0 {
            return;
        }
        let zs = sigma_norm(d, p.beta_eps);
        let b = bump(zs / p.beta_d_sigma, p.beta_h);
        if b == 0.0 {
            return;
        }
        let n_hat = z / (1.0 + p.beta_eps * d * d).sqrt();
        let phi = b * (sigma_1(zs - p.beta_d_sigma) - 1.0);
        let a = z / -d;
        let mu = if o.kind == BALL { o.a[3] / (q - vec_of::<V>(o.a)).length() } else { 1.0 };
        let v_hat = (v - a * a.dot(v)) * mu;
        f += n_hat * (p.beta_c1 * phi) + (v_hat - v) * (p.beta_c2 * b);
    });
    f
}

/// Whether `x` lies inside obstacle `o` grown by `band` (a segment: never;
/// its crossing is [`clamp_agent`]'s own test).
#[inline]
fn inside_grown<V: Vector>(o: &GpuObstacle, verts: &[[f32; 4]], x: V, band: f32) -> bool {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    match o.kind {
        BALL => (x - a).length_squared() < (o.a[3] + band) * (o.a[3] + band),
        SEGMENT => false,
        POLYGON => (0..o.count as usize).all(|i| {
            let (u, w) = (
                vec_of::<V>(verts[o.first as usize + i]),
                vec_of::<V>(verts[o.first as usize + (i + 1) % o.count as usize]),
            );
            cross2(u, w, x) > -band * (w - u).length()
        }),
        _ => (0..V::DIM).all(|i| x.component(i) > a.component(i) - band && x.component(i) < b.component(i) + band),
    }
}

/// The outward unit normal of obstacle `o` at its surface point `s` nearest to
/// `x`, where `x - s` gives no direction (`x` on the surface): a ball's
/// radial direction, a box's face (the first axis whose face `s` lies on), a
/// polygon's nearest edge.
#[inline]
fn surface_normal<V: Vector>(o: &GpuObstacle, verts: &[[f32; 4]], s: V) -> V {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    let mut e = [0.0f32; 3];
    match o.kind {
        BALL => return (s - a) / o.a[3],
        POLYGON => {
            let (first, n) = (o.first as usize, o.count as usize);
            let (mut best, mut best_d) = (0usize, f32::INFINITY);
            for i in 0..n {
                let (u, w) = (vec_of::<V>(verts[first + i]), vec_of::<V>(verts[first + (i + 1) % n]));
                let d = (closest_on_segment(u, w, s) - s).length_squared();
                if d < best_d {
                    (best, best_d) = (i, d);
                }
            }
            let (u, w) = (vec_of::<V>(verts[first + best]), vec_of::<V>(verts[first + (best + 1) % n]));
            let (ex, ey) = (w.component(0) - u.component(0), w.component(1) - u.component(1));
            let l = (ex * ex + ey * ey).sqrt();
            e[0] = ey / l;
            e[1] = -ex / l;
        }
        _ => {
            let i = (0..V::DIM)
                .find(|&i| s.component(i) <= a.component(i) || s.component(i) >= b.component(i))
                .unwrap_or(0);
            e[i] = if s.component(i) <= a.component(i) { -1.0 } else { 1.0 };
        }
    }
    V::from_slice(&e[..V::DIM])
}

/// Puts `(x, v)` at `s + n 2 band` with the inward (`-n`) part of `v` removed.
#[inline]
fn put_out<V: Vector>(s: V, n: V, band: f32, v: V) -> (V, V) {
    let vn = v.dot(n);
    (s + n * (2.0 * band), if vn < 0.0 { v - n * vn } else { v })
}

/// Wall `o` (a segment) against the step from `old` to `x`: the new
/// (position, velocity) when the step crossed it or ended within `band` of
/// it, back on the side it came from.
#[inline]
fn clamp_wall<V: Vector>(o: &GpuObstacle, old: V, x: V, v: V, band: f32) -> Option<(V, V)> {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    let (s_old, s_new) = (cross2(a, b, old), cross2(a, b, x));
    let opposite = (s_old > 0.0 && s_new <= 0.0) || (s_old < 0.0 && s_new >= 0.0);
    let (m_a, m_b) = (cross2(old, x, a), cross2(old, x, b));
    let crossed = opposite && !((m_a > 0.0 && m_b > 0.0) || (m_a < 0.0 && m_b < 0.0));
    let q = closest_on_segment(a, b, x);
    if !crossed && (x - q).length().partial_cmp(&band) != Some(Ordering::Less) {
        return None;
    }
    let side = if s_old != 0.0 {
        s_old.signum()
    } else if s_new != 0.0 {
        s_new.signum()
    } else {
        1.0
    };
    let (ex, ey) = (b.component(0) - a.component(0), b.component(1) - a.component(1));
    let l = (ex * ex + ey * ey).sqrt();
    let mut e = [0.0f32; 3];
    e[0] = -ey / l * side;
    e[1] = ex / l * side;
    let n = V::from_slice(&e[..V::DIM]);
    let at = if crossed { closest_on_segment(a, b, old + (x - old) * (s_old / (s_old - s_new))) } else { q };
    Some(put_out(at, n, band, v))
}

/// The clamp of an agent that integrated to `x` with velocity `v` over a
/// step of `dt` (it came from `x - v dt`): its (position, velocity) outside
/// every obstacle (see the module's docs).
#[inline]
pub fn clamp_agent<V: Vector>(set: &ObstacleSet, x: V, v: V, dt: f32) -> (V, V) {
    let old = x - v * dt;
    let (mut x, mut v) = (x, v);
    for _ in 0..CLAMP_ROUNDS {
        let mut moved = false;
        let reach = (x - old).length() + 2.0 * band(x);
        set.near(x, reach, |k| {
            let o = set.get(k);
            let bd = band(x);
            if o.kind == SEGMENT {
                if let Some((nx, nv)) = clamp_wall(o, old, x, v, bd) {
                    (x, v, moved) = (nx, nv, true);
                }
                return;
            }
            if !inside_grown(o, &set.verts, x, bd) {
                return;
            }
            let s = closest_point(o, &set.verts, x);
            let d = if inside(o, &set.verts, x) { s - x } else { x - s };
            let l = d.length();
            let n = if l > 0.0 { d / l } else { surface_normal(o, &set.verts, s) };
            (x, v) = put_out(s, n, bd, v);
            moved = true;
        });
        if !moved {
            break;
        }
    }
    (x, v)
}
