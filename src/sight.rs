//! Line of sight (issue 22): does the segment between two agents meet an
//! obstacle? The predicate [`occluded_by`] and its WGSL twin `occluded_by`
//! (`shaders/sight.wgsl`) give the same answer on both backends, bit for bit,
//! whether or not the GPU fuses multiplies and adds, because the decision is
//! made in exact integer arithmetic on a lattice:
//!
//! 1. Every point of the query (the segment's far end `b`, the obstacle's
//!    centre, corners, vertices or ends) is taken relative to the near end `a`
//!    (one `f32` subtraction each, correctly rounded on both backends), and the
//!    largest magnitude `m` of these differences and of a ball's radius fixes
//!    the lattice: the power of two `s` with `m s < 2^13` ([`lattice_scale`],
//!    read from `m`'s exponent bits). Multiplying by `s` is exact.
//! 2. Each scaled difference is floored to an integer (exact), so the query
//!    becomes one on integers below `2^13` in magnitude; the obstacle is then
//!    eroded by [`ERODE`] lattice steps (a ball's radius, a box's faces, a
//!    polygon's edges along their normals by at least that distance).
//! 3. The test is integer arithmetic whose every value is bounded (products of
//!    two coordinates below `2^28`, of four below `2^58`): `i32` on the GPU
//!    (with `u32` pairs for the 64-bit products) and `i32`/`i64` here, exact
//!    on both, so the answer is the same.
//!
//! No float operation of the decision can be fused: the only float operations
//! are a subtraction, a multiplication by a power of two and a floor (no
//! multiply feeds an add). The lattice moves each point by less than one step
//! (`m / 2^13`, about 0.01 world units for a 50-unit sight line), so the
//! obstacle the sight line sees differs from the force's obstacle within a
//! band of [`ERODE`] + 1 steps of its surface: a sight line grazing a surface
//! within that band may be blocked or not, but both backends decide it alike.
//! The erosion makes an agent resting on a surface (where the obstacle pass's
//! clamp puts it) see freely along and away from it.
//!
//! What blocks: the open segment meets the eroded obstacle's interior on a
//! stretch of positive length (ball, box, convex polygon), or crosses a wall
//! (`segment`) properly, its ends strictly on both sides of the wall's line and
//! the wall's ends strictly on both sides of the segment's line (a sight line
//! that only touches a wall's end, or runs along it, is not blocked).

/// The lattice holds every query's coordinates below `2^LATTICE_BITS` in magnitude.
pub const LATTICE_BITS: u32 = 13;
/// Lattice steps by which an obstacle is eroded for the sight test.
pub const ERODE: i32 = 2;

use crate::obstacle::{ObstacleSet, BALL, BOX, SEGMENT};
use crate::space::Vector;

/// Whether an obstacle of `set` blocks the segment between `a` and `b`
/// (symmetric: the lattice's origin is the end first in the order of
/// [`first_end`]): the obstacles the index finds near that end within 1.25
/// times the segment's largest
/// component (the segment's bounding box with a margin, so that an obstacle
/// the index's rounding could add or leave out lies clear of the segment and
/// cannot change the answer), each tested by [`occluded_by`]. The WGSL twin is
/// `occluded` of shaders/sight.wgsl.
pub fn occluded<V: Vector>(set: &ObstacleSet, a: V, b: V) -> bool {
    let (a, b) = if first_end(a, b) { (a, b) } else { (b, a) };
    let (mut a3, mut b3, mut r) = ([0.0; 3], [0.0; 3], 0.0f32);
    for k in 0..V::DIM {
        (a3[k], b3[k]) = (a.component(k), b.component(k));
        r = r.max((b3[k] - a3[k]).abs());
    }
    let mut hit = false;
    set.near(a, r * 1.25, |k| {
        if !hit {
            let o = set.get(k);
            let verts = &set.verts[o.first as usize..(o.first + o.count) as usize];
            hit = occluded_by(o.kind, &o.a, &o.b, verts, &a3, &b3, V::DIM);
        }
    });
    hit
}

/// Whether `a` comes first of the two ends of a segment: the lower first
/// component, ties broken by the next (the same order as `sight_first` in
/// WGSL), so that a link's test is the same from both ends whatever the
/// agents' indices.
pub fn first_end<V: Vector>(a: V, b: V) -> bool {
    for k in 0..V::DIM {
        let (x, y) = (a.component(k), b.component(k));
        if x != y {
            return x < y;
        }
    }
    true
}

