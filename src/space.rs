//! The model's space, generic over its dimension: [`Vector`] is what the
//! model's formulas need of a vector (the arithmetic, the dot product and the
//! length), implemented for the planar `glam::Vec2` that every backend runs
//! today and for `glam::Vec3A` (the 16-byte 3-D vector, the layout of WGSL's
//! `vec3<f32>` in a storage array), on which the model in three dimensions
//! is to be built.
//!
//! Functions written over `V: Vector` are monomorphised: the 2-D instance is
//! the same code as one written over `Vec2`, operation for operation, so the
//! results are bit for bit those of the planar code (the shipped scenarios'
//! outputs do not move). Where the model is planar by nature (the tangent
//! `r_hat` rotated by 90 degrees, azimuth bins), the function stays on `Vec2`
//! and says so.
//!
//! The neighbour grid's cells per dimension (the associated [`Vector::Cell`],
//! their buckets and box arithmetic) are in `cell.rs`, the grid table's
//! element ([`Vector::Entry`]) in `entry.rs`.

mod cell;
mod entry;
pub mod near;

pub use cell::{floor_i32, morton, morton3, Cell, Clip, CELL_CLAMP};
pub use entry::{Entry, GridEntry, GridEntry3};

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

use glam::{IVec2, IVec3, Vec2, Vec3A};

use cell::cell_coord;

/// A vector of the model's space (2-D or 3-D, `f32` components).
pub trait Vector:
    Copy
    + Default
    + PartialEq
    + Debug
    + Send
    + Sync
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<f32, Output = Self>
    + Div<f32, Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + 'static
{
    /// Number of components.
    const DIM: usize;
    /// The zero vector.
    const ZERO: Self;
    /// Every component `v`.
    fn splat(v: f32) -> Self;
    /// The dot product.
    fn dot(self, other: Self) -> f32;
    /// `|self|^2`.
    fn length_squared(self) -> f32;
    /// `|self|`.
    fn length(self) -> f32;
    /// Component `i` (`i < DIM`).
    fn component(self, i: usize) -> f32;
    /// Whether every component is finite.
    fn is_finite(self) -> bool;
    /// The vector of the first `DIM` values of `c` (`c.len() >= DIM`).
    fn from_slice(c: &[f32]) -> Self;
    /// `f` applied component by component to `self` and `other`.
    fn zip_map(self, other: Self, f: impl Fn(f32, f32) -> f32) -> Self;
    /// The grid's integer cell coordinates (`IVec2`, `IVec3`).
    type Cell: Cell;
    /// The grid table's element (the WGSL `GridEntry` of the dimension).
    type Entry: Entry<Self>;
    /// The cell of this position in a grid of cell edge `1 / inv_cell`:
    /// `floor(x inv_cell)` per component, clamped to [`CELL_CLAMP`] first
    /// (NaN to 0).
    fn cell_of(self, inv_cell: f32) -> Self::Cell;
    /// The cells `(lo, hi)` of the square (cube) of half-side `radius` about
    /// `self`: `(cell_of(self - splat(radius)), cell_of(self + splat(radius)))`,
    /// bit for bit (a query computes it once or twice per agent and pass; on
    /// x86-64 the planar box is four lanes of one SSE2 register and the box in
    /// space two, `cell.rs`).
    #[inline]
    fn cell_box(self, radius: f32, inv_cell: f32) -> (Self::Cell, Self::Cell) {
        ((self - Self::splat(radius)).cell_of(inv_cell), (self + Self::splat(radius)).cell_of(inv_cell))
    }
    /// The offsets `t` (in order) of the positions of `run` (at most
    /// [`near::KEEP`]) with `!((run[t] - p).length_squared() > max_d2)`, in
    /// `keep[..n]`; returns `n` ([`near::keep_near_scalar`], bit for bit; on
    /// x86-64 the planar filter runs four lanes wide).
    #[inline]
    fn keep_near(run: &[Self], p: Self, max_d2: f32, keep: &mut [u8; near::KEEP]) -> usize {
        near::keep_near_scalar(run, p, max_d2, keep)
    }
}

