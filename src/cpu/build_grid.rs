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
//! a cell (in 3-D: by z, then y, then x), so every sum over neighbours has one
//! summation order.
//!
//! The grid is generic over the dimension's vector (`Grid<V: Vector = Vec2>`,
//! monomorphised): what differs per dimension (the cell type, its bucket and
//! coarse hash, the loops over a box of cells, the summed-area tables, the
//! table's entry layout) is `crate::space`'s [`Cell`] and [`Entry`]; every
//! loop here is written once. Only the 2-D instance runs a step today.
//!
//! The CPU queries read dense per-group tables instead where they fit
//! (`dense.rs`); the queries are in `query.rs`, the batched neighbour iterator
//! of the pair forces in `batch.rs`, the per-build caches in `cache.rs`, the
//! pair forces' neighbour lists with a skin in `nlist.rs`.

mod batch;
mod cache;
mod dense;
mod nlist;
mod query;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_3d;

pub use batch::{within, NearBatch, LANES};
pub use cache::Cache;
pub use dense::Gathered;
use dense::{build_dense, Dense, Sorted};
use nlist::Lists;
pub use nlist::{ById, ListStats};

use bytemuck::Pod;
use glam::Vec2;
use rayon::prelude::*;

use crate::buffers::Element;
use crate::space::Vector;
pub use crate::space::{floor_i32, morton, morton3, Cell, Entry, GridEntry, GridEntry3, CELL_CLAMP};
pub use crate::state::PAR_CHUNK;
use crate::state::{AgentSlices, ArrayVisitor};

/// Integer cell coordinates of a position (clamped, see [`CELL_CLAMP`]).
#[inline]
pub fn cell_of<V: Vector>(p: V, inv_cell: f32) -> V::Cell {
    p.cell_of(inv_cell)
}

/// Bucket of a cell of group `g` in a table of `mask + 1` buckets (Morton
/// order of the cell in the group's half of the table, [`Cell::bucket`]).
#[inline]
pub fn bucket_of<C: Cell>(c: C, g: u32, mask: u32) -> u32 {
    c.bucket(g, mask)
}

/// Bucket of a coarse cell of group `g` (a random hash: the coarse table only
/// counts agents, and collisions can only say "maybe" where the answer is no).
#[inline]
pub fn coarse_bucket_of<C: Cell>(c: C, g: u32, mask: u32) -> u32 {
    c.coarse_bucket(g, mask)
}

/// `!(d2 > max)`: the complement of a caller's `d2 > max` reject, which keeps
/// NaN (unlike `d2 <= max`).
#[inline]
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn not_beyond(d2: f32, max: f32) -> bool {
    !(d2 > max)
}

/// Group of agent `i`: 0 defense, 1 threat.
#[inline]
pub fn group_of(i: usize, n_defense: usize) -> u32 {
    (i >= n_defense) as u32
}

/// The neighbour grid and its counting-sort buffers (allocated once).
/// Generic over the dimension's vector `V` (`Vec2` by default; the 2-D
/// instance is the planar grid, operation for operation).
#[derive(Clone, Debug)]
pub struct Grid<V: Vector = Vec2> {
    /// Cell edge length.
    pub cell_size: f32,
    /// `1 / cell_size`.
    pub inv_cell: f32,
    /// Table size minus one (the table size is a power of two).
    pub mask: u32,
    /// Bucket of each agent (by id).
    pub agent_bucket: Vec<u32>,
    /// Start of each bucket in `entries` (exclusive prefix sum; `mask + 2` entries).
    pub bucket_start: Vec<u32>,
    /// Agents sorted by bucket, by id within a bucket.
    pub entries: Vec<V::Entry>,
    /// Counting-sort cursor per bucket.
    cursor: Vec<u32>,
    /// `1 / coarse cell edge` (0: no coarse table).
    pub coarse_inv: f32,
    /// Coarse table size minus one.
    pub coarse_mask: u32,
    /// Agents per (coarse cell, group) bucket: a quick "nobody of that group is
    /// near" for wide queries (detection).
    pub coarse: Vec<u32>,
    /// Defense agents of the current build (group 0 is `0..n_defense`).
    n_defense: usize,
    /// Dense cell index of each agent within its group's table (by id; kept
    /// through a renumbering where there are lists, which read it).
    agent_slot: Vec<u32>,
    /// Per group: the dense row-major cell table the CPU queries use, when
    /// the group's box fits one in the current build.
    dense: [Cache<Dense<V::Cell>>; 2],
    /// Agent ids in dense order: each group's agents by cell row, column, then
    /// id (group 0 in `0..n_defense`, group 1 after).
    sorted_id: Vec<u32>,
    /// Positions in the same order as `sorted_id`.
    sorted_pos: Vec<V>,
    /// Summed-area table of flagged group-0 agents per cell, made by
    /// [`Grid::index_flags`] for the current build.
    flag_sat: Cache<Vec<u32>>,
    /// Velocities and classes in the query order, made by
    /// [`Grid::gather_agents`] for the current build.
    gathered: Cache<Gathered<V>>,
    /// The pair forces' neighbour lists (none unless a skin is set,
    /// [`Grid::set_skin`]); checked against each build by [`Grid::refresh_lists`].
    lists: Lists<V>,
}

