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

pub use crate::state::PAR_CHUNK;

/// Cell coordinates are clamped to `[-CELL_CLAMP, CELL_CLAMP]` (2^30) before
/// the conversion, on both backends (`cell_at` in `shaders/common.wgsl`), so
/// that a position at infinity gives a cell whose neighbour `c + 1` still
/// exists: loops over cells always end (NaN goes to cell 0 on the CPU, to a
/// finite cell on a GPU). Finite states of any real scenario lie far inside.
pub const CELL_CLAMP: f32 = 1_073_741_824.0;

/// Integer cell coordinates of a position (clamped, see [`CELL_CLAMP`]).
#[inline]
pub fn cell_of(p: Vec2, inv_cell: f32) -> IVec2 {
    let c = |x: f32| floor_i32((x * inv_cell).clamp(-CELL_CLAMP, CELL_CLAMP));
    IVec2::new(c(p.x), c(p.y))
}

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
    /// Dense cell index of each agent within its group's table (by id).
    agent_slot: Vec<u32>,
    /// Per group: the dense row-major cell table the CPU queries use.
    dense: [Dense; 2],
    /// Agent ids in dense order: each group's agents by cell row, column, then
    /// id (group 0 in `0..n_defense`, group 1 after).
    sorted_id: Vec<u32>,
    /// Positions in the same order as `sorted_id`.
    sorted_pos: Vec<Vec2>,
    /// Summed-area table of flagged group-0 agents per cell, made by
    /// [`Grid::index_flags`] (invalid again after every build or renumbering).
    flag_sat: Vec<u32>,
    /// Whether `flag_sat` describes the current build.
    flags_indexed: bool,
    /// Velocities and classes in the dense order, made by [`Grid::gather_agents`]
    /// (invalid again after every build or renumbering).
    gathered_vel: Vec<Vec2>,
    gathered_class: Vec<u32>,
    /// Whether the gathered copies describe the current build.
    gathered: bool,
}

/// A dense, row-major table of one group's cells over the bounding box of the
/// cells it occupies. Each row of a query's square is then one contiguous run
/// of `sorted_id`/`sorted_pos` (cells by column, agents by id: the query order),
/// so a query reads no hash table, filters nothing and skips empty cells for
/// free. The hashed table (`entries`, the GPU's layout) stays the reference and
/// the fallback where the box would be too large for the group's agents.
#[derive(Clone, Debug, Default)]
struct Dense {
    /// Whether the table is in use for this step.
    on: bool,
    /// Lowest cell of the box.
    x0: i32,
    y0: i32,
    /// Box size in cells (0 by 0 for an empty group).
    w: i32,
    h: i32,
    /// Start of each cell in the sorted arrays (`w h + 1` entries, absolute indices).
    start: Vec<u32>,
    /// Summed-area table of the agent counts, `(w + 1) (h + 1)` entries:
    /// `sat[y (w + 1) + x]` counts the agents in cells `[0, x) x [0, y)` of the box,
    /// so "is anyone in this rectangle of cells" is four loads (`may_have`).
    sat: Vec<u32>,
}

impl Dense {
    /// The query square of `lo..=hi` clipped to the box, as box-relative
    /// (x range, y range) with `xa <= xb`, `ya <= yb`; None when they do not meet.
    /// i64: no overflow at saturated cells.
    #[inline]
    fn clip(&self, lo: IVec2, hi: IVec2) -> Option<(i64, i64, i64, i64)> {
        let xa = (lo.x as i64 - self.x0 as i64).max(0);
        let xb = (hi.x as i64 - self.x0 as i64).min(self.w as i64 - 1);
        let ya = (lo.y as i64 - self.y0 as i64).max(0);
        let yb = (hi.y as i64 - self.y0 as i64).min(self.h as i64 - 1);
        (xa <= xb && ya <= yb).then_some((xa, xb, ya, yb))
    }

