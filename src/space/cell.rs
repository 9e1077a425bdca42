//! The neighbour grid's integer cells per dimension: [`Cell`] is what the
//! grid (`cpu::build_grid`) needs of a cell coordinate (`IVec2` in 2-D,
//! `IVec3` in 3-D): the hashed table's bucket (Morton order) and the coarse
//! table's hash, the loop over a box of cells in the query order (z, then y,
//! then x), and the arithmetic of a dense row-major box (x fastest) with its
//! summed-area table (`2^DIM` corners per count).
//!
//! The 2-D implementations are the planar grid's own expressions, operation
//! for operation (the grid generic over the dimension compiles to the same
//! loops); the 3-D ones follow the same rules with one more axis.

use std::fmt::Debug;

use glam::{IVec2, IVec3};

use crate::rng::mix32;

/// Cell coordinates are clamped to `[-CELL_CLAMP, CELL_CLAMP]` (2^30) before
/// the conversion, on both backends (`cell_at` in `shaders/common.wgsl`), so
/// that a position at infinity gives a cell whose neighbour `c + 1` still
/// exists: loops over cells always end (NaN goes to cell 0 on the CPU, to a
/// finite cell on a GPU). Finite states of any real scenario lie far inside.
pub const CELL_CLAMP: f32 = 1_073_741_824.0;

/// `x.floor() as i32`, bit for bit (saturating, NaN to 0), without the libm
/// call that `floor` compiles to on baseline x86-64 (no SSE4.1 `roundss`): it
/// was 7 % of a step. Truncation toward zero is one too high exactly when
/// the truncated value exceeds `x` (negative non-integers); integers at or
/// beyond 2^24 are exact, so the comparison is exact too.
#[inline]
pub fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t.saturating_sub((t as f32 > x) as i32)
}

/// [`cell_coord`] of four lanes in one SSE2 register: each lane times
/// `inv_cell`, NaN to 0, clamped, truncated and then lowered by one where the
/// truncation rose above the value: the scalar function lane by lane (the
/// same IEEE product and conversions; `max`/`min` are `clamp` once NaN is
/// gone), so the same cells bit for bit (a test).
#[cfg(target_arch = "x86_64")]
#[inline]
#[allow(unused_unsafe)] // the SSE2 intrinsics are safe from Rust 1.87 on, unsafe before (MSRV 1.85)
fn cell_coords_sse2(x: std::arch::x86_64::__m128, inv_cell: f32) -> [i32; 4] {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86-64 baseline; no memory is accessed but
    // the local array the lanes are stored to.
    unsafe {
        let x = _mm_mul_ps(x, _mm_set1_ps(inv_cell));
        let x = _mm_and_ps(x, _mm_cmpord_ps(x, x));
        let x = _mm_min_ps(_mm_max_ps(x, _mm_set1_ps(-CELL_CLAMP)), _mm_set1_ps(CELL_CLAMP));
        let t = _mm_cvttps_epi32(x);
        let above = _mm_castps_si128(_mm_cmpgt_ps(_mm_cvtepi32_ps(t), x));
        let mut out = [0i32; 4];
        _mm_storeu_si128(out.as_mut_ptr().cast(), _mm_add_epi32(t, above));
        out
    }
}

/// The planar box of cells `(cell_of(p - r), cell_of(p + r))` in one SSE2
/// register: lanes `(p.x - r, p.y - r, p.x + r, p.y + r)` (the same IEEE
/// subtraction and addition), then [`cell_coords_sse2`].
#[cfg(target_arch = "x86_64")]
#[inline]
#[allow(unused_unsafe)] // as above
pub(super) fn cell_box_sse2(p: glam::Vec2, radius: f32, inv_cell: f32) -> (IVec2, IVec2) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86-64 baseline; register arithmetic only.
    let x = unsafe { _mm_add_ps(_mm_set_ps(p.y, p.x, p.y, p.x), _mm_set_ps(radius, radius, -radius, -radius)) };
    let c = cell_coords_sse2(x, inv_cell);
    (IVec2::new(c[0], c[1]), IVec2::new(c[2], c[3]))
}

