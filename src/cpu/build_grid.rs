//! Pass `build_grid`: a uniform grid over all agents (both groups, each
//! queried separately), built by counting sort
//! (count per cell, exclusive prefix sum, scatter), stable by agent id within
//! a cell. Cells are unbounded (integer coordinates `floor(p / cell)`) and,
//! with the agent's group (defense 0, threat 1), hashed into a power-of-two
//! table: a query visits one group's agents only and filters each bucket by the
//! exact cell and group, so hash collisions never produce duplicates or false
//! neighbours.
//!
//! Query order is fixed: cells by row (y) then column (x), agents by id within
//! a cell, so every sum over neighbours has one summation order.

use bytemuck::{Pod, Zeroable};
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

/// Bucket of a cell of group `g` in a table of `mask + 1` buckets.
#[inline]
pub fn bucket_of(c: IVec2, g: u32, mask: u32) -> u32 {
    // Morton order of the cell (low 16 bits of each coordinate), so that nearby
    // cells have nearby buckets and a query reads few cache lines; each group
    // has its own half of the table, so a query of one group never scans the
    // other's agents.
    let half = mask >> 1;
    (morton(c.x as u32, c.y as u32) & half) | ((g & 1) * (half + 1))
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

/// Bucket of a coarse cell of group `g` (a random hash: the coarse table only
/// counts agents, and collisions can only say "maybe" where the answer is no).
#[inline]
pub fn coarse_bucket_of(c: IVec2, g: u32, mask: u32) -> u32 {
    mix32((c.x as u32).wrapping_mul(0x8da6_b343) ^ (c.y as u32).wrapping_mul(0xd816_3841) ^ g.wrapping_mul(0x9e37_79b9))
        & mask
}

/// Group of agent `i`: 0 defense, 1 threat.
#[inline]
pub fn group_of(i: usize, n_defense: usize) -> u32 {
    (i >= n_defense) as u32
}

/// One agent in cell order: its id, cell and position (the WGSL `GridEntry`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GridEntry {
    /// Agent id.
    pub id: u32,
    /// Group: 0 defense, 1 threat.
    pub group: u32,
    /// Integer cell coordinates.
    pub cell: IVec2,
    /// Position.
    pub pos: Vec2,
}
const _: () = assert!(std::mem::size_of::<GridEntry>() == 24);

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
    /// Agents sorted by bucket, by id within a bucket.
    pub entries: Vec<GridEntry>,
    cursor: Vec<u32>,
    /// `1 / coarse cell edge` (0: no coarse table).
    pub coarse_inv: f32,
    /// Coarse table size minus one.
    pub coarse_mask: u32,
    /// Agents per (coarse cell, group) bucket: a quick "nobody of that group is
    /// near" for wide queries (detection).
    pub coarse: Vec<u32>,
}

impl Grid {
    /// Buckets of the table for `n` agents: a power of two, at least 2n and 64.
    pub fn table_size(n: usize) -> usize {
        (2 * n).max(64).next_power_of_two()
    }

    /// A grid for `n` agents with cell edge `cell_size`.
    pub fn new(n: usize, cell_size: f32) -> Self {
        let buckets = Self::table_size(n);
        Grid {
            cell_size,
            inv_cell: 1.0 / cell_size,
            mask: (buckets - 1) as u32,
            agent_bucket: vec![0; n],
            bucket_start: vec![0; buckets + 1],
            entries: vec![GridEntry::default(); n],
            cursor: vec![0; buckets],
            coarse_inv: 0.0,
            coarse_mask: 0,
            coarse: Vec::new(),
        }
    }

    /// Coarse table size for `n` agents.
    pub fn coarse_size(n: usize) -> usize {
        n.max(64).next_power_of_two()
    }

    /// A grid with a coarse occupancy table of cell edge `coarse_cell`.
    pub fn with_coarse(n: usize, cell_size: f32, coarse_cell: f32) -> Self {
        let mut g = Self::new(n, cell_size);
        let size = Self::coarse_size(n);
        g.coarse_inv = 1.0 / coarse_cell;
        g.coarse_mask = (size - 1) as u32;
        g.coarse = vec![0; size];
        g
    }