    /// Cells a table may hold for `n` agents: a few per agent, so the table
    /// costs at most about as much memory and prefix-sum time as the agents.
    fn max_cells(n: usize) -> i64 {
        4 * n as i64 + 4096
    }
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
            agent_slot: vec![0; n],
            dense: [Dense::default(), Dense::default()],
            sorted_id: vec![0; n],
            sorted_pos: vec![Vec2::ZERO; n],
            flag_sat: Vec::new(),
            flags_indexed: false,
            gathered_vel: Vec::new(),
            gathered_class: Vec::new(),
            gathered: false,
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
        if group <= 1 && self.dense[group as usize].on {
            // Exact for the cells the query visits (finer than the coarse
            // table, no hash collisions): a count over a rectangle of cells.
            let d = &self.dense[group as usize];
            let lo = cell_of(p - Vec2::splat(radius), self.inv_cell);
            let hi = cell_of(p + Vec2::splat(radius), self.inv_cell);
            let Some((xa, xb, ya, yb)) = d.clip(lo, hi) else {
                return false;
            };
            let w1 = d.w as i64 + 1;
            let at = |x: i64, y: i64| d.sat[(y * w1 + x) as usize];
            let n =
                at(xb + 1, yb + 1).wrapping_sub(at(xa, yb + 1)).wrapping_sub(at(xb + 1, ya)).wrapping_add(at(xa, ya));
            return n > 0;
        }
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

    /// False when no defense (group 0) agent flagged in the last
    /// [`Grid::index_flags`] lies in the cells that `visit(p, radius, 0, ..)`
    /// reads; true when one may (and always true when nothing was indexed
    /// since the last build, or without a dense table).
    #[inline]
    pub fn may_have_flagged(&self, p: Vec2, radius: f32) -> bool {
        let d = &self.dense[0];
        if !d.on || !self.flags_indexed {
            return true;
        }
        let lo = cell_of(p - Vec2::splat(radius), self.inv_cell);
        let hi = cell_of(p + Vec2::splat(radius), self.inv_cell);
        let Some((xa, xb, ya, yb)) = d.clip(lo, hi) else {
            return false;
        };
        let w1 = d.w as i64 + 1;
        let at = |x: i64, y: i64| self.flag_sat[(y * w1 + x) as usize];
        at(xb + 1, yb + 1).wrapping_sub(at(xa, yb + 1)).wrapping_sub(at(xb + 1, ya)).wrapping_add(at(xa, ya)) > 0
    }

    /// Counts the flagged agents of group 0 (`flags[j] != 0`) per cell for
    /// [`Grid::may_have_flagged`], until the next build or renumbering (the
    /// step calls it with the step's `sensed` flags before `propagate`).
    pub fn index_flags(&mut self, flags: &[u32]) {
        let d = &self.dense[0];
        self.flags_indexed = d.on;
        if !d.on {
            return;
        }
        // Count per cell over the sorted runs, then prefix in 2-D, as in `build_dense`.
        let (w, h) = (d.w as usize, d.h as usize);
        self.flag_sat.clear();
        self.flag_sat.resize((w + 1) * (h + 1), 0);
        for y in 0..h {
            let mut acc = 0u32;
            for x in 0..w {
                let c = y * w + x;
                let run = &self.sorted_id[d.start[c] as usize..d.start[c + 1] as usize];
                acc += run.iter().map(|&j| (flags.get(j as usize).is_none_or(|&f| f != 0)) as u32).sum::<u32>();
                self.flag_sat[(y + 1) * (w + 1) + x + 1] = self.flag_sat[y * (w + 1) + x + 1] + acc;
            }
        }
    }

