//! The obstacle index: a uniform grid over the union of the obstacles'
//! bounding boxes, built on the host once per run, whose cells list the
//! obstacles whose bounding box meets them, so that an agent visits only the
//! obstacles near it ([`near`]) whatever the number of distant ones.
//!
//! Geometry (one member's, in its `GpuParams`): `origin` `[x, y, z, 1 / cell]`
//! and `grid` `[nx, ny, nz, first]` (cells per axis, `nz = 1` in the plane;
//! `first`: the member's first entry of the cell array). The cell of a
//! coordinate `x` on an axis is `floor((x - origin) / cell)` clamped to the
//! grid; cell `(x, y, z)` is entry `first + x + nx (y + ny z)` of `cells`,
//! which holds the first index of its obstacle numbers in `ids` (and the next
//! entry one past its last). A query visits the cells of its box by z, then
//! y, then x, and in a cell the obstacles by number; an obstacle listed in
//! several cells of the box is visited in the first of them only (the cell
//! whose coordinates are the larger of its box's lowest cell and the query's),
//! so each once. The WGSL twin is `obstacles_near` / `next_obstacle` in
//! shaders/obstacle.wgsl; tests/obstacles.rs checks the query against a brute force.

use super::{aabb, GpuObstacle, ObstacleSet};
use crate::space::Vector;

/// Most cells of the index along an axis.
pub const MAX_INDEX_CELLS: u32 = 64;

/// A built index (what [`ObstacleSet`] stores of it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObstacleIndex {
    /// `[x, y, z, 1 / cell]`: the grid's lowest corner and inverse cell edge.
    pub origin: [f32; 4],
    /// `[nx, ny, nz, 0]`: cells per axis.
    pub grid: [u32; 4],
    /// Per cell, its first entry in `ids`, and one past the last cell's.
    pub cells: Vec<u32>,
    /// Obstacle numbers, cell after cell.
    pub ids: Vec<u32>,
}

/// The cell of coordinate `x` on an axis of `n` cells: `floor((x - o) inv)`
/// clamped to `[0, n - 1]` (in floats first, so any finite `x` is safe).
#[inline]
fn axis_cell(x: f32, o: f32, inv: f32, n: u32) -> u32 {
    ((x - o) * inv).floor().clamp(0.0, (n - 1) as f32) as u32
}

impl ObstacleIndex {
    /// The index of `obstacles` in a space of `d` dimensions (none: an
    /// empty grid of one cell; `nz = 1` in the plane). The cell edge makes
    /// about as many cells as obstacles over the union of their boxes (at
    /// most [`MAX_INDEX_CELLS`] per axis, one on an axis the obstacles do not
    /// extend along).
    pub fn build(obstacles: &[GpuObstacle], d: usize) -> Self {
        if obstacles.is_empty() {
            return ObstacleIndex {
                origin: [0.0, 0.0, 0.0, 1.0],
                grid: [1, 1, 1, 0],
                cells: vec![0, 0],
                ids: Vec::new(),
            };
        }
        let boxes: Vec<([f32; 3], [f32; 3])> = obstacles
            .iter()
            .map(|o| {
                let (lo, hi) = aabb::<glam::Vec3A>(o);
                (lo.to_array(), hi.to_array())
            })
            .collect();
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for (l, h) in &boxes {
            lo = std::array::from_fn(|i| lo[i].min(l[i]));
            hi = std::array::from_fn(|i| hi[i].max(h[i]));
        }
        let ext: Vec<f64> = (0..d).map(|i| (hi[i] - lo[i]) as f64).collect();
        let longest = ext.iter().copied().fold(0.0, f64::max).max(1e-3);
        let per_axis = (obstacles.len() as f64).powf(1.0 / d as f64).ceil().max(1.0);
        // At most MAX_INDEX_CELLS - 1 cell edges over the longest extent, so
        // that its far end falls in the last cell, not past it.
        let cell = (longest / per_axis).max(longest / (MAX_INDEX_CELLS - 1) as f64) as f32;
        let inv = 1.0 / cell;
        let mut grid = [1u32, 1, 1, 0];
        for (i, g) in grid.iter_mut().enumerate().take(d) {
            *g = (((hi[i] - lo[i]) * inv).floor() as u32 + 1).min(MAX_INDEX_CELLS);
        }
        let origin = [lo[0], lo[1], if d == 3 { lo[2] } else { 0.0 }, inv];
        let n_cells = (grid[0] * grid[1] * grid[2]) as usize;
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); n_cells];
        for (k, (l, h)) in boxes.iter().enumerate() {
            let c = |x: f32, i: usize| axis_cell(x, origin[i], inv, grid[i]);
            let (zl, zh) = if d == 3 { (c(l[2], 2), c(h[2], 2)) } else { (0, 0) };
            for z in zl..=zh {
                for y in c(l[1], 1)..=c(h[1], 1) {
                    for x in c(l[0], 0)..=c(h[0], 0) {
                        lists[(x + grid[0] * (y + grid[1] * z)) as usize].push(k as u32);
                    }
                }
            }
        }
        let mut cells = Vec::with_capacity(n_cells + 1);
        let mut ids = Vec::new();
        for l in &lists {
            cells.push(ids.len() as u32);
            ids.extend_from_slice(l);
        }
        cells.push(ids.len() as u32);
        ObstacleIndex { origin, grid, cells, ids }
    }
}