/// Implements [`Vector`] by glam's own methods, so that a generic formula
/// computes exactly what the concrete one did.
macro_rules! glam_vector {
    ($t:ty, $dim:expr, $cell:ty, $entry:ty, |$p:ident, $c:ident| $cell_of:expr $(, box: $cell_box:path)? $(, near: $near:path)?) => {
        impl Vector for $t {
            type Cell = $cell;
            type Entry = $entry;
            $(
                #[inline]
                fn cell_box(self, radius: f32, inv_cell: f32) -> ($cell, $cell) {
                    $cell_box(self, radius, inv_cell)
                }
            )?
            $(
                #[inline]
                fn keep_near(run: &[Self], p: Self, max_d2: f32, keep: &mut [u8; near::KEEP]) -> usize {
                    $near(run, p, max_d2, keep)
                }
            )?
            #[inline]
            fn cell_of(self, inv_cell: f32) -> $cell {
                let ($p, $c) = (self, |x: f32| cell_coord(x, inv_cell));
                $cell_of
            }
            const DIM: usize = $dim;
            const ZERO: Self = <$t>::ZERO;
            #[inline]
            fn splat(v: f32) -> Self {
                <$t>::splat(v)
            }
            #[inline]
            fn dot(self, other: Self) -> f32 {
                <$t>::dot(self, other)
            }
            #[inline]
            fn length_squared(self) -> f32 {
                <$t>::length_squared(self)
            }
            #[inline]
            fn length(self) -> f32 {
                <$t>::length(self)
            }
            #[inline]
            fn component(self, i: usize) -> f32 {
                self[i]
            }
            #[inline]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline]
            fn from_slice(c: &[f32]) -> Self {
                <$t>::from_slice(c)
            }
            #[inline]
            fn zip_map(self, other: Self, f: impl Fn(f32, f32) -> f32) -> Self {
                let mut out = self;
                for i in 0..$dim {
                    out[i] = f(self[i], other[i]);
                }
                out
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
glam_vector!(Vec2, 2, IVec2, GridEntry, |p, c| IVec2::new(c(p.x), c(p.y)), box: cell::cell_box_sse2, near: near::keep_near_sse2);
#[cfg(not(target_arch = "x86_64"))]
glam_vector!(Vec2, 2, IVec2, GridEntry, |p, c| IVec2::new(c(p.x), c(p.y)));
#[cfg(target_arch = "x86_64")]
glam_vector!(Vec3A, 3, IVec3, GridEntry3, |p, c| IVec3::new(c(p.x), c(p.y), c(p.z)), box: cell::cell_box3_sse2);
#[cfg(not(target_arch = "x86_64"))]
glam_vector!(Vec3A, 3, IVec3, GridEntry3, |p, c| IVec3::new(c(p.x), c(p.y), c(p.z)));

#[cfg(test)]
mod tests {
    use super::*;

    /// The box of cells (SSE2 on x86-64) is the two scalar `cell_of`s, bit for
    /// bit, at the edges (NaN, infinities, beyond the clamp, negative zero,
    /// integers and their neighbours, where the floor's correction acts) and
    /// at a million pseudo-random positions, radii and cell edges.
    #[test]
    fn the_box_of_cells_is_the_scalar_cells() {
        fn scalar<V: Vector>(p: V, r: f32, inv: f32) -> (V::Cell, V::Cell) {
            ((p - V::splat(r)).cell_of(inv), (p + V::splat(r)).cell_of(inv))
        }
        let edges = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            -0.5,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e30,
            -1e30,
            CELL_CLAMP,
            -CELL_CLAMP,
            16_777_217.0,
            -16_777_215.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1.0 - f32::EPSILON,
            -(1.0 - f32::EPSILON),
            13.2,
            -13.2,
        ];
        let mut n = 0;
        for &x in &edges {
            for &y in &edges {
                for (r, inv) in [(0.0, 1.0), (7.2, 1.0 / 13.2), (90.0, 1.0 / 13.2), (1.0, 1e-3), (f32::NAN, 1.0)] {
                    let p = Vec2::new(x, y);
                    assert_eq!(p.cell_box(r, inv), scalar(p, r, inv), "{p} {r} {inv}");
                    let q = Vec3A::new(y, -x, x);
                    assert_eq!(q.cell_box(r, inv), scalar(q, r, inv), "{q} {r} {inv}");
                    n += 1;
                }
            }
        }
        let mut s = 0x9e37_79b9u32;
        let mut next = || {
            s = crate::rng::mix32(s.wrapping_add(0x6d2b_79f5));
            s
        };
        for _ in 0..1_000_000 {
            // Positions over +-2^k for k up to 24, radii up to 128, cells from 1/64 to 64.
            let k = (next() % 25) as i32;
            let unit = |u: u32| (u as f32 / u32::MAX as f32) * 2.0 - 1.0;
            let p = Vec2::new(unit(next()), unit(next())) * 2f32.powi(k);
            let r = (next() % 1024) as f32 / 8.0;
            let inv = 2f32.powf(unit(next()) * 6.0);
            assert_eq!(p.cell_box(r, inv), scalar(p, r, inv), "{p} {r} {inv}");
            let q = Vec3A::new(p.x, p.y, unit(next()) * 100.0);
            assert_eq!(q.cell_box(r, inv), scalar(q, r, inv), "{q} {r} {inv}");
            n += 1;
        }
        assert_eq!(n, edges.len() * edges.len() * 5 + 1_000_000);
    }

    #[test]
    fn the_trait_is_glams_arithmetic() {
        let (a, b) = (Vec2::new(3.0, -4.0), Vec2::new(0.5, 2.0));
        assert_eq!(Vector::length(a), 5.0);
        assert_eq!(Vector::dot(a, b), 1.5 - 8.0);
        assert_eq!(<Vec2 as Vector>::DIM, 2);
        let c = Vec3A::new(2.0, 3.0, 6.0);
        assert_eq!(Vector::length(c), 7.0);
        assert_eq!(Vector::component(c, 2), 6.0);
        assert_eq!(<Vec3A as Vector>::DIM, 3);
        assert!(!Vector::is_finite(Vec3A::new(0.0, f32::NAN, 0.0)));
    }
}
