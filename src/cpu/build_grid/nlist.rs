//! Neighbour lists with a skin (HOOMD-blue's `r_buff`, LAMMPS's neighbor
//! skin) for the pair-force queries ([`Grid::for_each_near_batch`]): per
//! agent, the agents of its own group within its query radius plus the skin
//! `s`, as they stood at the last build. A group's lists are rebuilt only when
//! one of its agents has moved, relative to the group's common translation,
//! more than half the skin since then (checked exactly every step): then no
//! pair's distance has shrunk by more than `s`, so every agent within the
//! query radius now was within radius plus skin at the build, and the list is
//! a superset of the accepted neighbours.
//!
//! The force loops see what the grid's visit would hand them: each step the
//! lists are put in the visit's order of that step's build, by the key
//! (current cell in the group's dense table, row-major as the query box's
//! cells are; then agent index), with an insertion sort (a list is built in
//! that order and its agents change cell now and then, so it is nearly
//! sorted); a query over a list then applies the visit's own tests (the cells
//! of the query box, the squared-distance reject, the caller's range and
//! [`within`]) in list order. The sums are therefore bit for bit those of
//! the grid's visit. A group without a dense table (an outlier far away)
//! has no lists while it has none: its queries visit the grid.
//!
//! Renumbering the agents ([`Grid::renumber`]) remaps the lists to the new
//! indices; anything else that changes the agents (their number, a group's
//! range, a query radius above the one a list was built for) rebuilds them.

use rayon::prelude::*;

use super::batch::{within, NearBatch, LANES};
use super::{cell_of, group_of, not_beyond, Grid, PAR_CHUNK};
use crate::space::{Cell, Vector};

/// The f32 rounding margin of the rebuild criterion (relative): an agent
/// counts as having moved half the skin at `(1 - MOVE_MARGIN) s / 2`, and a
/// list keeps the agents with `d^2 <= (R + s)^2 (1 + BUILD_MARGIN)`. With the
/// few-ulp errors of a difference and a length (relative 6e-7 at most), the
/// accepted neighbours of any later step before the next rebuild stay inside.
const MOVE_MARGIN: f32 = 1e-4;
const BUILD_MARGIN: f32 = 1e-5;

/// The per-agent arrays a list query reads, by agent index: the ones the
/// grid was built from (positions) and the step's velocities and classes.
#[derive(Clone, Copy, Debug)]
pub struct ById<'a, V: Vector> {
    /// Positions (those of the build).
    pub pos: &'a [V],
    /// Velocities.
    pub vel: &'a [V],
    /// Classes.
    pub class: &'a [u32],
}

/// One group's lists (agents `first..first + ref_pos.len()`), CSR.
#[derive(Clone, Debug, Default)]
struct GroupLists<V> {
    /// First agent of the group.
    first: usize,
    /// Whether the lists describe the group's agents (built and not invalidated).
    built: bool,
    /// Positions at the last build, per agent of the group.
    ref_pos: Vec<V>,
    /// The query radius each list was built for.
    radius: Vec<f32>,
    /// Start of each agent's list in `ids` (`len + 1` entries).
    start: Vec<u32>,
    /// Neighbour indices (absolute), each list in the visit order of its build.
    ids: Vec<u32>,
}

impl<V: Vector> GroupLists<V> {
    fn len(&self) -> usize {
        self.ref_pos.len()
    }

