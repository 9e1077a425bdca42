//! The CPU's dense cell tables (one per group, over the bounding box of the
//! cells the group occupies), their summed-area tables, and the two tables
//! made from one build for the step's queries: the flagged agents per cell
//! ([`Grid::index_flags`]) and the velocities and classes in the query order
//! ([`Grid::gather_agents`]). Both are [`Cache`]s: unreadable once stale.

use glam::{IVec2, Vec2};
use rayon::prelude::*;

use super::{cell_of, Grid, PAR_CHUNK};

/// A dense, row-major table of one group's cells over the bounding box of the
/// cells it occupies. Each row of a query's square is then one contiguous run
/// of `sorted_id`/`sorted_pos` (cells by column, agents by id: the query order),
/// so a query reads no hash table, filters nothing and skips empty cells for
/// free. The hashed table (`entries`, the GPU's layout) stays the reference and
/// the fallback where the box would be too large for the group's agents.
#[derive(Clone, Debug, Default)]
pub(super) struct Dense {
    /// Lowest cell of the box, x.
    pub x0: i32,
    /// Lowest cell of the box, y.
    pub y0: i32,
    /// Box width in cells (0 for an empty group).
    pub w: i32,
    /// Box height in cells (0 for an empty group).
    pub h: i32,
    /// Start of each cell in the sorted arrays (`w h + 1` entries, absolute indices).
    pub start: Vec<u32>,
    /// Summed-area table of the agent counts, `(w + 1) (h + 1)` entries:
    /// `sat[y (w + 1) + x]` counts the agents in cells `[0, x) x [0, y)` of the box,
    /// so "is anyone in this rectangle of cells" is four loads (`may_have`).
    pub sat: Vec<u32>,
}

/// A query square clipped to a dense box: box-relative cells `xa..=xb`, `ya..=yb`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Clip {
    /// First column.
    pub xa: i64,
    /// Last column.
    pub xb: i64,
    /// First row.
    pub ya: i64,
    /// Last row.
    pub yb: i64,
}

impl Dense {
    /// The query square of `lo..=hi` clipped to the box; None when they do not
    /// meet. i64: no overflow at saturated cells.
    #[inline]
    pub fn clip(&self, lo: IVec2, hi: IVec2) -> Option<Clip> {
        let xa = (lo.x as i64 - self.x0 as i64).max(0);
        let xb = (hi.x as i64 - self.x0 as i64).min(self.w as i64 - 1);
        let ya = (lo.y as i64 - self.y0 as i64).max(0);
        let yb = (hi.y as i64 - self.y0 as i64).min(self.h as i64 - 1);
        (xa <= xb && ya <= yb).then_some(Clip { xa, xb, ya, yb })
    }

    /// Cells a table may hold for `n` agents: a few per agent, so the table
    /// costs at most about as much memory and prefix-sum time as the agents.
    fn max_cells(n: usize) -> i64 {
        4 * n as i64 + 4096
    }
}

/// The count over the clipped cells of a summed-area table `sat` of a box `w` cells wide.
#[inline]
pub(super) fn rect_count(sat: &[u32], w: i32, c: Clip) -> u32 {
    let w1 = w as i64 + 1;
    let at = |x: i64, y: i64| sat[(y * w1 + x) as usize];
    at(c.xb + 1, c.yb + 1)
        .wrapping_sub(at(c.xa, c.yb + 1))
        .wrapping_sub(at(c.xb + 1, c.ya))
        .wrapping_add(at(c.xa, c.ya))
}

/// Velocities and classes of all agents in the order the queries read
/// positions: per group, the dense order where the group has a dense table,
/// id order otherwise (the hashed fallback reads by id).
#[derive(Clone, Debug, Default)]
pub struct Gathered {
    /// Velocities.
    pub vel: Vec<Vec2>,
    /// Classes.
    pub class: Vec<u32>,
}

/// One group's part of the dense order: per agent its cell slot, and the
/// ids and positions sorted by cell (indices relative to the group's first agent).
pub(super) struct Sorted<'a> {
    /// Dense cell index of each agent.
    pub slot: &'a mut [u32],
    /// Agent ids in dense order.
    pub id: &'a mut [u32],
    /// Positions in dense order.
    pub pos: &'a mut [Vec2],
}

/// Builds one group's dense table over agents `a..a + out.id.len()` (counting
/// sort by dense cell, stable by id); false when the box is too large for one.
pub(super) fn build_dense(d: &mut Dense, out: Sorted<'_>, pos: &[Vec2], a: usize, inv: f32) -> bool {
    let b = a + out.id.len();
    let (mut lo, mut hi) = (IVec2::MAX, IVec2::MIN);
    for &p in &pos[a..b] {
        let c = cell_of(p, inv);
        lo = lo.min(c);
        hi = hi.max(c);
    }
    if a == b {
        (d.x0, d.y0, d.w, d.h) = (0, 0, 0, 0);
        d.start.clear();
        d.start.push(a as u32);
        d.sat.clear();
        d.sat.push(0);
        return true;
    }
    let (w, h) = (hi.x as i64 - lo.x as i64 + 1, hi.y as i64 - lo.y as i64 + 1);
    // Saturating: a box of 2^31 x 2^31 cells (agents at opposite infinities) must not wrap.
    if w.saturating_mul(h) > Dense::max_cells(b - a) {
        return false;
    }
    let n_cells = (w * h) as usize;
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
    true
}

impl Grid {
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
            // Count per cell over the sorted runs, then prefix in 2-D, as in `build_dense`.
            let (w, h) = (d.w as usize, d.h as usize);
            sat.clear();
            sat.resize((w + 1) * (h + 1), 0);
            for y in 0..h {
                let mut acc = 0u32;
                for x in 0..w {
                    let c = y * w + x;
                    let run = &ids[d.start[c] as usize..d.start[c + 1] as usize];
                    acc += run.iter().map(|&j| (flags.get(j as usize).is_none_or(|&f| f != 0)) as u32).sum::<u32>();
                    sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + acc;
                }
            }
            true
        });
    }

    /// Copies velocities and classes (one per agent of the build) into the
    /// order the queries read positions, for [`Grid::for_each_near_batch`],
    /// until the next build or renumbering (the step calls it after building
    /// the grid; both change only after the forces). Arrays of another length
    /// than the build's agents leave nothing gathered.
    pub fn gather_agents(&mut self, vel: &[Vec2], class: &[u32]) {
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
            g.vel.resize(n, Vec2::ZERO);
            g.class.resize(n, 0);
            g.vel.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(m, o)| *o = vel[source(m)]);
            g.class.par_iter_mut().with_min_len(PAR_CHUNK).enumerate().for_each(|(m, o)| *o = class[source(m)]);
            true
        });
    }
}
