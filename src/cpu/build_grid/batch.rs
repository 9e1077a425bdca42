//! The batched neighbour iterator of the pair-force passes (`alpha`,
//! `olfati_saber`): the neighbours of one agent that pass the kernel's tests
//! (the same visit, rejects and order as the WGSL loop), handed over in lanes
//! of [`LANES`] so that the pair scalars of a batch are computed together by
//! the lane functions of `src/model.rs` (`*_x8`, no branch between lanes); the
//! kernel then adds the terms in visit order, so its sum is bit for bit that
//! of the one-pair-at-a-time loop.

use glam::Vec2;

use super::{ById, Grid};
use crate::space::Vector;

/// Neighbours per batch (two 4-lane SIMD vectors; most agents have about 6).
pub const LANES: usize = 8;

/// Up to [`LANES`] accepted neighbours of one agent at `p`, in visit order.
/// Lanes `n..` hold stale but finite values (earlier neighbours or zeros):
/// lane functions may compute them; sums must stop at `n`.
#[derive(Clone, Copy, Debug)]
pub struct NearBatch<V: Vector = Vec2> {
    /// Lanes in use.
    pub n: usize,
    /// `p_j - p` per lane.
    pub e: [V; LANES],
    /// `|p_j - p|` per lane.
    pub z: [f32; LANES],
    /// Velocity of `j` at the start of the step.
    pub vel: [V; LANES],
    /// Class of `j`.
    pub class: [u32; LANES],
}

impl<V: Vector> Default for NearBatch<V> {
    fn default() -> Self {
        NearBatch { n: 0, e: [V::ZERO; LANES], z: [0.0; LANES], vel: [V::ZERO; LANES], class: [0; LANES] }
    }
}

/// The distance test of one candidate neighbour at offset `e` against its
/// pair range `r`: `|e| < r`, with the cheap reject before the square root
/// (beyond `r` by more than the f32 rounding of both squares: the margin
/// [`RANGE_SLACK`](crate::kernel::consts::RANGE_SLACK)). The WGSL loops test the same.
#[inline]
pub fn within<V: Vector>(e: V, r: f32) -> Option<f32> {
    if e.length_squared() > r * r * crate::kernel::consts::RANGE_SLACK {
        return None;
    }
    let z = e.length();
    (z < r).then_some(z)
}

impl<V: Vector> Grid<V> {
    /// The neighbours of an agent at `p` among the agents of `group` in the
    /// cells of the square (cube) of half-side `radius` with `|p_j - p|^2 <= max_d2`,
    /// in visit order, that the kernel accepts: `range(j, class_j)` gives the
    /// pair range of `j` (None: not a neighbour, e.g. the agent itself), and
    /// `j` is kept when [`within`] its range. Full batches, then the last
    /// partial one, go to `f`. The velocities and classes are the copies of
    /// [`Grid::gather_agents`].
    ///
    /// # Panics
    /// When nothing was gathered since the last build or renumbering (the
    /// runner gathers after every build; a query without the copies would read
    /// velocities of another step).
    #[inline]
    pub fn for_each_near_batch(
        &self,
        p: V,
        (radius, max_d2, group): (f32, f32, u32),
        mut range: impl FnMut(usize, u32) -> Option<f32>,
        mut f: impl FnMut(&NearBatch<V>),
    ) {
        let mut b = NearBatch::default();
        let gathered = self.visit_near_gathered(p, radius, max_d2, group, |j, pj, vj, cj| {
            let Some(r) = range(j, cj) else {
                return;
            };
            let e = pj - p;
            let Some(z) = within(e, r) else {
                return;
            };
            let t = b.n;
            (b.e[t], b.z[t], b.vel[t], b.class[t]) = (e, z, vj, cj);
            b.n += 1;
            if b.n == LANES {
                f(&b);
                b.n = 0;
            }
        });
        assert!(gathered, "Grid::gather_agents must run after every build, before the pair-force passes");
        if b.n > 0 {
            f(&b);
        }
    }

    /// [`Grid::for_each_near_batch`] for agent `i` at `by_id.pos[i]`, over
    /// its neighbour list where one serves the query (a current list of its
    /// own group built for at least `radius`, see `nlist.rs`), over the grid
    /// otherwise: the same neighbours with the same values in the same order
    /// either way, so the same bits. `by_id` holds the arrays the grid was
    /// built from (positions) and the step's velocities and classes.
    #[inline]
    pub fn for_each_near_batch_of(
        &self,
        i: usize,
        by_id: &ById<'_, V>,
        query: (f32, f32, u32),
        mut range: impl FnMut(usize, u32) -> Option<f32>,
        mut f: impl FnMut(&NearBatch<V>),
    ) {
        if !self.list_batches(i, by_id, query, &mut range, &mut f) {
            self.for_each_near_batch(by_id.pos[i], query, range, f);
        }
    }
}