/// The box of cells of a point in space: two registers of [`cell_coords_sse2`]
/// (lanes x, y, z and an unused fourth), `p - r` and `p + r`.
#[cfg(target_arch = "x86_64")]
#[inline]
#[allow(unused_unsafe)] // as above
pub(super) fn cell_box3_sse2(p: glam::Vec3A, radius: f32, inv_cell: f32) -> (IVec3, IVec3) {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86-64 baseline; register arithmetic only.
    let (lo, hi) = unsafe {
        let (v, r) = (_mm_set_ps(0.0, p.z, p.y, p.x), _mm_set1_ps(radius));
        (_mm_sub_ps(v, r), _mm_add_ps(v, r))
    };
    let (l, h) = (cell_coords_sse2(lo, inv_cell), cell_coords_sse2(hi, inv_cell));
    (IVec3::new(l[0], l[1], l[2]), IVec3::new(h[0], h[1], h[2]))
}

/// The cell coordinate of one component: `floor(x inv_cell)`, clamped.
#[inline]
pub(super) fn cell_coord(x: f32, inv_cell: f32) -> i32 {
    floor_i32((x * inv_cell).clamp(-CELL_CLAMP, CELL_CLAMP))
}

/// Spreads the low 16 bits of `x` to the even bit positions.
#[inline]
fn part1by1(x: u32) -> u32 {
    let mut x = x & 0x0000_ffff;
    x = (x | (x << 8)) & 0x00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333;
    (x | (x << 1)) & 0x5555_5555
}

/// Interleaves the low 16 bits of `x` (even bits) and `y` (odd bits).
#[inline]
pub fn morton(x: u32, y: u32) -> u32 {
    part1by1(x) | (part1by1(y) << 1)
}

/// Spreads the low 10 bits of `x` to every third bit position (0, 3, 6, ...).
#[inline]
fn part1by2(x: u32) -> u32 {
    let mut x = x & 0x0000_03ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// Interleaves the low 10 bits of `x` (bit 0), `y` (bit 1) and `z` (bit 2).
#[inline]
pub fn morton3(x: u32, y: u32, z: u32) -> u32 {
    part1by2(x) | (part1by2(y) << 1) | (part1by2(z) << 2)
}

/// A query box clipped to a dense box: the box-relative cells
/// `lo[a]..=hi[a]` along each axis `a` (x, y, z; 0 on the axes a dimension
/// lacks). i64: no overflow at saturated cells.
#[derive(Clone, Copy, Debug)]
pub struct Clip {
    /// First cell per axis.
    pub lo: [i64; 3],
    /// Last cell per axis.
    pub hi: [i64; 3],
}

/// Integer cell coordinates of the grid (`IVec2`, `IVec3`). A dense box is
/// given by its lowest cell `origin` and its extents `size` (cells per axis);
/// its cells are numbered row-major, x fastest, then y, then z, which is the
/// query order, so one row of a query (a run along x) is contiguous.
pub trait Cell: Copy + PartialEq + Default + Debug + Send + Sync + 'static {
    /// The highest cell (every component `i32::MAX`).
    const MAX: Self;
    /// The lowest cell (every component `i32::MIN`).
    const MIN: Self;
    /// The component-wise minimum.
    fn min(self, o: Self) -> Self;
    /// The component-wise maximum.
    fn max(self, o: Self) -> Self;
    /// Bucket of this cell of group `g` in a hashed table of `mask + 1`
    /// buckets: the Morton order of the cell in each group's half.
    fn bucket(self, g: u32, mask: u32) -> u32;
    /// Bucket of this coarse cell of group `g` in a coarse table of `mask + 1`.
    fn coarse_bucket(self, g: u32, mask: u32) -> u32;
    /// Calls `f` on every cell of `lo..=hi` in the query order (z, y, x)
    /// until it returns true; returns whether it did.
    fn any_in(lo: Self, hi: Self, f: impl FnMut(Self) -> bool) -> bool;
    /// Cells of the box `lo..=hi` (`lo <= hi`), saturating.
    fn box_cells(lo: Self, hi: Self) -> i64;
    /// The extents of the box `lo..=hi` (when [`Cell::box_cells`] fits an i32 each).
    fn box_size(lo: Self, hi: Self) -> Self;
    /// Index of this cell (inside the box) in the box `origin`, `size`.
    fn index_in(self, origin: Self, size: Self) -> u32;
    /// The query box `lo..=hi` clipped to the box `origin`, `size`; None when
    /// they do not meet.
    fn clip(lo: Self, hi: Self, origin: Self, size: Self) -> Option<Clip>;
    /// Calls `f(row)` for every row of `c` in the query order (z, then y),
    /// `row` being the index of the row's cell at x = 0 of the box, until `f`
    /// returns true; returns whether it did.
    fn rows_until(c: &Clip, size: Self, f: impl FnMut(i64) -> bool) -> bool;
    /// The count over the cells of `c` in the summed-area table `sat` of a box
    /// of extents `size` (`sat` at `x + (w + 1) (y + (h + 1) z)` counts the cells
    /// before `(x, y, z)` on every axis).
    fn sat_count(sat: &[u32], size: Self, c: Clip) -> u32;
    /// Fills `sat` with the summed-area table of a box of extents `size` whose
    /// cell `k` holds `start[k + 1] - start[k]` (the dense table's starts).
    fn sat_from_starts(sat: &mut Vec<u32>, start: &[u32], size: Self);
    /// Fills `sat` with the summed-area table of a box of extents `size`
    /// whose cell `k` holds `count(k)`, called in cell order.
    fn sat_from_counts(sat: &mut Vec<u32>, size: Self, count: impl FnMut(usize) -> u32);
}

