//! The grid's queries: occupancy tests (`may_have`, `may_have_flagged`) and
//! visits of one group's agents in the cells around a point, in the fixed
//! query order (cell rows, then columns, then agent id; in 3-D rows by z,
//! then y), on the dense table
//! of the group where there is one and on the hashed table otherwise.

use super::dense::{rect_count, Dense};
use super::{bucket_of, coarse_bucket_of, not_beyond, Grid};
use crate::space::near::KEEP;
use crate::space::{Cell, Entry, Vector};

impl<V: Vector> Grid<V> {
    /// The dense table of `group`, when it has one in the current build.
    #[inline]
    pub(super) fn dense_of(&self, group: u32) -> Option<&Dense<V::Cell>> {
        self.dense.get(group as usize).and_then(|d| d.get())
    }

    /// The cells `lo..=hi` of the square (cube) of half-side `radius` about `p`.
    #[inline]
    pub(super) fn square(&self, p: V, radius: f32) -> (V::Cell, V::Cell) {
        p.cell_box(radius, self.inv_cell)
    }

    /// False when no agent of `group` can be within `radius` of `p` (by the
    /// coarse table); true when one may be (or without a coarse table).
    #[inline]
    pub fn may_have(&self, p: V, radius: f32, group: u32) -> bool {
        if let Some(d) = self.dense_of(group) {
            // Exact for the cells the query visits (finer than the coarse
            // table, no hash collisions): a count over a box of cells.
            let (lo, hi) = self.square(p, radius);
            return d.clip(lo, hi).is_some_and(|c| rect_count(&d.sat, d.size, c) > 0);
        }
        if self.coarse.is_empty() {
            return true;
        }
        let (lo, hi) = p.cell_box(radius, self.coarse_inv);
        V::Cell::any_in(lo, hi, |c| self.coarse[coarse_bucket_of(c, group, self.coarse_mask) as usize] > 0)
    }

    /// False when no defense (group 0) agent flagged in the last
    /// [`Grid::index_flags`] lies in the cells that `visit(p, radius, 0, ..)`
    /// reads; true when one may (and always true when nothing was indexed
    /// since the last build, or without a dense table).
    #[inline]
    pub fn may_have_flagged(&self, p: V, radius: f32) -> bool {
        let (Some(d), Some(sat)) = (self.dense_of(0), self.flag_sat.get()) else {
            return true;
        };
        let (lo, hi) = self.square(p, radius);
        d.clip(lo, hi).is_some_and(|c| rect_count(sat, d.size, c) > 0)
    }

    /// Calls `f(j, p_j)` for every agent `j` of group `group` whose cell overlaps the square of
    /// half-side `radius` about `p` (a superset of the disk; callers test the
    /// distance). Order: cell rows, then columns, then agent id (in 3-D the
    /// cube of cells about `p`, rows by z then y).
    #[inline]
    pub fn visit(&self, p: V, radius: f32, group: u32, mut f: impl FnMut(usize, V)) {
        self.visit_until(p, radius, group, |j, pj| {
            f(j, pj);
            false
        });
    }

    /// [`Grid::visit`] that stops as soon as `f` returns true; returns whether it did.
    #[inline]
    pub fn visit_until(&self, p: V, radius: f32, group: u32, mut f: impl FnMut(usize, V) -> bool) -> bool {
        if group > 1 {
            return false;
        }
        let (lo, hi) = self.square(p, radius);
        if let Some(d) = self.dense_of(group) {
            // The query square clipped to the group's box; every row is one
            // run of the sorted arrays.
            let Some(c) = d.clip(lo, hi) else {
                return false;
            };
            let (xa, xb) = (c.lo[0], c.hi[0]);
            return V::Cell::rows_until(&c, d.size, |row| {
                let s = d.start[(row + xa) as usize] as usize;
                let e = d.start[(row + xb + 1) as usize] as usize;
                for (&j, &pj) in self.sorted_id[s..e].iter().zip(&self.sorted_pos[s..e]) {
                    if f(j as usize, pj) {
                        return true;
                    }
                }
                false
            });
        }
        V::Cell::any_in(lo, hi, |c| {
            let b = bucket_of(c, group, self.mask) as usize;
            let (s, e) = (self.bucket_start[b] as usize, self.bucket_start[b + 1] as usize);
            for e in &self.entries[s..e] {
                if e.cell() == c && e.group() == group && f(e.id() as usize, e.pos()) {
                    return true;
                }
            }
            false
        })
    }