    /// False when no agent of `group` can be within `radius` of `p` (by the
    /// coarse table); true when one may be (or without a coarse table).
    #[inline]
    pub fn may_have(&self, p: Vec2, radius: f32, group: u32) -> bool {
        if self.coarse.is_empty() {
            return true;
        }
        let lo = cell_of(p - Vec2::splat(radius), self.coarse_inv);
        let hi = cell_of(p + Vec2::splat(radius), self.coarse_inv);
        for cy in lo.y..=hi.y {
            for cx in lo.x..=hi.x {
                if self.coarse[coarse_bucket_of(IVec2::new(cx, cy), group, self.coarse_mask) as usize] > 0 {
                    return true;
                }
            }
        }
        false
    }

    /// Calls `f(j, p_j)` for every agent `j` of group `group` whose cell overlaps the square of
    /// half-side `radius` about `p` (a superset of the disk; callers test the
    /// distance). Order: cell rows, then columns, then agent id.
    #[inline]
    pub fn visit(&self, p: Vec2, radius: f32, group: u32, mut f: impl FnMut(usize, Vec2)) {
        self.visit_until(p, radius, group, |j, pj| {
            f(j, pj);
            false
        });
    }

    /// [`Grid::visit`] that stops as soon as `f` returns true; returns whether it did.
    #[inline]
    pub fn visit_until(&self, p: Vec2, radius: f32, group: u32, mut f: impl FnMut(usize, Vec2) -> bool) -> bool {
        let lo = cell_of(p - Vec2::splat(radius), self.inv_cell);
        let hi = cell_of(p + Vec2::splat(radius), self.inv_cell);
        for cy in lo.y..=hi.y {
            for cx in lo.x..=hi.x {
                let c = IVec2::new(cx, cy);
                let b = bucket_of(c, group, self.mask) as usize;
                let (s, e) = (self.bucket_start[b] as usize, self.bucket_start[b + 1] as usize);
                for e in &self.entries[s..e] {
                    if e.cell == c && e.group == group && f(e.id as usize, e.pos) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Renumbers the agents in grid order (the order of `grid.entries`, which
/// keeps the defense before the threats): applies the permutation to every
/// per-agent array of `a` and to the entries' ids, so the grid stays valid.
/// `scratch` is reused.
pub fn reorder_agents(grid: &mut Grid, a: &mut crate::state::AgentSlices<'_>, scratch: &mut Vec<u8>) {
    fn gather<T: Copy + bytemuck::Pod>(v: &mut [T], perm: &[GridEntry], scratch: &mut Vec<u8>) {
        scratch.clear();
        scratch.extend_from_slice(bytemuck::cast_slice(v));
        let old: &[T] = bytemuck::cast_slice(scratch);
        for (k, e) in perm.iter().enumerate() {
            v[k] = old[e.id as usize];
        }
    }
    gather(a.pos, &grid.entries, scratch);
    gather(a.vel, &grid.entries, scratch);
    gather(a.class, &grid.entries, scratch);
    gather(a.alert, &grid.entries, scratch);
    gather(a.barrier, &grid.entries, scratch);
    gather(a.orig_id, &grid.entries, scratch);
    for (k, e) in grid.entries.iter_mut().enumerate() {
        e.id = k as u32;
    }
}

/// Builds the grid from positions (agents `0..n_defense` are group 0, the
/// rest group 1): count, prefix sum, stable scatter.
pub fn build_grid(grid: &mut Grid, pos: &[Vec2], n_defense: usize) {
    let (inv, mask) = (grid.inv_cell, grid.mask);
    // Per agent: its bucket.
    grid.agent_bucket
        .par_iter_mut()
        .with_min_len(PAR_CHUNK)
        .zip(pos.par_iter())
        .enumerate()
        .for_each(|(i, (b, &p))| *b = bucket_of(cell_of(p, inv), group_of(i, n_defense), mask));
    // Coarse occupancy.
    if !grid.coarse.is_empty() {
        grid.coarse.iter_mut().for_each(|c| *c = 0);
        for (i, &p) in pos.iter().enumerate() {
            let b = coarse_bucket_of(cell_of(p, grid.coarse_inv), group_of(i, n_defense), grid.coarse_mask);
            grid.coarse[b as usize] += 1;
        }
    }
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
        grid.entries[slot] =
            GridEntry { id: i as u32, group: group_of(i, n_defense), cell: cell_of(pos[i], inv), pos: pos[i] };
    }
}