impl Cell for IVec2 {
    const MAX: Self = IVec2::MAX;
    const MIN: Self = IVec2::MIN;
    #[inline]
    fn min(self, o: Self) -> Self {
        IVec2::min(self, o)
    }
    #[inline]
    fn max(self, o: Self) -> Self {
        IVec2::max(self, o)
    }
    #[inline]
    fn bucket(self, g: u32, mask: u32) -> u32 {
        // Morton order of the cell (low 16 bits of each coordinate), so that nearby
        // cells have nearby buckets and a query reads few cache lines; each group
        // has its own half of the table, so a query of one group never scans the
        // other's agents.
        let half = mask >> 1;
        (morton(self.x as u32, self.y as u32) & half) | ((g & 1) * (half + 1))
    }
    #[inline]
    fn coarse_bucket(self, g: u32, mask: u32) -> u32 {
        mix32(
            (self.x as u32).wrapping_mul(0x8da6_b343)
                ^ (self.y as u32).wrapping_mul(0xd816_3841)
                ^ g.wrapping_mul(0x9e37_79b9),
        ) & mask
    }
    #[inline]
    fn any_in(lo: Self, hi: Self, mut f: impl FnMut(Self) -> bool) -> bool {
        for cy in lo.y..=hi.y {
            for cx in lo.x..=hi.x {
                if f(IVec2::new(cx, cy)) {
                    return true;
                }
            }
        }
        false
    }
    #[inline]
    fn box_cells(lo: Self, hi: Self) -> i64 {
        let (w, h) = (hi.x as i64 - lo.x as i64 + 1, hi.y as i64 - lo.y as i64 + 1);
        // Saturating: a box of 2^31 x 2^31 cells (agents at opposite infinities) must not wrap.
        w.saturating_mul(h)
    }
    #[inline]
    fn box_size(lo: Self, hi: Self) -> Self {
        IVec2::new((hi.x as i64 - lo.x as i64 + 1) as i32, (hi.y as i64 - lo.y as i64 + 1) as i32)
    }
    #[inline]
    fn index_in(self, origin: Self, size: Self) -> u32 {
        ((self.y - origin.y) as u32) * (size.x as u32) + (self.x - origin.x) as u32
    }
    #[inline]
    fn clip(lo: Self, hi: Self, origin: Self, size: Self) -> Option<Clip> {
        let xa = (lo.x as i64 - origin.x as i64).max(0);
        let xb = (hi.x as i64 - origin.x as i64).min(size.x as i64 - 1);
        let ya = (lo.y as i64 - origin.y as i64).max(0);
        let yb = (hi.y as i64 - origin.y as i64).min(size.y as i64 - 1);
        (xa <= xb && ya <= yb).then_some(Clip { lo: [xa, ya, 0], hi: [xb, yb, 0] })
    }
    #[inline]
    fn rows_until(c: &Clip, size: Self, mut f: impl FnMut(i64) -> bool) -> bool {
        let w = size.x as i64;
        for cy in c.lo[1]..=c.hi[1] {
            if f(cy * w) {
                return true;
            }
        }
        false
    }
    #[inline]
    fn sat_count(sat: &[u32], size: Self, c: Clip) -> u32 {
        let ([xa, ya, _], [xb, yb, _]) = (c.lo, c.hi);
        let w1 = size.x as i64 + 1;
        let at = |x: i64, y: i64| sat[(y * w1 + x) as usize];
        at(xb + 1, yb + 1).wrapping_sub(at(xa, yb + 1)).wrapping_sub(at(xb + 1, ya)).wrapping_add(at(xa, ya))
    }
    fn sat_from_starts(sat: &mut Vec<u32>, start: &[u32], size: Self) {
        // Row y + 1 is row y plus the prefix counts of cell row y, which
        // `start` already holds (`start[y w + x] - start[y w]`).
        let (w, h) = (size.x as usize, size.y as usize);
        sat.clear();
        sat.resize((w + 1) * (h + 1), 0);
        for y in 0..h {
            let (above, below) = sat[y * (w + 1)..(y + 2) * (w + 1)].split_at_mut(w + 1);
            let row = &start[y * w..=(y + 1) * w];
            for x in 0..=w {
                below[x] = above[x] + (row[x] - row[0]);
            }
        }
    }
    fn sat_from_counts(sat: &mut Vec<u32>, size: Self, mut count: impl FnMut(usize) -> u32) {
        let (w, h) = (size.x as usize, size.y as usize);
        sat.clear();
        sat.resize((w + 1) * (h + 1), 0);
        for y in 0..h {
            let mut acc = 0u32;
            for x in 0..w {
                acc += count(y * w + x);
                sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + acc;
            }
        }
    }
}