/// The power of two `s` with `m s < 2^13` for a magnitude `m >= 0`: from the
/// biased exponent `e` of `m`, `m < 2^(e - 126)`, so `s = 2^(139 - e)`
/// (exponents below 12 give `2^127`, so `s` stays a normal number).
pub fn lattice_scale(m: f32) -> f32 {
    let e = ((m.to_bits() >> 23) & 0xff).max(12);
    f32::from_bits((127 + 126 + LATTICE_BITS - e) << 23)
}

/// A point of the lattice (the third component 0 in the plane).
type L = [i32; 3];

/// `floor(x s)` of each of the first `dim` components of the difference `x - a`.
fn lattice(x: &[f32; 4], a: &[f32; 3], s: f32, dim: usize) -> L {
    let mut q = [0; 3];
    for k in 0..dim {
        q[k] = ((x[k] - a[k]) * s).floor() as i32;
    }
    q
}

/// The largest magnitude of `x - a` over the first `dim` components.
fn span(x: &[f32; 4], a: &[f32; 3], dim: usize, m: f32) -> f32 {
    let mut m = m;
    for k in 0..dim {
        m = m.max((x[k] - a[k]).abs());
    }
    m
}

fn dot(u: L, v: L) -> i64 {
    u[0] as i64 * v[0] as i64 + u[1] as i64 * v[1] as i64 + u[2] as i64 * v[2] as i64
}

fn sub(u: L, v: L) -> L {
    [u[0] - v[0], u[1] - v[1], u[2] - v[2]]
}

/// `(q - p) x (r - p)` in the plane.
fn orient(p: L, q: L, r: L) -> i64 {
    let (u, v) = (sub(q, p), sub(r, p));
    u[0] as i64 * v[1] as i64 - u[1] as i64 * v[0] as i64
}

/// The parameter interval `lower < t < upper` of the open segment `t d`,
/// `0 < t < 1`, as fractions `(num, den)` with `den > 0`, cut by half-spaces
/// `t den < num` (Cyrus-Beck, exact: fractions compare by cross products).
struct Clip {
    lower: (i64, i64),
    upper: (i64, i64),
    empty: bool,
}

impl Clip {
    fn new() -> Self {
        Clip { lower: (0, 1), upper: (1, 1), empty: false }
    }

    /// Keeps the `t` with `t den < num`.
    fn cut(&mut self, den: i64, num: i64) {
        if den > 0 {
            if num * self.upper.1 < self.upper.0 * den {
                self.upper = (num, den);
            }
        } else if den < 0 {
            if self.lower.0 * -den < -num * self.lower.1 {
                self.lower = (-num, -den);
            }
        } else if num <= 0 {
            self.empty = true;
        }
    }

    /// Whether a stretch of positive length is left.
    fn open(&self) -> bool {
        !self.empty && self.lower.0 * self.upper.1 < self.upper.0 * self.lower.1
    }
}

/// The lattice scale `s` of a query ([`lattice_scale`] of the largest
/// magnitude of its points relative to `a` and of a ball's radius); one
/// lattice step is `1 / s` world units.
pub fn query_scale(
    kind: u32,
    oa: &[f32; 4],
    ob: &[f32; 4],
    verts: &[[f32; 4]],
    a: &[f32; 3],
    b: &[f32; 3],
    dim: usize,
) -> f32 {
    let b4 = [b[0], b[1], b[2], 0.0];
    let m = span(&b4, a, dim, 0.0);
    let m = match kind {
        BALL => span(oa, a, dim, m).max(oa[3]),
        SEGMENT | BOX => span(ob, a, dim, span(oa, a, dim, m)),
        _ => verts.iter().fold(m, |m, v| span(v, a, dim, m)),
    };
    lattice_scale(m)
}

