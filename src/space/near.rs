//! The distance filter of the grid's dense visits (`Grid::visit_near` and the
//! batched force queries): which of a run of up to [`KEEP`] candidate
//! positions lie within `sqrt(max_d2)` of a point, as their offsets in run
//! order. The scalar form is [`keep_near_scalar`]; on x86-64 the planar one
//! tests four candidates per SSE2 instruction (the same subtraction, products
//! and sum per lane as `(p_j - p).length_squared()`, and the same
//! `!(d2 > max)` test, so the same offsets bit for bit: a test), and packs
//! the kept offsets through a table instead of a store per candidate.

use crate::space::Vector;

/// The most candidates one call filters (offsets fit a byte).
pub const KEEP: usize = 16;

/// The offsets `t` (in order) of the positions `run[t]` with
/// `!((run[t] - p).length_squared() > max_d2)` (NaN kept, as a caller's
/// `d2 > max` reject keeps it) written to `keep[..n]`; returns `n`.
#[inline]
pub fn keep_near_scalar<V: Vector>(run: &[V], p: V, max_d2: f32, keep: &mut [u8; KEEP]) -> usize {
    debug_assert!(run.len() <= KEEP);
    let mut n = 0;
    for (t, &pj) in run.iter().enumerate() {
        keep[n] = t as u8;
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let kept = !((pj - p).length_squared() > max_d2);
        n += kept as usize;
    }
    n
}

/// For each 4-bit mask of kept lanes, the kept lanes' offsets packed in the
/// low bytes (in order), and how many there are.
#[cfg(target_arch = "x86_64")]
const PACK: ([u32; 16], [u8; 16]) = {
    let (mut packed, mut count) = ([0u32; 16], [0u8; 16]);
    let mut m = 0;
    while m < 16 {
        let (mut v, mut n, mut lane) = (0u32, 0u32, 0u32);
        while lane < 4 {
            if (m >> lane) & 1 == 1 {
                v |= lane << (8 * n);
                n += 1;
            }
            lane += 1;
        }
        packed[m] = v;
        count[m] = n as u8;
        m += 1;
    }
    (packed, count)
};

/// [`keep_near_scalar`] of planar positions, four lanes at a time (SSE2).
#[cfg(target_arch = "x86_64")]
#[inline]
#[allow(unused_unsafe)] // the SSE2 intrinsics are safe from Rust 1.87 on, unsafe before (MSRV 1.85)
pub fn keep_near_sse2(run: &[glam::Vec2], p: glam::Vec2, max_d2: f32, keep: &mut [u8; KEEP]) -> usize {
    use std::arch::x86_64::*;
    assert!(run.len() <= KEEP);
    let (mut n, mut k) = (0usize, 0usize);
    // SAFETY: SSE2 is part of the x86-64 baseline. The loads read the eight
    // floats of `run[k..k + 4]` (glam's `Vec2` is `repr(C)` { x, y }, and
    // `k + 4 <= run.len()`); each store writes `keep[n..n + 4]`, within the
    // array since `n <= k` and `k + 4 <= run.len() <= KEEP`.
    unsafe {
        let (px, py, max) = (_mm_set1_ps(p.x), _mm_set1_ps(p.y), _mm_set1_ps(max_d2));
        while k + 4 <= run.len() {
            let at = run.as_ptr().add(k).cast::<f32>();
            let (a, b) = (_mm_loadu_ps(at), _mm_loadu_ps(at.add(4)));
            // (x0 y0 x1 y1), (x2 y2 x3 y3) -> (x0 x1 x2 x3), (y0 y1 y2 y3).
            let xs = _mm_shuffle_ps::<0b10_00_10_00>(a, b);
            let ys = _mm_shuffle_ps::<0b11_01_11_01>(a, b);
            let (dx, dy) = (_mm_sub_ps(xs, px), _mm_sub_ps(ys, py));
            let d2 = _mm_add_ps(_mm_mul_ps(dx, dx), _mm_mul_ps(dy, dy));
            let m = _mm_movemask_ps(_mm_cmpngt_ps(d2, max)) as usize;
            let offsets = PACK.0[m] + 0x0101_0101 * k as u32;
            keep[n..n + 4].copy_from_slice(&offsets.to_le_bytes());
            n += PACK.1[m] as usize;
            k += 4;
        }
    }
    let mut rest = [0u8; KEEP];
    let tail = keep_near_scalar(&run[k..], p, max_d2, &mut rest);
    for &t in &rest[..tail] {
        keep[n] = k as u8 + t;
        n += 1;
    }
    n
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use glam::{Vec2, Vec3A};

    /// The planar filter keeps the scalar one's offsets for every run length,
    /// at the edge of the radius (d2 equal to max, one ulp either side), with
    /// NaN and infinite positions, and at 200 000 pseudo-random runs.
    #[test]
    fn the_lanes_keep_the_scalar_offsets() {
        let mut s = 0x2545_f491u32;
        let mut next = || {
            s = crate::rng::mix32(s.wrapping_add(0x6d2b_79f5));
            s
        };
        let specials = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 1e30];
        for case in 0..200_000 {
            let len = case % (KEEP + 1);
            let p = Vec2::new((next() % 2000) as f32 / 7.0 - 140.0, (next() % 2000) as f32 / 9.0 - 110.0);
            let max_d2 = (next() % 400) as f32 / 3.0;
            let run: Vec<Vec2> = (0..len)
                .map(|_| {
                    let u = next();
                    match u % 16 {
                        0 => Vec2::new(specials[(u >> 8) as usize % 6], p.y),
                        // Exactly at the radius along x, and one ulp either side.
                        1 => Vec2::new(p.x + max_d2.sqrt(), p.y),
                        2 => Vec2::new(f32::from_bits((p.x + max_d2.sqrt()).to_bits() + 1), p.y),
                        3 => Vec2::new(p.x, f32::from_bits((p.y - max_d2.sqrt()).to_bits().saturating_sub(1))),
                        _ => p + Vec2::new((u % 41) as f32 - 20.0, ((u >> 6) % 41) as f32 / 1.5 - 13.0),
                    }
                })
                .collect();
            let (mut a, mut b) = ([0u8; KEEP], [0u8; KEEP]);
            let na = keep_near_scalar(&run, p, max_d2, &mut a);
            let nb = keep_near_sse2(&run, p, max_d2, &mut b);
            assert_eq!(a[..na], b[..nb], "{run:?} about {p} within {max_d2}");
        }
        // The generic entry point in 3-D is the scalar filter.
        let run = [Vec3A::new(1.0, 0.0, 0.0), Vec3A::new(3.0, 0.0, 0.0), Vec3A::new(0.0, 0.0, 1.9)];
        let mut k = [0u8; KEEP];
        let n = Vector::keep_near(&run, Vec3A::ZERO, 4.0, &mut k);
        assert_eq!(k[..n], [0, 2]);
    }
}
