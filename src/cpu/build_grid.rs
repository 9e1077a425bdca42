//! Pass `build_grid`: a uniform grid over all agents, built by counting sort
//! (count per cell, exclusive prefix sum, scatter), stable by agent id within
//! a cell. Cells are unbounded (integer coordinates `floor(p / cell)`) and
//! hashed into a power-of-two table; a query filters each bucket by the exact
//! cell, so hash collisions never produce duplicates or false neighbours.
//!
//! Query order is fixed: cells by row (y) then column (x), agents by id within
//! a cell, so every sum over neighbours has one summation order.

use glam::{IVec2, Vec2};
use rayon::prelude::*;

use crate::rng::mix32;

/// Minimum agents per rayon task in the per-agent passes.
pub const PAR_CHUNK: usize = 1024;

/// Integer cell coordinates of a position.
#[inline]
pub fn cell_of(p: Vec2, inv_cell: f32) -> IVec2 {
    IVec2::new((p.x * inv_cell).floor() as i32, (p.y * inv_cell).floor() as i32)
}

/// Bucket of a cell in a table of `mask + 1` buckets.
#[inline]
pub fn bucket_of(c: IVec2, mask: u32) -> u32 {
    mix32((c.x as u32).wrapping_mul(0x8da6_b343) ^ (c.y as u32).wrapping_mul(0xd816_3841)) & mask
}

/// The neighbour grid and its counting-sort buffers (allocated once).
#[derive(Clone, Debug)]
pub struct Grid {
    /// Cell edge length.
    pub cell_size: f32,
    /// `1 / cell_size`.
    pub inv_cell: f32,
    /// Table size minus one (the table size is a power of two).
    pub mask: u32,
    /// Bucket of each agent (by id).
    pub agent_bucket: Vec<u32>,
    /// Start of each bucket in `sorted` (exclusive prefix sum; `mask + 2` entries).
    pub bucket_start: Vec<u32>,
    /// Agent ids sorted by bucket, by id within a bucket.
    pub sorted: Vec<u32>,
    /// Cell of `sorted[i]` (kept beside `sorted` for locality).
    pub sorted_cell: Vec<IVec2>,
    /// Agent positions in `sorted` order.
    pub sorted_pos: Vec<Vec2>,
    cursor: Vec<u32>,
}

impl Grid {
    /// A grid for `n` agents with cell edge `cell_size`.
    pub fn new(n: usize, cell_size: f32) -> Self {
        let buckets = (2 * n).max(64).next_power_of_two();
        Grid {
            cell_size,
            inv_cell: 1.0 / cell_size,
            mask: (buckets - 1) as u32,
            agent_bucket: vec![0; n],
            bucket_start: vec![0; buckets + 1],
            sorted: vec![0; n],
            sorted_cell: vec![IVec2::ZERO; n],
            sorted_pos: vec![Vec2::ZERO; n],
            cursor: vec![0; buckets],
        }
    }

    /// Calls `f(j, p_j)` for every agent `j` whose cell overlaps the square of
    /// half-side `radius` about `p` (a superset of the disk; callers test the
    /// distance). Order: cell rows, then columns, then agent id.
    #[inline]
    pub fn visit(&self, p: Vec2, radius: f32, mut f: impl FnMut(usize, Vec2)) {
        let lo = cell_of(p - Vec2::splat(radius), self.inv_cell);
        let hi = cell_of(p + Vec2::splat(radius), self.inv_cell);
        for cy in lo.y..=hi.y {
            for cx in lo.x..=hi.x {
                let c = IVec2::new(cx, cy);
                let b = bucket_of(c, self.mask) as usize;
                let (s, e) = (self.bucket_start[b] as usize, self.bucket_start[b + 1] as usize);
                for k in s..e {
                    if self.sorted_cell[k] == c {
                        f(self.sorted[k] as usize, self.sorted_pos[k]);
                    }
                }
            }
        }
    }
}

/// Builds the grid from positions: count, prefix sum, stable scatter.
pub fn build_grid(grid: &mut Grid, pos: &[Vec2]) {
    let (inv, mask) = (grid.inv_cell, grid.mask);
    // Per agent: its bucket.
    grid.agent_bucket
        .par_iter_mut()
        .with_min_len(PAR_CHUNK)
        .zip(pos.par_iter())
        .for_each(|(b, &p)| *b = bucket_of(cell_of(p, inv), mask));
    // Count.
    grid.cursor.iter_mut().for_each(|c| *c = 0);
    for &b in &grid.agent_bucket {
        grid.cursor[b as usize] += 1;
    }
    // Exclusive prefix sum.
    let mut acc = 0u32;
    for (b, c) in grid.cursor.iter_mut().enumerate() {
        grid.bucket_start[b] = acc;
        acc += *c;
        *c = grid.bucket_start[b];
    }
    let nb = grid.cursor.len();
    grid.bucket_start[nb] = acc;
    // Scatter in id order: stable within a bucket.
    for (i, &b) in grid.agent_bucket.iter().enumerate() {
        let slot = grid.cursor[b as usize] as usize;
        grid.cursor[b as usize] += 1;
        grid.sorted[slot] = i as u32;
        grid.sorted_cell[slot] = cell_of(pos[i], inv);
        grid.sorted_pos[slot] = pos[i];
    }
}