impl Grid {
    /// Buckets of the table for `n` agents: a power of two, at least 2n and 64
    /// (in every dimension).
    pub fn table_size(n: usize) -> usize {
        (2 * n).max(64).next_power_of_two()
    }

    /// Coarse table size for `n` agents (in every dimension).
    pub fn coarse_size(n: usize) -> usize {
        n.max(64).next_power_of_two()
    }
}

impl<V: Vector> Grid<V> {
    /// A grid for `n` agents with cell edge `cell_size`.
    pub fn new(n: usize, cell_size: f32) -> Self {
        let buckets = Grid::table_size(n);
        Grid {
            cell_size,
            inv_cell: 1.0 / cell_size,
            mask: (buckets - 1) as u32,
            agent_bucket: vec![0; n],
            bucket_start: vec![0; buckets + 1],
            entries: vec![V::Entry::default(); n],
            cursor: vec![0; buckets],
            coarse_inv: 0.0,
            coarse_mask: 0,
            coarse: Vec::new(),
            n_defense: 0,
            agent_slot: vec![0; n],
            dense: [Cache::default(), Cache::default()],
            sorted_id: vec![0; n],
            sorted_pos: vec![V::ZERO; n],
            flag_sat: Cache::default(),
            gathered: Cache::default(),
            lists: Lists::default(),
        }
    }

    /// A grid with a coarse occupancy table of cell edge `coarse_cell`.
    pub fn with_coarse(n: usize, cell_size: f32, coarse_cell: f32) -> Self {
        let mut g = Self::new(n, cell_size);
        let size = Grid::coarse_size(n);
        g.coarse_inv = 1.0 / coarse_cell;
        g.coarse_mask = (size - 1) as u32;
        g.coarse = vec![0; size];
        g
    }

    /// Marks every table made from the current build stale.
    fn invalidate_caches(&mut self) {
        self.flag_sat.invalidate();
        self.gathered.invalidate();
        self.lists.stale();
    }

    /// Renumbers the agents in grid order (new id `k` for the agent of
    /// `entries[k]`): the entries' and the dense order's ids follow, so the
    /// grid stays valid; the tables made from the build are stale. The caller
    /// permutes its per-agent arrays with [`Grid::gather_in_order`] first.
    pub fn renumber(&mut self) {
        // New id of old id `e.id` is `k` (`cursor`, the counting sort's, is
        // free scratch here; the tables themselves are unchanged).
        let n = self.entries.len();
        for (k, e) in self.entries.iter().enumerate() {
            self.cursor[e.id() as usize] = k as u32;
        }
        let new_of_old = &self.cursor[..n];
        // The lists follow (checked again at the next refresh all the same),
        // and so do the agents' dense slots, which order the lists.
        let entries = &self.entries;
        if self.lists.skin.is_some() {
            self.lists.remap(new_of_old, |k| entries[k].id() as usize);
            let slots = &mut self.lists.slot_scratch;
            slots.clear();
            slots.extend(entries.iter().map(|e| self.agent_slot[e.id() as usize]));
            std::mem::swap(&mut self.agent_slot, slots);
        }
        for (k, e) in self.entries.iter_mut().enumerate() {
            e.set_id(k as u32);
        }
        for j in self.sorted_id.iter_mut() {
            *j = new_of_old[*j as usize];
        }
        self.invalidate_caches();
    }