/// Whether the segment from `a` to `b` (the first `dim` components) is blocked
/// by the obstacle `kind` with points `oa`, `ob` (the flattened format's `a`
/// and `b`: a ball's centre with its radius in the fourth word, a box's
/// corners, a wall's ends) and, for a polygon, the vertices `verts` (module
/// docs: exact on a lattice, the same answer as the WGSL twin).
pub fn occluded_by(
    kind: u32,
    oa: &[f32; 4],
    ob: &[f32; 4],
    verts: &[[f32; 4]],
    a: &[f32; 3],
    b: &[f32; 3],
    dim: usize,
) -> bool {
    if kind > BOX {
        return false;
    }
    let s = query_scale(kind, oa, ob, verts, a, b, dim);
    let d = lattice(&[b[0], b[1], b[2], 0.0], a, s, dim);
    match kind {
        BALL => ball(d, lattice(oa, a, s, dim), (oa[3] * s).floor() as i32 - ERODE),
        SEGMENT => wall(d, lattice(oa, a, s, dim), lattice(ob, a, s, dim)),
        BOX => boxed(d, lattice(oa, a, s, dim), lattice(ob, a, s, dim), dim),
        _ => polygon(d, verts.len(), |k| lattice(&verts[k], a, s, dim)),
    }
}

/// Segment `0..d` against the open ball of centre `c`, radius `r` (lattice units).
fn ball(d: L, c: L, r: i32) -> bool {
    if r <= 0 {
        return false;
    }
    let r2 = r as i64 * r as i64;
    let e = sub(d, c);
    if dot(c, c) < r2 || dot(e, e) < r2 {
        return true;
    }
    // The foot of the centre on the line strictly inside the segment, and the
    // distance to the line below r: |c|^2 |d|^2 - (c.d)^2 < r^2 |d|^2.
    let (cd, dd) = (dot(c, d), dot(d, d));
    if cd <= 0 || cd >= dd {
        return false;
    }
    let (cc, cd, dd, r2) = (dot(c, c) as u64, cd as u64, dd as u64, r2 as u64);
    cc * dd < cd * cd + r2 * dd
}

/// Segment `0..d` crossing the wall `w0..w1` properly.
fn wall(d: L, w0: L, w1: L) -> bool {
    let z = [0; 3];
    let (o1, o2) = (orient(w0, w1, z).signum(), orient(w0, w1, d).signum());
    let (o3, o4) = (orient(z, d, w0).signum(), orient(z, d, w1).signum());
    o1 * o2 < 0 && o3 * o4 < 0
}

/// Segment `0..d` against the open box `lo..hi`, eroded.
fn boxed(d: L, lo: L, hi: L, dim: usize) -> bool {
    let mut clip = Clip::new();
    for k in 0..dim {
        clip.cut(d[k] as i64, (hi[k] - ERODE) as i64);
        clip.cut(-(d[k] as i64), -((lo[k] + ERODE) as i64));
    }
    clip.open()
}

/// Segment `0..d` against the open convex polygon of `n` lattice vertices
/// `v(k)`, each edge moved inward by `ERODE` times its normal's L1 norm (at
/// least `ERODE` steps).
fn polygon(d: L, n: usize, v: impl Fn(usize) -> L) -> bool {
    if n < 3 {
        return false;
    }
    // The doubled signed area (a fan from v(0)): the orientation.
    let v0 = v(0);
    let area: i64 = (1..n - 1).map(|k| orient(v0, v(k), v(k + 1))).sum();
    let o = area.signum();
    if o == 0 {
        return false;
    }
    let mut clip = Clip::new();
    for k in 0..n {
        let (p, q) = (v(k), v((k + 1) % n));
        let e = sub(q, p);
        // Outward normal (e.y, -e.x) for a counter-clockwise polygon.
        let nrm = [(e[1] as i64) * o, -(e[0] as i64) * o];
        let h = nrm[0] * p[0] as i64 + nrm[1] * p[1] as i64 - ERODE as i64 * (e[0].abs() as i64 + e[1].abs() as i64);
        clip.cut(nrm[0] * d[0] as i64 + nrm[1] * d[1] as i64, h);
    }
    clip.open()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lattice_scale_bounds_the_magnitude() {
        for m in [0.0f32, 1e-30, 0.3, 1.0, 1.5, 2.0, 49.99, 50.0, 1e4, 3e7] {
            let s = lattice_scale(m);
            assert!(s.is_normal(), "{m}");
            assert!(m * s < 8192.0, "{m}: {}", m * s);
            if m >= 1e-30 {
                assert!(m * s >= 4096.0 || m < 1e-30, "{m}: the lattice uses its bits");
            }
        }
    }
}