    fn list(&self, i: usize) -> &[u32] {
        let k = i - self.first;
        &self.ids[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// Counters of the lists, for `skinswarm bench`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ListStats {
    /// Checks made (one per refresh, i.e. per step).
    pub checks: u64,
    /// Rebuilds per group (defense, threat).
    pub rebuilds: [u64; 2],
    /// Entries held now (both groups).
    pub entries: usize,
    /// Bytes the lists hold now (capacity of every array).
    pub bytes: usize,
}

/// The neighbour lists of both groups.
#[derive(Clone, Debug, Default)]
pub(super) struct Lists<V> {
    /// The skin; None: no lists (every query visits the grid).
    pub skin: Option<f32>,
    groups: [GroupLists<V>; 2],
    /// Whether the lists were checked against the current build.
    pub current: bool,
    stats: ListStats,
    /// Scratch of the renumbering's remap.
    spare: GroupLists<V>,
    /// Scratch of the renumbering's permutation of the dense slots.
    pub slot_scratch: Vec<u32>,
    /// Per group: whether its lists are in the visit's order of the current
    /// build (sorted by the dense table's cells; a group without a dense
    /// table is not, and its queries visit the grid).
    sorted: [bool; 2],
}

impl<V: Vector> Lists<V> {
    /// The lists stop describing the build (until the next refresh).
    pub fn stale(&mut self) {
        self.current = false;
    }

    /// The list of agent `i` for a query of `radius` in `group`, when it
    /// serves it (current, same group, built for at least that radius).
    #[inline]
    pub fn serving(&self, i: usize, radius: f32, group: u32, n_defense: usize) -> Option<&[u32]> {
        if !self.current || group_of(i, n_defense) != group || !self.sorted[group as usize] {
            return None;
        }
        let g = &self.groups[group as usize];
        let k = i.checked_sub(g.first).filter(|&k| k < g.len())?;
        (g.built && radius <= g.radius[k]).then(|| g.list(i))
    }

    /// Applies a renumbering (`new_of_old[old]` the new index) to the lists:
    /// each agent's list moves to its new index and holds the new indices.
    /// Groups keep their ranges (the grid's order keeps the defense first).
    pub fn remap(&mut self, new_of_old: &[u32], old_of_new: impl Fn(usize) -> usize) {
        for g in 0..2 {
            let lists = &mut self.groups[g];
            if !lists.built {
                continue;
            }
            let out = &mut self.spare;
            let n = lists.len();
            out.first = lists.first;
            out.built = true;
            out.ref_pos.clear();
            out.radius.clear();
            out.start.clear();
            out.ids.clear();
            out.start.push(0);
            for k in 0..n {
                let old = old_of_new(lists.first + k);
                out.ref_pos.push(lists.ref_pos[old - lists.first]);
                out.radius.push(lists.radius[old - lists.first]);
                out.ids.extend(lists.list(old).iter().map(|&j| new_of_old[j as usize]));
                out.start.push(out.ids.len() as u32);
            }
            std::mem::swap(lists, out);
        }
    }

    /// The counters.
    pub fn stats(&self) -> ListStats {
        let bytes = self
            .groups
            .iter()
            .chain(std::iter::once(&self.spare))
            .map(|g| {
                g.ref_pos.capacity() * size_of::<V>()
                    + (g.radius.capacity() + g.start.capacity() + g.ids.capacity()) * 4
            })
            .sum();
        ListStats { entries: self.groups.iter().map(|g| g.ids.len()).sum(), bytes, ..self.stats }
    }
}

impl<V: Vector> Grid<V> {
    /// Neighbour lists with skin `skin` for the pair-force queries (None: none,
    /// every query visits the grid). Takes effect at the next refresh.
    pub fn set_skin(&mut self, skin: Option<f32>) {
        self.lists = Lists { skin, ..Lists::default() };
    }

    /// The grid with neighbour lists of skin `skin` ([`Grid::set_skin`]).
    pub fn with_skin(mut self, skin: Option<f32>) -> Self {
        self.set_skin(skin);
        self
    }

    /// The neighbour list that serves agent `i`'s pair query of `radius`
    /// in `group` (None: the query visits the grid): a superset of the agents
    /// of `group` within `radius` of agent `i`, in the order of its build.
    pub fn neighbour_list(&self, i: usize, radius: f32, group: u32) -> Option<&[u32]> {
        self.lists.serving(i, radius, group, self.n_defense)
    }

    /// The lists' counters.
    pub fn list_stats(&self) -> ListStats {
        self.lists.stats()
    }

    /// Checks the lists against the current build of `pos` (the positions
    /// the grid was built from, after any renumbering) and rebuilds a group's
    /// when one of its agents moved more than half the skin (relative to the
    /// group's common translation) since its last build, or when a list's
    /// query radius grew: `radius(i)` is the largest query radius that agent
    /// `i` asks of its own group. Without a skin, nothing.
    pub fn refresh_lists(&mut self, pos: &[V], radius: impl Fn(usize) -> f32 + Sync) {
        let Some(skin) = self.lists.skin else {
            return;
        };
        let n_def = self.n_defense;
        self.lists.stats.checks += 1;
        for g in 0..2usize {
            let (a, b) = if g == 0 { (0, n_def) } else { (n_def, pos.len()) };
            // A group without a dense table (far outliers) has no lists: its
            // queries visit the grid (the lists' order is the dense table's).
            if self.dense[g].get().is_none() {
                self.lists.groups[g].built = false;
                self.lists.sorted[g] = false;
                continue;
            }
            let rebuilt = self.lists_need_rebuild(g, &pos[a..b], a, skin, &radius);
            if rebuilt {
                self.rebuild_group(g, pos, a, b, skin, &radius);
                self.lists.stats.rebuilds[g] += 1;
            }
            // A rebuilt list is in this build's visit order already.
            if !rebuilt {
                self.sort_group(g);
            }
            self.lists.sorted[g] = true;
        }
        self.lists.current = true;
    }

    /// Whether group `g`'s lists (agents `a..`) no longer cover the query.
    fn lists_need_rebuild(
        &self,
        g: usize,
        pos: &[V],
        a: usize,
        skin: f32,
        radius: &(impl Fn(usize) -> f32 + Sync),
    ) -> bool {
        let lists = &self.lists.groups[g];
        if !lists.built || lists.first != a || lists.len() != pos.len() {
            return true;
        }
        if pos.is_empty() {
            return false;
        }
        let refs = &lists.ref_pos;
        // The common translation: the mid-range of the displacements (min and
        // max are exact and independent of the order of reduction).
        let (lo, hi) = pos
            .par_iter()
            .with_min_len(PAR_CHUNK)
            .zip(refs.par_iter())
            .map(|(&p, &q)| {
                let d = p - q;
                (d, d)
            })
            .reduce(
                || (V::splat(f32::INFINITY), V::splat(f32::NEG_INFINITY)),
                |(l0, h0), (l1, h1)| (l0.zip_map(l1, f32::min), h0.zip_map(h1, f32::max)),
            );
        let c = (lo + hi) * 0.5;
        // The rounding of `d - c` is relative to |d| and |c|, not to their difference.
        let big = (0..V::DIM).map(|k| lo.component(k).abs().max(hi.component(k).abs())).fold(0.0f32, f32::max);
        let limit = 0.5 * skin * (1.0 - MOVE_MARGIN) - 1e-6 * big;
        if limit.is_nan() || limit <= 0.0 {
            return true;
        }
        let limit2 = limit * limit;
        let radii = &lists.radius;
        pos.par_iter().with_min_len(PAR_CHUNK).zip(refs.par_iter()).zip(radii.par_iter()).enumerate().any(
            |(k, ((&p, &q), &r))| {
                let d2 = ((p - q) - c).length_squared();
                // NaN moves count as moves; a query radius above the list's rebuilds.
                d2.is_nan() || d2 > limit2 || radius(a + k) > r
            },
        )
    }

    /// Puts each list of group `g` in the visit's order of the current build
    /// (dense cell, then index: the query box's cells are row-major in the
    /// dense table too) by insertion sort: between rebuilds an agent changes
    /// cell now and then, so the lists are nearly sorted.
    fn sort_group(&mut self, g: usize) {
        const CHUNK: usize = 2048;
        let slot = &self.agent_slot;
        let lists = &mut self.lists.groups[g];
        let start = &lists.start;
        // Disjoint runs of whole lists, CHUNK agents each, sorted in parallel.
        let mut runs = Vec::with_capacity(lists.ref_pos.len() / CHUNK + 1);
        let mut rest = &mut lists.ids[..];
        for c0 in (0..start.len() - 1).step_by(CHUNK) {
            let c1 = (c0 + CHUNK).min(start.len() - 1);
            let (run, tail) = rest.split_at_mut((start[c1] - start[c0]) as usize);
            runs.push((c0, c1, run));
            rest = tail;
        }
        runs.into_par_iter().for_each(|(c0, c1, run)| {
            let base = start[c0];
            for k in c0..c1 {
                let list = &mut run[(start[k] - base) as usize..(start[k + 1] - base) as usize];
                let key = |j: u32| ((slot[j as usize] as u64) << 32) | j as u64;
                for t in 1..list.len() {
                    let (j, kj) = (list[t], key(list[t]));
                    let mut s = t;
                    while s > 0 && key(list[s - 1]) > kj {
                        list[s] = list[s - 1];
                        s -= 1;
                    }
                    list[s] = j;
                }
            }
        });
    }

    /// Rebuilds group `g`'s lists over agents `a..b` of `pos` from the grid's
    /// visit of radius `R_i + skin` (in the visit's order).
    fn rebuild_group(
        &mut self,
        g: usize,
        pos: &[V],
        a: usize,
        b: usize,
        skin: f32,
        radius: &(impl Fn(usize) -> f32 + Sync),
    ) {
        const CHUNK: usize = 2048;
        let grid = &*self;
        let parts: Vec<(Vec<u32>, Vec<u32>)> = (a..b)
            .step_by(CHUNK)
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|c0| {
                let mut counts = Vec::with_capacity(CHUNK);
                let mut ids = Vec::new();
                let c1 = (c0 + CHUNK).min(b);
                for (i, &pi) in pos.iter().enumerate().take(c1).skip(c0) {
                    let reach = radius(i) + skin;
                    let before = ids.len();
                    // The box a little wider than the reach, so every agent the
                    // squared-distance test keeps is in its cells.
                    let max_d2 = reach * reach * (1.0 + BUILD_MARGIN);
                    grid.visit_near(pi, reach * (1.0 + BUILD_MARGIN), max_d2, g as u32, |j, _| ids.push(j as u32));
                    counts.push((ids.len() - before) as u32);
                }
                (counts, ids)
            })
            .collect();
        let lists = &mut self.lists.groups[g];
        lists.first = a;
        lists.built = true;
        lists.ref_pos.clear();
        lists.ref_pos.extend_from_slice(&pos[a..b]);
        lists.radius.clear();
        lists.radius.extend((a..b).map(radius));
        lists.start.clear();
        lists.start.push(0);
        lists.ids.clear();
        for (counts, ids) in parts {
            let mut at = lists.ids.len() as u32;
            for c in counts {
                at += c;
                lists.start.push(at);
            }
            lists.ids.extend_from_slice(&ids);
        }
    }

    /// The accepted neighbours of agent `i` from its list, in the grid
    /// visit's order, on to `f` by batches; false (nothing called) when no
    /// list serves the query (the caller visits the grid).
    #[inline]
    pub(super) fn list_batches(
        &self,
        i: usize,
        by_id: &ById<'_, V>,
        (radius, max_d2, group): (f32, f32, u32),
        range: &mut impl FnMut(usize, u32) -> Option<f32>,
        f: &mut impl FnMut(&NearBatch<V>),
    ) -> bool {
        let Some(list) = self.lists.serving(i, radius, group, self.n_defense) else {
            return false;
        };
        let p = by_id.pos[i];
        let in_box = |pj: V| {
            let ((lo, hi), c) = (self.square(p, radius), cell_of(pj, self.inv_cell));
            c.max(lo) == c && c.min(hi) == c
        };
        let mut b = NearBatch::default();
        // The squared-distance reject branch-free over blocks of the list (as
        // over the grid's row runs), then the caller's range, the pair test
        // and the visit's cells (it reads no other) for the survivors, which
        // are in the visit's order already (`refresh_lists` sorted them).
        const BLOCK: usize = 16;
        let mut keep = [0u8; BLOCK];
        for block in list.chunks(BLOCK) {
            let mut m = 0;
            for (t, &j) in block.iter().enumerate() {
                keep[m] = t as u8;
                m += not_beyond((by_id.pos[j as usize] - p).length_squared(), max_d2) as usize;
            }
            for &t in &keep[..m] {
                let j = block[t as usize] as usize;
                let pj = by_id.pos[j];
                let e = pj - p;
                let Some(r) = range(j, by_id.class[j]) else {
                    continue;
                };
                let Some(z) = within(e, r) else {
                    continue;
                };
                // The visit reads only the cells of the query box. A pair range
                // `r <= radius` needs no test: `z < r` bounds every component,
                // `|fl(pj_k - p_k)| <= z` (a correctly rounded square root of
                // a sum of correctly rounded squares is at least each |x_k|),
                // so the exact `pj_k - p_k` is above `-radius`, hence
                // `pj_k >= fl(p_k - radius)` (rounding is monotone) and the
                // cell of `pj` is at least `lo` (and likewise at most `hi`).
                if r > radius && !in_box(pj) {
                    continue;
                }
                let l = b.n;
                (b.e[l], b.z[l], b.vel[l], b.class[l]) = (e, z, by_id.vel[j], by_id.class[j]);
                b.n += 1;
                if b.n == LANES {
                    f(&b);
                    b.n = 0;
                }
            }
        }
        if b.n > 0 {
            f(&b);
        }
        true
    }
}