    /// [`Grid::visit`] that skips the agents `j` with `|p_j - p|^2 > max_d2`
    /// (exactly the agents a caller's own `(p_j - p).length_squared() > max_d2`
    /// reject would skip; NaN distances are kept, as such a test keeps them).
    /// Same order as `visit` for the others. On the dense table the test runs
    /// branch-free over blocks of a row and only the survivors reach `f`: the
    /// reject of a typical query (two thirds of the candidates) costs no
    /// mispredicted branch.
    #[inline]
    pub fn visit_near(&self, p: V, radius: f32, max_d2: f32, group: u32, mut f: impl FnMut(usize, V)) {
        if group > 1 {
            return;
        }
        let Some(d) = self.dense_of(group) else {
            self.visit(p, radius, group, |j, pj| {
                if not_beyond((pj - p).length_squared(), max_d2) {
                    f(j, pj);
                }
            });
            return;
        };
        self.dense_near(d, p, radius, max_d2, |m| f(self.sorted_id[m] as usize, self.sorted_pos[m]));
    }

    /// [`Grid::visit_near`] that also passes the velocity and class of each
    /// agent from the copies that [`Grid::gather_agents`] made after the
    /// build (stored next to the positions in the query order, so the force
    /// queries take no cache miss per neighbour at large N):
    /// `f(j, p_j, v_j, class_j)`. Returns false, visiting nothing, when
    /// nothing was gathered since the last build or renumbering.
    #[inline]
    pub(super) fn visit_near_gathered(
        &self,
        p: V,
        radius: f32,
        max_d2: f32,
        group: u32,
        mut f: impl FnMut(usize, V, V, u32),
    ) -> bool {
        let Some(g) = self.gathered.get() else {
            return false;
        };
        match self.dense_of(group) {
            Some(d) => self.dense_near(d, p, radius, max_d2, |m| {
                f(self.sorted_id[m] as usize, self.sorted_pos[m], g.vel[m], g.class[m])
            }),
            // Without a dense table the copies are in id order.
            None => self.visit_near(p, radius, max_d2, group, |j, pj| f(j, pj, g.vel[j], g.class[j])),
        }
        true
    }

    /// The dense-order indices `m` of the agents in `d`'s cells of the query
    /// with `|p_m - p|^2 <= max_d2`, in visit order: each row of the query
    /// box is one run, tested branch-free in blocks, and only the survivors
    /// reach `f`.
    #[inline]
    fn dense_near(&self, d: &Dense<V::Cell>, p: V, radius: f32, max_d2: f32, mut f: impl FnMut(usize)) {
        let (lo, hi) = self.square(p, radius);
        let Some(c) = d.clip(lo, hi) else {
            return;
        };
        const BLOCK: usize = KEEP;
        let mut keep = [0u8; BLOCK];
        let (xa, xb) = (c.lo[0], c.hi[0]);
        V::Cell::rows_until(&c, d.size, |row| {
            let mut s = d.start[(row + xa) as usize] as usize;
            let e = d.start[(row + xb + 1) as usize] as usize;
            while s < e {
                let b = (e - s).min(BLOCK);
                let n = V::keep_near(&self.sorted_pos[s..s + b], p, max_d2, &mut keep);
                for &t in &keep[..n] {
                    f(s + t as usize);
                }
                s += b;
            }
            false
        });
    }
}