impl Cell for IVec3 {
    const MAX: Self = IVec3::MAX;
    const MIN: Self = IVec3::MIN;
    #[inline]
    fn min(self, o: Self) -> Self {
        IVec3::min(self, o)
    }
    #[inline]
    fn max(self, o: Self) -> Self {
        IVec3::max(self, o)
    }
    #[inline]
    fn bucket(self, g: u32, mask: u32) -> u32 {
        // As in 2-D: Morton order (low 10 bits of each coordinate), one half per group.
        let half = mask >> 1;
        (morton3(self.x as u32, self.y as u32, self.z as u32) & half) | ((g & 1) * (half + 1))
    }
    #[inline]
    fn coarse_bucket(self, g: u32, mask: u32) -> u32 {
        mix32(
            (self.x as u32).wrapping_mul(0x8da6_b343)
                ^ (self.y as u32).wrapping_mul(0xd816_3841)
                ^ (self.z as u32).wrapping_mul(0xcb1a_b31f)
                ^ g.wrapping_mul(0x9e37_79b9),
        ) & mask
    }
    #[inline]
    fn any_in(lo: Self, hi: Self, mut f: impl FnMut(Self) -> bool) -> bool {
        for cz in lo.z..=hi.z {
            for cy in lo.y..=hi.y {
                for cx in lo.x..=hi.x {
                    if f(IVec3::new(cx, cy, cz)) {
                        return true;
                    }
                }
            }
        }
        false
    }
    #[inline]
    fn box_cells(lo: Self, hi: Self) -> i64 {
        let e = |a: i32, b: i32| b as i64 - a as i64 + 1;
        e(lo.x, hi.x).saturating_mul(e(lo.y, hi.y)).saturating_mul(e(lo.z, hi.z))
    }
    #[inline]
    fn box_size(lo: Self, hi: Self) -> Self {
        let e = |a: i32, b: i32| (b as i64 - a as i64 + 1) as i32;
        IVec3::new(e(lo.x, hi.x), e(lo.y, hi.y), e(lo.z, hi.z))
    }
    #[inline]
    fn index_in(self, origin: Self, size: Self) -> u32 {
        let (w, h) = (size.x as u32, size.y as u32);
        (((self.z - origin.z) as u32) * h + (self.y - origin.y) as u32) * w + (self.x - origin.x) as u32
    }
    #[inline]
    fn clip(lo: Self, hi: Self, origin: Self, size: Self) -> Option<Clip> {
        let a = |l: i32, o: i32| (l as i64 - o as i64).max(0);
        let b = |h: i32, o: i32, s: i32| (h as i64 - o as i64).min(s as i64 - 1);
        let c = Clip {
            lo: [a(lo.x, origin.x), a(lo.y, origin.y), a(lo.z, origin.z)],
            hi: [b(hi.x, origin.x, size.x), b(hi.y, origin.y, size.y), b(hi.z, origin.z, size.z)],
        };
        (c.lo[0] <= c.hi[0] && c.lo[1] <= c.hi[1] && c.lo[2] <= c.hi[2]).then_some(c)
    }
    #[inline]
    fn rows_until(c: &Clip, size: Self, mut f: impl FnMut(i64) -> bool) -> bool {
        let (w, h) = (size.x as i64, size.y as i64);
        for cz in c.lo[2]..=c.hi[2] {
            for cy in c.lo[1]..=c.hi[1] {
                if f((cz * h + cy) * w) {
                    return true;
                }
            }
        }
        false
    }
    #[inline]
    fn sat_count(sat: &[u32], size: Self, c: Clip) -> u32 {
        let ([xa, ya, za], [xb, yb, zb]) = (c.lo, c.hi);
        let (x1, y1, z1) = (xb + 1, yb + 1, zb + 1);
        let (w1, h1) = (size.x as i64 + 1, size.y as i64 + 1);
        let at = |x: i64, y: i64, z: i64| sat[((z * h1 + y) * w1 + x) as usize];
        // Inclusion-exclusion over the 8 corners (sign: the parity of the low
        // corners taken); wrapping, so the order of the terms does not matter.
        at(x1, y1, z1)
            .wrapping_sub(at(xa, y1, z1))
            .wrapping_sub(at(x1, ya, z1))
            .wrapping_sub(at(x1, y1, za))
            .wrapping_add(at(xa, ya, z1))
            .wrapping_add(at(xa, y1, za))
            .wrapping_add(at(x1, ya, za))
            .wrapping_sub(at(xa, ya, za))
    }
    fn sat_from_starts(sat: &mut Vec<u32>, start: &[u32], size: Self) {
        Self::sat_from_counts(sat, size, |k| start[k + 1] - start[k]);
    }
    fn sat_from_counts(sat: &mut Vec<u32>, size: Self, mut count: impl FnMut(usize) -> u32) {
        let (w, h, d) = (size.x as usize, size.y as usize, size.z as usize);
        let (w1, h1) = (w + 1, h + 1);
        sat.clear();
        sat.resize(w1 * h1 * (d + 1), 0);
        let at = |x: usize, y: usize, z: usize| (z * h1 + y) * w1 + x;
        for z in 0..d {
            for y in 0..h {
                // `acc`: the cells (0..=x, y, z) of the row.
                let mut acc = 0u32;
                for x in 0..w {
                    acc += count((z * h + y) * w + x);
                    // The plane below, plus this plane's rows before y, plus the row.
                    let (below, before, corner) =
                        (sat[at(x + 1, y + 1, z)], sat[at(x + 1, y, z + 1)], sat[at(x + 1, y, z)]);
                    sat[at(x + 1, y + 1, z + 1)] = below + (before - corner) + acc;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Morton interleaving: each coordinate's bit `k` lands at `DIM k + axis`.
    #[test]
    fn morton_interleaves_the_low_bits() {
        for (x, y, z) in
            [(0u32, 0u32, 0u32), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0x3ff, 0x155, 0x2aa), (0xffff_ffff, 7, 1 << 10)]
        {
            let (mut want2, mut want3) = (0u32, 0u32);
            for k in 0..16 {
                want2 |= ((x >> k) & 1) << (2 * k) | ((y >> k) & 1) << (2 * k + 1);
            }
            for k in 0..10 {
                want3 |= ((x >> k) & 1) << (3 * k) | ((y >> k) & 1) << (3 * k + 1) | ((z >> k) & 1) << (3 * k + 2);
            }
            assert_eq!(morton(x, y), want2, "{x:#x} {y:#x}");
            assert_eq!(morton3(x, y, z), want3, "{x:#x} {y:#x} {z:#x}");
        }
    }

    /// The 3-D summed-area table counts every sub-box exactly (against a
    /// direct sum over its cells), from starts and from counts alike.
    #[test]
    fn sat_3d_counts_every_box() {
        let size = IVec3::new(4, 3, 5);
        let n = (size.x * size.y * size.z) as usize;
        let counts: Vec<u32> = (0..n as u32).map(|k| mix32(k) % 4).collect();
        let mut start = vec![0u32; n + 1];
        for k in 0..n {
            start[k + 1] = start[k] + counts[k];
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        IVec3::sat_from_starts(&mut a, &start, size);
        IVec3::sat_from_counts(&mut b, size, |k| counts[k]);
        assert_eq!(a, b);
        let origin = IVec3::new(-2, 7, -9);
        for lo in 0..n {
            for hi in lo..n {
                let cell = |k: usize| origin + IVec3::new(k as i32 % 4, k as i32 / 4 % 3, k as i32 / 12);
                let (l, h) = (cell(lo).min(cell(hi)), cell(lo).max(cell(hi)));
                let c = IVec3::clip(l, h, origin, size).expect("inside the box");
                let mut want = 0;
                IVec3::any_in(l, h, |q| {
                    want += counts[q.index_in(origin, size) as usize];
                    false
                });
                assert_eq!(IVec3::sat_count(&a, size, c), want, "{l} {h}");
            }
        }
    }
}