    /// Copies velocities and classes into the dense order for
    /// [`Grid::visit_near_vc`], until the next build or renumbering (the step
    /// calls it after building the grid; both change only after the forces).
    pub fn gather_agents(&mut self, vel: &[Vec2], class: &[u32]) {
        self.gathered = vel.len() == self.sorted_id.len() && class.len() == vel.len();
        if !self.gathered {
            return;
        }
        self.gathered_vel.resize(vel.len(), Vec2::ZERO);
        self.gathered_class.resize(vel.len(), 0);
        let ids = &self.sorted_id;
        self.gathered_vel
            .par_iter_mut()
            .with_min_len(PAR_CHUNK)
            .zip(ids.par_iter())
            .for_each(|(o, &j)| *o = vel[j as usize]);
        self.gathered_class
            .par_iter_mut()
            .with_min_len(PAR_CHUNK)
            .zip(ids.par_iter())
            .for_each(|(o, &j)| *o = class[j as usize]);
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
        if group > 1 {
            return false;
        }
        let d = &self.dense[group as usize];
        if d.on {
            // The query square clipped to the group's box; every row is one
            // run of the sorted arrays.
            let Some((xa, xb, ya, yb)) = d.clip(lo, hi) else {
                return false;
            };
            let w = d.w as i64;
            for cy in ya..=yb {
                let row = cy * w;
                let s = d.start[(row + xa) as usize] as usize;
                let e = d.start[(row + xb + 1) as usize] as usize;
                for (&j, &pj) in self.sorted_id[s..e].iter().zip(&self.sorted_pos[s..e]) {
                    if f(j as usize, pj) {
                        return true;
                    }
                }
            }
            return false;
        }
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

    /// [`Grid::visit`] that skips the agents `j` with `|p_j - p|^2 > max_d2`
    /// (exactly the agents a caller's own `(p_j - p).length_squared() > max_d2`
    /// reject would skip; NaN distances are kept, as such a test keeps them).
    /// Same order as `visit` for the others. On the dense table the test runs
    /// branch-free over blocks of a row and only the survivors reach `f`: the
    /// reject of a typical query (two thirds of the candidates) costs no
    /// mispredicted branch.
    #[inline]
    pub fn visit_near(&self, p: Vec2, radius: f32, max_d2: f32, group: u32, mut f: impl FnMut(usize, Vec2)) {
        if group > 1 {
            return;
        }
        if !self.dense[group as usize].on {
            self.visit(p, radius, group, |j, pj| {
                if not_beyond((pj - p).length_squared(), max_d2) {
                    f(j, pj);
                }
            });
            return;
        }
        self.dense_near(p, radius, max_d2, group, |m| f(self.sorted_id[m] as usize, self.sorted_pos[m]));
    }

    /// [`Grid::visit_near`] that also passes `vel[j]` and `class[j]` (`(vel, class)`):
    /// `f(j, p_j, v_j, class_j)`. On the dense table they are read from the
    /// copies in the table's order that [`Grid::gather_agents`] made after the
    /// build, next to the positions, instead of from wherever agent `j` lives in
    /// `vel` and `class` (one cache miss each at large N between renumberings);
    /// the caller passes the same arrays it gathered. Without copies (or a
    /// dense table) the arrays are read directly.
    #[inline]
    pub(crate) fn visit_near_vc(
        &self,
        p: Vec2,
        radius: f32,
        max_d2: f32,
        group: u32,
        (vel, class): (&[Vec2], &[u32]),
        mut f: impl FnMut(usize, Vec2, Vec2, u32),
    ) {
        if group > 1 || !self.dense[group as usize].on || !self.gathered {
            self.visit_near(p, radius, max_d2, group, |j, pj| f(j, pj, vel[j], class[j]));
            return;
        }
        self.dense_near(p, radius, max_d2, group, |m| {
            f(self.sorted_id[m] as usize, self.sorted_pos[m], self.gathered_vel[m], self.gathered_class[m])
        });
    }

    /// The dense-order indices `m` of the agents of `group` (whose dense table
    /// is on) in the query's cells with `|p_m - p|^2 <= max_d2`, in visit order:
    /// each row of the query square is one run, tested branch-free in blocks,
    /// and only the survivors reach `f`.
    #[inline]
    fn dense_near(&self, p: Vec2, radius: f32, max_d2: f32, group: u32, mut f: impl FnMut(usize)) {
        let d = &self.dense[group as usize];
        let lo = cell_of(p - Vec2::splat(radius), self.inv_cell);
        let hi = cell_of(p + Vec2::splat(radius), self.inv_cell);
        let Some((xa, xb, ya, yb)) = d.clip(lo, hi) else {
            return;
        };
        const BLOCK: usize = 16;
        let mut keep = [0u8; BLOCK];
        let w = d.w as i64;
        for cy in ya..=yb {
            let row = cy * w;
            let mut s = d.start[(row + xa) as usize] as usize;
            let e = d.start[(row + xb + 1) as usize] as usize;
            while s < e {
                let b = (e - s).min(BLOCK);
                let mut n = 0;
                for (t, &pj) in self.sorted_pos[s..s + b].iter().enumerate() {
                    keep[n] = t as u8;
                    n += not_beyond((pj - p).length_squared(), max_d2) as usize;
                }
                for &t in &keep[..n] {
                    f(s + t as usize);
                }
                s += b;
            }
        }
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
    // The dense order's ids follow the renumbering: new id of old id `e.id` is `k`
    // (`agent_slot` is free scratch here; the tables themselves are unchanged).
    for (k, e) in grid.entries.iter_mut().enumerate() {
        grid.agent_slot[e.id as usize] = k as u32;
        e.id = k as u32;
    }
    for j in grid.sorted_id.iter_mut() {
        *j = grid.agent_slot[*j as usize];
    }
    grid.flags_indexed = false;
    grid.gathered = false;
}

/// Builds the grid from positions (agents `0..n_defense` are group 0, the
/// rest group 1): count, prefix sum, stable scatter; both the dense tables the
/// CPU queries and the hashed table (`entries`, the GPU's layout).
pub fn build_grid(grid: &mut Grid, pos: &[Vec2], n_defense: usize) {
    build_grid_with(grid, pos, n_defense, true);
}

/// [`build_grid`]; with `hashed` false the hashed table is built only where a
/// group has no dense table (the queries then never read it). A step needs it
/// when it renumbers the agents (in the hashed order, as the GPU does) or
/// records a trace.
pub fn build_grid_with(grid: &mut Grid, pos: &[Vec2], n_defense: usize, hashed: bool) {
    grid.flags_indexed = false;
    grid.gathered = false;
    let n_def = n_defense.min(pos.len());
    // The two groups' tables touch disjoint parts of the arrays: one thread each.
    let inv = grid.inv_cell;
    let [d0, d1] = &mut grid.dense;
    let (slot0, slot1) = grid.agent_slot.split_at_mut(n_def);
    let (id0, id1) = grid.sorted_id.split_at_mut(n_def);
    let (pos0, pos1) = grid.sorted_pos.split_at_mut(n_def);
    rayon::join(
        || build_dense(d0, Sorted { slot: slot0, id: id0, pos: pos0 }, pos, 0, inv),
        || build_dense(d1, Sorted { slot: slot1, id: id1, pos: pos1 }, pos, n_def, inv),
    );
    // Coarse occupancy: only `may_have` on a group without a dense table reads it.
    let all_dense = grid.dense[0].on && grid.dense[1].on;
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
fn build_hashed(grid: &mut Grid, pos: &[Vec2], n_defense: usize) {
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
        grid.entries[slot] =
            GridEntry { id: i as u32, group: group_of(i, n_defense), cell: cell_of(pos[i], inv), pos: pos[i] };
    }
}

/// One group's part of the dense order: per agent its cell slot, and the
/// ids and positions sorted by cell (indices relative to the group's first agent).
struct Sorted<'a> {
    slot: &'a mut [u32],
    id: &'a mut [u32],
    pos: &'a mut [Vec2],
}

/// Builds one group's dense table over agents `a..a + out.id.len()` (counting sort by dense
/// cell, stable by id), or turns it off when the box is too large.
fn build_dense(d: &mut Dense, out: Sorted<'_>, pos: &[Vec2], a: usize, inv: f32) {
    let b = a + out.id.len();
    let (mut lo, mut hi) = (IVec2::MAX, IVec2::MIN);
    for &p in &pos[a..b] {
        let c = cell_of(p, inv);
        lo = lo.min(c);
        hi = hi.max(c);
    }
    if a == b {
        d.on = true;
        (d.x0, d.y0, d.w, d.h) = (0, 0, 0, 0);
        d.start.clear();
        d.start.push(a as u32);
        d.sat.clear();
        d.sat.push(0);
        return;
    }
    let (w, h) = (hi.x as i64 - lo.x as i64 + 1, hi.y as i64 - lo.y as i64 + 1);
    // Saturating: a box of 2^31 x 2^31 cells (agents at opposite infinities) must not wrap.
    if w.saturating_mul(h) > Dense::max_cells(b - a) {
        d.on = false;
        return;
    }
    let n_cells = (w * h) as usize;
    d.on = true;
    (d.x0, d.y0, d.w, d.h) = (lo.x, lo.y, w as i32, h as i32);
    // Count (into start[c + 1]), prefix sum, then scatter in id order.
    d.start.clear();
    d.start.resize(n_cells + 1, 0);
    let slots = out.slot;
    for (s, &p) in slots.iter_mut().zip(&pos[a..b]) {
        let c = cell_of(p, inv);
        *s = ((c.y - lo.y) as u32) * (w as u32) + (c.x - lo.x) as u32;
        d.start[*s as usize + 1] += 1;
    }
    d.start[0] = a as u32;
    for k in 0..n_cells {
        d.start[k + 1] += d.start[k];
    }
    for (i, &s) in slots.iter().enumerate() {
        let slot = d.start[s as usize] as usize;
        d.start[s as usize] += 1;
        out.id[slot - a] = (a + i) as u32;
        out.pos[slot - a] = pos[a + i];
    }
    // The scatter advanced each start to the next cell's: shift back by one.
    for k in (1..=n_cells).rev() {
        d.start[k] = d.start[k - 1];
    }
    d.start[0] = a as u32;
    // Summed-area table: row y + 1 is row y plus the prefix counts of cell row
    // y, which `start` already holds (`start[y w + x] - start[y w]`).
    let (w, h) = (w as usize, h as usize);
    d.sat.clear();
    d.sat.resize((w + 1) * (h + 1), 0);
    for y in 0..h {
        let (above, below) = d.sat[y * (w + 1)..(y + 2) * (w + 1)].split_at_mut(w + 1);
        let row = &d.start[y * w..=(y + 1) * w];
        for x in 0..=w {
            below[x] = above[x] + (row[x] - row[0]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every visit of a query, in order.
    fn visits(grid: &Grid, p: Vec2, r: f32, group: u32) -> Vec<(usize, Vec2)> {
        let mut v = Vec::new();
        grid.visit(p, r, group, |j, pj| v.push((j, pj)));
        v
    }

    /// The dense tables visit exactly the agents of the hashed table, in the
    /// same order, for both groups, before and after a renumbering.
    #[test]
    fn dense_visits_equal_hashed_visits() {
        let mut seed = 12345u32;
        let mut rnd = || {
            seed = mix32(seed.wrapping_add(0x9e37_79b9));
            seed as f32 / u32::MAX as f32
        };
        for case in 0..40 {
            let n = 1 + (rnd() * 600.0) as usize;
            let n_def = (rnd() * n as f32) as usize;
            let cell = 0.5 + rnd() * 20.0;
            let span = cell * (1.0 + rnd() * 60.0);
            let mut pos: Vec<Vec2> =
                (0..n).map(|_| Vec2::new((rnd() - 0.5) * span, (rnd() - 0.3) * span * 0.5)).collect();
            // Coincident agents, agents on cell borders, and (some cases) a far
            // outlier that makes a group's box too large for its table.
            pos[n / 2] = pos[0];
            pos[n - 1] = Vec2::new(cell * 3.0, -cell * 2.0);
            if case % 5 == 4 {
                pos[n / 3] = Vec2::new(1e7, -3e6);
            }
            let mut grid = Grid::new(n, cell);
            build_grid(&mut grid, &pos, n_def);
            if case % 5 != 4 && n_def > 0 && n_def < n {
                assert!(grid.dense[0].on && grid.dense[1].on, "case {case}");
            }
            let mut agents = crate::state::Agents {
                n_defense: n_def,
                pos: pos.clone(),
                vel: vec![Vec2::ZERO; n],
                class: vec![0; n],
                alert: vec![0; n],
                barrier: vec![0; n],
                orig_id: (0..n as u32).collect(),
            };
            for round in 0..2 {
                // Flags on some agents (none in a few cases): may_have_flagged
                // says "no" exactly when the visit finds no flagged agent.
                let flags: Vec<u32> =
                    (0..n).map(|j| (case % 3 != 0 && mix32(j as u32 ^ case) % 17 == 0) as u32).collect();
                grid.index_flags(&flags);
                for k in (0..n).step_by(3) {
                    for r in [cell * 0.3, cell, cell * 2.5] {
                        let p = agents.pos[k];
                        let any = grid.visit_until(p, r, 0, |j, _| flags[j] != 0);
                        assert_eq!(grid.may_have_flagged(p, r), any || !grid.dense[0].on, "case {case} agent {k}");
                    }
                }
                for k in (0..n).step_by(7) {
                    for r in [cell * 0.3, cell, cell * 2.5, 90.0] {
                        for g in 0..3 {
                            let p = agents.pos[k] + Vec2::new(0.25 * cell, -0.1 * cell) * (g as f32);
                            let got = visits(&grid, p, r, g);
                            let on = [grid.dense[0].on, grid.dense[1].on];
                            grid.dense[0].on = false;
                            grid.dense[1].on = false;
                            let want = visits(&grid, p, r, g);
                            [grid.dense[0].on, grid.dense[1].on] = on;
                            assert_eq!(got, want, "case {case} round {round} agent {k} r {r} group {g}");
                            let near: Vec<(usize, Vec2)> = got
                                .iter()
                                .copied()
                                .filter(|&(_, pj)| not_beyond((pj - p).length_squared(), r * r))
                                .collect();
                            let mut near_got = Vec::new();
                            grid.visit_near(p, r, r * r, g, |j, pj| near_got.push((j, pj)));
                            assert_eq!(near_got, near, "visit_near: case {case} agent {k} r {r} group {g}");
                            // may_have: true exactly when the visited cells hold someone.
                            if g <= 1 && grid.dense[g as usize].on {
                                assert_eq!(grid.may_have(p, r, g), !got.is_empty());
                            }
                        }
                    }
                }
                let mut scratch = Vec::new();
                reorder_agents(&mut grid, &mut agents.as_slices(), &mut scratch);
            }
        }
    }

    #[test]
    fn floor_i32_equals_floor_as_i32() {
        let specials = [
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.5,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            2147483648.0,
            -2147483648.0,
            -2147483904.0,
            16777217.0,
            -8388608.5,
            -8388609.0,
        ];
        for &x in &specials {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
        // Every 4099th bit pattern (covers all exponents and signs).
        for bits in (0..=u32::MAX).step_by(4099) {
            let x = f32::from_bits(bits);
            assert_eq!(floor_i32(x), x.floor() as i32, "{x} ({bits:#x})");
        }
    }
}