    /// Permutes one per-agent array into grid order (`v[k]` becomes the old
    /// `v[entries[k].id]`), before [`Grid::renumber`]. `scratch` is reused.
    pub fn gather_in_order<T: Pod>(&self, v: &mut [T], scratch: &mut Vec<u8>) {
        scratch.clear();
        scratch.extend_from_slice(bytemuck::cast_slice(v));
        let old: &[T] = bytemuck::cast_slice(scratch);
        for (k, e) in self.entries.iter().enumerate() {
            v[k] = old[e.id() as usize];
        }
    }
}

/// Renumbers the agents in grid order (the order of `grid.entries`, which
/// keeps the defense before the threats): applies the permutation to every
/// per-agent array of `a` and to the entries' ids, so the grid stays valid.
/// `scratch` is reused.
pub fn reorder_agents<V: Vector + Element>(grid: &mut Grid<V>, a: &mut AgentSlices<'_, V>, scratch: &mut Vec<u8>) {
    /// Every array of the table gathered in grid order.
    struct InOrder<'g, V: Vector> {
        grid: &'g Grid<V>,
        scratch: &'g mut Vec<u8>,
    }
    impl<V: Vector> ArrayVisitor for InOrder<'_, V> {
        fn visit<T: Pod>(&mut self, v: &mut [T]) {
            self.grid.gather_in_order(v, self.scratch);
        }
    }
    a.visit_arrays(&mut InOrder { grid, scratch });
    grid.renumber();
}

/// Builds the grid from positions (agents `0..n_defense` are group 0, the
/// rest group 1): count, prefix sum, stable scatter; both the dense tables the
/// CPU queries and the hashed table (`entries`, the GPU's layout).
pub fn build_grid<V: Vector>(grid: &mut Grid<V>, pos: &[V], n_defense: usize) {
    build_grid_with(grid, pos, n_defense, true);
}

/// [`build_grid`]; with `hashed` false the hashed table is built only where a
/// group has no dense table (the queries then never read it). A step needs it
/// when it renumbers the agents (in the hashed order, as the GPU does) or
/// records a trace.
pub fn build_grid_with<V: Vector>(grid: &mut Grid<V>, pos: &[V], n_defense: usize, hashed: bool) {
    grid.invalidate_caches();
    let n_def = n_defense.min(pos.len());
    grid.n_defense = n_def;
    // The two groups' tables touch disjoint parts of the arrays: one thread each.
    let inv = grid.inv_cell;
    let [d0, d1] = &mut grid.dense;
    let (slot0, slot1) = grid.agent_slot.split_at_mut(n_def);
    let (id0, id1) = grid.sorted_id.split_at_mut(n_def);
    let (pos0, pos1) = grid.sorted_pos.split_at_mut(n_def);
    rayon::join(
        || d0.rebuild(|d| build_dense(d, Sorted { slot: slot0, id: id0, pos: pos0 }, pos, 0, inv)),
        || d1.rebuild(|d| build_dense(d, Sorted { slot: slot1, id: id1, pos: pos1 }, pos, n_def, inv)),
    );
    // Coarse occupancy: only `may_have` on a group without a dense table reads it.
    let all_dense = grid.dense[0].get().is_some() && grid.dense[1].get().is_some();
    if !grid.coarse.is_empty() && !all_dense {
        grid.coarse.iter_mut().for_each(|c| *c = 0);
        for (i, &p) in pos.iter().enumerate() {
            let b = coarse_bucket_of(cell_of(p, grid.coarse_inv), group_of(i, n_defense), grid.coarse_mask);
            grid.coarse[b as usize] += 1;
        }
    }
    if hashed || !all_dense {
        build_hashed(grid, pos, n_defense);
    }
}

/// The hashed table: bucket per agent, count, prefix sum, stable scatter.
fn build_hashed<V: Vector>(grid: &mut Grid<V>, pos: &[V], n_defense: usize) {
    let (inv, mask) = (grid.inv_cell, grid.mask);
    // Per agent: its bucket.
    grid.agent_bucket
        .par_iter_mut()
        .with_min_len(PAR_CHUNK)
        .zip(pos.par_iter())
        .enumerate()
        .for_each(|(i, (b, &p))| *b = bucket_of(cell_of(p, inv), group_of(i, n_defense), mask));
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
        grid.entries[slot] = V::Entry::new(i as u32, group_of(i, n_defense), cell_of(pos[i], inv), pos[i]);
    }
}