/// The cells `[lo, hi]` (per axis, 3 axes; the third is 0..0 in the plane) of
/// the box of half-edge `r` about `p`, or `None` when it misses the grid.
#[inline]
fn query_box<V: Vector>(set: &ObstacleSet, p: V, r: f32) -> Option<([u32; 3], [u32; 3])> {
    let (o, g) = (set.layout.origin, set.layout.grid);
    let (mut lo, mut hi) = ([0u32; 3], [0u32; 3]);
    for i in 0..V::DIM {
        let (a, b) = ((p.component(i) - r - o[i]) * o[3], (p.component(i) + r - o[i]) * o[3]);
        // Past either end, or not a number: nothing is near.
        if !(b >= 0.0 && a < g[i] as f32) {
            return None;
        }
        lo[i] = a.floor().clamp(0.0, (g[i] - 1) as f32) as u32;
        hi[i] = b.floor().clamp(0.0, (g[i] - 1) as f32) as u32;
    }
    Some((lo, hi))
}

/// The lowest cell (per axis) of obstacle `o`'s bounding box.
#[inline]
fn lowest_cell<V: Vector>(set: &ObstacleSet, o: &GpuObstacle) -> [u32; 3] {
    let (l, g, org) = (aabb::<V>(o).0, set.layout.grid, set.layout.origin);
    let mut c = [0u32; 3];
    for (i, ci) in c.iter_mut().enumerate().take(V::DIM) {
        *ci = axis_cell(l.component(i), org[i], org[3], g[i]);
    }
    c
}

/// Calls `f(k)` (absolute obstacle number) for every obstacle of the set's
/// member (`set.layout`) whose bounding box's cells meet the box of half-edge
/// `r` about `p`, each once, in the index's order (see the module's docs).
pub fn near<V: Vector>(set: &ObstacleSet, p: V, r: f32, mut f: impl FnMut(u32)) {
    if set.layout.count == 0 {
        return;
    }
    let Some((lo, hi)) = query_box(set, p, r) else { return };
    let g = set.layout.grid;
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                let c = (g[3] + x + g[0] * (y + g[1] * z)) as usize;
                for j in set.cells[c]..set.cells[c + 1] {
                    let k = set.ids[j as usize];
                    let l = lowest_cell::<V>(set, set.get(k));
                    if [l[0].max(lo[0]), l[1].max(lo[1]), l[2].max(lo[2])] == [x, y, z] {
                        f(k);
                    }
                }
            }
        }
    }
}
