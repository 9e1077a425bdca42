//! The CPU's dense cell tables (one per group, over the bounding box of the
//! cells the group occupies), their summed-area tables, and the two tables
//! made from one build for the step's queries: the flagged agents per cell
//! ([`Grid::index_flags`]) and the velocities and classes in the query order
//! ([`Grid::gather_agents`]). Both are [`Cache`]s: unreadable once stale.

use glam::Vec2;
use rayon::prelude::*;

use super::{cell_of, Grid, PAR_CHUNK};
use crate::space::{Cell, Clip, Vector};

/// A dense, row-major table of one group's cells over the bounding box of the
/// cells it occupies (x fastest, then y, then z). Each row of a query's box
/// (a run along x) is then one contiguous run of `sorted_id`/`sorted_pos`
/// (cells by column, agents by id: the query order), so a query reads no hash
/// table, filters nothing and skips empty cells for free. The hashed table
/// (`entries`, the GPU's layout) stays the reference and the fallback where
/// the box would be too large for the group's agents.
#[derive(Clone, Debug, Default)]
pub(super) struct Dense<C: Cell> {
    /// Lowest cell of the box.
    pub origin: C,
    /// Box extents in cells per axis (0 for an empty group).
    pub size: C,
    /// Start of each cell in the sorted arrays (cells + 1 entries, absolute indices).
    pub start: Vec<u32>,
    /// Summed-area table of the agent counts, `(w + 1) (h + 1) ..` entries:
    /// the entry at `(x, y, ..)` counts the agents in cells `[0, x) x [0, y) ..`
    /// of the box, so "is anyone in this box of cells" is `2^DIM` loads
    /// (`may_have`).
    pub sat: Vec<u32>,
}

impl<C: Cell> Dense<C> {
    /// The query box `lo..=hi` clipped to the box; None when they do not meet.
    #[inline]
    pub fn clip(&self, lo: C, hi: C) -> Option<Clip> {
        C::clip(lo, hi, self.origin, self.size)
    }

    /// Cells a table may hold for `n` agents: a few per agent, so the table
    /// costs at most about as much memory and prefix-sum time as the agents
    /// (in every dimension).
    fn max_cells(n: usize) -> i64 {
        4 * n as i64 + 4096
    }
}

/// The count over the clipped cells of a summed-area table `sat` of a box of extents `size`.
#[inline]
pub(super) fn rect_count<C: Cell>(sat: &[u32], size: C, c: Clip) -> u32 {
    C::sat_count(sat, size, c)
}

/// Velocities and classes of all agents in the order the queries read
/// positions: per group, the dense order where the group has a dense table,
/// id order otherwise (the hashed fallback reads by id).
#[derive(Clone, Debug, Default)]
pub struct Gathered<V = Vec2> {
    /// Velocities.
    pub vel: Vec<V>,
    /// Classes.
    pub class: Vec<u32>,
}

/// One group's part of the dense order: per agent its cell slot, and the
/// ids and positions sorted by cell (indices relative to the group's first agent).
pub(super) struct Sorted<'a, V> {
    /// Dense cell index of each agent.
    pub slot: &'a mut [u32],
    /// Agent ids in dense order.
    pub id: &'a mut [u32],
    /// Positions in dense order.
    pub pos: &'a mut [V],
}

/// Builds one group's dense table over agents `a..a + out.id.len()` (counting
/// sort by dense cell, stable by id); false when the box is too large for one.
pub(super) fn build_dense<V: Vector>(
    d: &mut Dense<V::Cell>,
    out: Sorted<'_, V>,
    pos: &[V],
    a: usize,
    inv: f32,
) -> bool {
    let b = a + out.id.len();
    let (mut lo, mut hi) = (V::Cell::MAX, V::Cell::MIN);
    for &p in &pos[a..b] {
        let c = cell_of(p, inv);
        lo = lo.min(c);
        hi = hi.max(c);
    }
    if a == b {
        (d.origin, d.size) = (V::Cell::default(), V::Cell::default());
        d.start.clear();
        d.start.push(a as u32);
        d.sat.clear();
        d.sat.push(0);
        return true;
    }
    let n_cells = V::Cell::box_cells(lo, hi);
    if n_cells > Dense::<V::Cell>::max_cells(b - a) {
        return false;
    }
    let n_cells = n_cells as usize;
    let size = V::Cell::box_size(lo, hi);
    (d.origin, d.size) = (lo, size);
    // Count (into start[c + 1]), prefix sum, then scatter in id order.
    d.start.clear();
    d.start.resize(n_cells + 1, 0);
    let slots = out.slot;
    for (s, &p) in slots.iter_mut().zip(&pos[a..b]) {
        *s = cell_of(p, inv).index_in(lo, size);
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
    // Summed-area table of the counts, from the starts.
    V::Cell::sat_from_starts(&mut d.sat, &d.start, size);
    true
}

impl<V: Vector> Grid<V> {
    /// Counts the flagged agents of group 0 (`flags[j] != 0`; agents past
    /// `flags` count as flagged) per cell for [`Grid::may_have_flagged`], until
    /// the next build or renumbering (the step calls it with the step's
    /// `sensed` flags before `propagate`). Without a dense table for group 0
    /// nothing is indexed and `may_have_flagged` answers "maybe".
    pub fn index_flags(&mut self, flags: &[u32]) {
        let Some(d) = self.dense[0].get() else {
            self.flag_sat.invalidate();
            return;
        };
        let ids = &self.sorted_id;
        self.flag_sat.rebuild(|sat| {
            // Count per cell over the sorted runs, then prefix, as in `build_dense`.
            V::Cell::sat_from_counts(sat, d.size, |c| {
                let run = &ids[d.start[c] as usize..d.start[c + 1] as usize];
                run.iter().map(|&j| (flags.get(j as usize).is_none_or(|&f| f != 0)) as u32).sum::<u32>()
            });
            true
        });
    }

    /// Copies velocities and classes (one per agent of the build) into the
    /// order the queries read positions, for [`Grid::for_each_near_batch`],
    /// until the next build or renumbering (the step calls it after building
    /// the grid; both change only after the forces). Arrays of another length
    /// than the build's agents leave nothing gathered.
    pub fn gather_agents(&mut self, vel: &[V], class: &[u32]) {
        let n = self.sorted_id.len();
        if vel.len() != n || class.len() != n {
            self.gathered.invalidate();
            return;
        }
        let n_def = self.n_defense;
        let dense_on = [self.dense[0].get().is_some(), self.dense[1].get().is_some()];
        let ids = &self.sorted_id;
        // Agent read at query position m: the dense order's id, or m itself.
        let source = |m: usize| if dense_on[(m >= n_def) as usize] { ids[m] as usize } else { m };
        self.gathered.rebuild(|g| {
            g.vel.resize(n, V::ZERO);
            g.class.resize(n, 0);
            g.vel.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(m, o)| *o = vel[source(m)]);
            g.class.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(m, o)| *o = class[source(m)]);
            true
        });
    }
}
