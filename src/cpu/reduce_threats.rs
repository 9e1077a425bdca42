//! Pass `reduce_threats`: the reductions that feed the threat analysis, of
//! fixed size whatever N. Counts are exact integers. Float sums use one fixed
//! summation tree, the same on every backend: blocks of [`REDUCE_WG`] values
//! (zero-padded) are summed by halving strides, and the block sums are summed
//! the same way, level by level, until one value remains. IEEE addition is
//! correctly rounded, so the CPU and the GPU get the same bits from the same
//! inputs, and the result never depends on the thread count.

use glam::Vec2;

use crate::params::{MAX_THREAT_GROUPS, OUTER, THREAT_CLASS};
use crate::space::Vector;

pub mod cluster;
pub mod sphere;

/// Values per block of the summation tree (the WGSL workgroup size of the reduction).
pub const REDUCE_WG: usize = 256;

/// First reduction: counts and the sum of perceived threat positions.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThreatSums<V: Vector = Vec2> {
    /// `N_p`: number of perceived threats.
    pub n_perceived: u32,
    /// Sum of the perceived threats' positions.
    pub sum_pos: V,
    /// Alerted defense agents.
    pub n_alerted: u32,
    /// Alerted defense agents of the outer class.
    pub n_alerted_outer: u32,
    /// Perceived threats of each threat group.
    pub group_perceived: [u32; MAX_THREAT_GROUPS],
}

/// Second reduction: spread of the perceived threats about their centre `p_c`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpreadSums {
    /// Sum of `|p_j - p_c|`.
    pub sum_dist: f32,
    /// Sum of `|p_j - p_c|^2`.
    pub sum_dist2: f32,
}

/// Sums one zero-padded block in place by halving strides; returns the sum
/// (of vectors, or of pairs of scalars held in a `Vec2`).
#[inline]
pub fn tree_block<T: Vector>(block: &mut [T; REDUCE_WG]) -> T {
    let mut s = REDUCE_WG / 2;
    while s > 0 {
        for t in 0..s {
            block[t] += block[t + s];
        }
        s /= 2;
    }
    block[0]
}

/// Number of blocks at each level of the tree over `n` values (the last level has one block).
pub fn tree_levels(n: usize) -> Vec<usize> {
    let mut levels = Vec::new();
    let mut m = n.max(1);
    loop {
        let blocks = m.div_ceil(REDUCE_WG);
        levels.push(blocks);
        if blocks == 1 {
            return levels;
        }
        m = blocks;
    }
}

/// The tree sum of `value(i)` for `i` in `0..n`. `scratch` is reused between calls.
pub fn tree_sum<T: Vector>(n: usize, value: impl Fn(usize) -> T, scratch: &mut Vec<T>) -> T {
    let mut block = [T::ZERO; REDUCE_WG];
    scratch.clear();
    for b in 0..n.max(1).div_ceil(REDUCE_WG) {
        for (t, slot) in block.iter_mut().enumerate() {
            let i = b * REDUCE_WG + t;
            *slot = if i < n { value(i) } else { T::ZERO };
        }
        scratch.push(tree_block(&mut block));
    }
    while scratch.len() > 1 {
        let m = scratch.len();
        let mut next = 0;
        for b in 0..m.div_ceil(REDUCE_WG) {
            for (t, slot) in block.iter_mut().enumerate() {
                let i = b * REDUCE_WG + t;
                *slot = if i < m { scratch[i] } else { T::ZERO };
            }
            scratch[next] = tree_block(&mut block);
            next += 1;
        }
        scratch.truncate(next);
    }
    scratch[0]
}

/// Value of agent `i` in the position sum: its position if it is a perceived threat.
#[inline]
pub fn threat_value<V: Vector>(i: usize, pos: &[V], sensed: &[u32], n_defense: usize) -> V {
    if i >= n_defense && sensed[i] != 0 {
        pos[i]
    } else {
        V::ZERO
    }
}

/// Value of agent `i` in the spread sums: `(d, d^2)` with `d = |p_i - p_c|` for a perceived threat
/// (a pair of scalars in a `Vec2`, in every dimension).
#[inline]
pub fn spread_value<V: Vector>(i: usize, pos: &[V], sensed: &[u32], n_defense: usize, p_c: V) -> Vec2 {
    if i >= n_defense && sensed[i] != 0 {
        let d = (pos[i] - p_c).length();
        Vec2::new(d, d * d)
    } else {
        Vec2::ZERO
    }
}

/// Counts and position sum over perceived threats (`sensed` of threats) and alerted defenders.
pub fn reduce_threats<V: Vector>(
    pos: &[V],
    class: &[u32],
    alert: &[u32],
    sensed: &[u32],
    n_defense: usize,
    scratch: &mut Vec<V>,
) -> ThreatSums<V> {
    let mut s = ThreatSums::default();
    for i in 0..n_defense {
        if alert[i] != 0 {
            s.n_alerted += 1;
            s.n_alerted_outer += (class[i] as usize == OUTER) as u32;
        }
    }
    for (&x, &c) in sensed[n_defense..].iter().zip(&class[n_defense..]) {
        if x != 0 {
            s.n_perceived += 1;
            s.group_perceived[(c - THREAT_CLASS) as usize] += 1;
        }
    }
    s.sum_pos = tree_sum(pos.len(), |i| threat_value(i, pos, sensed, n_defense), scratch);
    s
}

/// Distances of the perceived threats to `p_c`.
pub fn reduce_spread<V: Vector>(
    pos: &[V],
    sensed: &[u32],
    n_defense: usize,
    p_c: V,
    scratch: &mut Vec<Vec2>,
) -> SpreadSums {
    let v = tree_sum(pos.len(), |i| spread_value(i, pos, sensed, n_defense, p_c), scratch);
    SpreadSums { sum_dist: v.x, sum_dist2: v.y }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_levels_shrink_to_one_block() {
        assert_eq!(tree_levels(1), vec![1]);
        assert_eq!(tree_levels(256), vec![1]);
        assert_eq!(tree_levels(257), vec![2, 1]);
        assert_eq!(tree_levels(1_000_000), vec![3907, 16, 1]);
    }

    #[test]
    fn tree_sum_is_exact_on_integers_and_close_on_reals() {
        let mut scratch = Vec::new();
        // Integers below 2^24 add exactly in f32 in any order.
        let s = tree_sum(70_000, |i| Vec2::new(1.0, (i % 7) as f32), &mut scratch);
        assert_eq!(s, Vec2::new(70_000.0, (0..70_000).map(|i| (i % 7) as f32).sum()));
        // Reals: a pairwise tree has error ~ log2(n) ulp; 1e-6 relative is 16 ulp.
        let f = |i: usize| Vec2::splat(((i as f32) * 0.618_034).fract() + 0.1);
        let exact: f64 = (0..100_000).map(|i| f(i).x as f64).sum();
        let t = tree_sum(100_000, f, &mut scratch);
        assert!(((t.x as f64 - exact) / exact).abs() < 1e-6, "{} vs {exact}", t.x);
    }
}
