//! Obstacles in the kernels' format (issue 22): a scenario's `[[obstacles]]`
//! flattened into [`GpuObstacle`]s (WGSL `Obstacle`, declared once with
//! `gpu_struct!`) and the polygons' vertices, with the obstacle index of
//! [`index`] over them: an [`ObstacleSet`]. The CPU member holds its own set
//! (offsets 0); the GPU holds every member's sets back to back
//! ([`ObstacleSet::concat`]), each member's range and index in its
//! `GpuParams` ([`ObstacleLayout`]). The geometry both backends compute
//! ([`closest_point`], [`inside`], [`aabb`]) is written here for the CPU and
//! in `shaders/obstacle.wgsl` for the GPU, the same expressions.
//!
//! The format (fixed for the passes of issue 22 that read it):
//!
//! | kind | shape   | `first`, `count`     | `a`                     | `b`              |
//! |------|---------|----------------------|-------------------------|------------------|
//! | 0    | ball    | 0, 0                 | centre, `w` = radius    | 0                |
//! | 1    | segment | 0, 0                 | end a                   | end b            |
//! | 2    | polygon | first vertex, number | bounding box min        | bounding box max |
//! | 3    | box     | 0, 0                 | min                     | max              |
//!
//! Vectors are `[x, y, z, w]` (`z = 0` in the plane); polygon vertices are
//! `[x, y, 0, 0]` in counter-clockwise order (the flattening turns a
//! clockwise polygon around), so that a point is inside when it lies strictly
//! left of every edge.

pub mod beta;
pub mod index;

use crate::kernel::params::ObstacleLayout;
use crate::kernel::wgsl::gpu_struct;
use crate::params::{ObstacleParams, Point, Shape};
use crate::space::Vector;

pub use index::ObstacleIndex;

/// Kind of a ball (a disc in the plane).
pub const BALL: u32 = 0;
/// Kind of a segment (a wall, 2-D).
pub const SEGMENT: u32 = 1;
/// Kind of a convex polygon (2-D).
pub const POLYGON: u32 = 2;
/// Kind of an axis-aligned box.
pub const BOX: u32 = 3;

gpu_struct! {
    /// One obstacle (WGSL `Obstacle`): see the module's table for what `a`
    /// and `b` hold per kind.
    pub struct GpuObstacle as "Obstacle" {
        /// 0 ball, 1 segment, 2 polygon, 3 box.
        kind: u32,
        /// A polygon's first vertex (in the vertex array; absolute on the GPU).
        first: u32,
        /// A polygon's number of vertices.
        count: u32,
        /// Unused (0): fills the row before `a`.
        spare: u32,
        /// Ball: centre, `w` = radius; segment: end a; polygon: bounding box min; box: min.
        a: [f32; 4],
        /// Segment: end b; polygon: bounding box max; box: max; ball: 0.
        b: [f32; 4],
    }
}

/// The WGSL declaration of [`GpuObstacle`] (in the header of every shader,
/// `crate::gpu::shader::wgsl_header_in`).
pub fn wgsl_structs() -> String {
    GpuObstacle::wgsl_struct()
}

fn xyzw(p: &Point, w: f32) -> [f32; 4] {
    let c = p.xyz_array();
    [c[0], c[1], c[2], w]
}

/// Twice the signed area of a polygon (positive counter-clockwise), in f64.
pub fn signed_area2(v: &[Point]) -> f64 {
    (0..v.len())
        .map(|i| {
            let (p, q) = (v[i], v[(i + 1) % v.len()]);
            p[0] as f64 * q[1] as f64 - q[0] as f64 * p[1] as f64
        })
        .sum()
}

/// The obstacles of one simulation (or of every member of a GPU ensemble,
/// back to back) in the kernels' format, with their index.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObstacleSet {
    /// The obstacles.
    pub obstacles: Vec<GpuObstacle>,
    /// The polygons' vertices (`[x, y, 0, 0]`, counter-clockwise).
    pub verts: Vec<[f32; 4]>,
    /// The index: per cell, its first entry in `ids` (and one past the last cell's).
    pub cells: Vec<u32>,
    /// The index's entries: obstacle numbers, cell after cell.
    pub ids: Vec<u32>,
    /// Where the set lies and its index's geometry (offsets 0 for one set).
    pub layout: ObstacleLayout,
}

impl ObstacleSet {
    /// The obstacles of a scenario (validated: every shape has its keys, a
    /// polygon is convex), flattened, with their index, in a space of `dim`
    /// dimensions (the scenario's `dim`).
    pub fn new(obstacles: &[ObstacleParams], dim: usize) -> Self {
        let mut set = ObstacleSet::default();
        for o in obstacles {
            let (a, b, first, count) = match o.shape {
                Shape::Disc => {
                    let (c, r) = (o.center.expect("a validated disc"), o.radius.expect("a validated disc"));
                    (xyzw(&c, r), [0.0; 4], 0, 0)
                }
                Shape::Segment => {
                    (xyzw(&o.a.expect("a validated segment"), 0.0), xyzw(&o.b.expect("a validated segment"), 0.0), 0, 0)
                }
                Shape::Polygon => {
                    let mut v = o.vertices.clone().expect("a validated polygon");
                    if signed_area2(&v) < 0.0 {
                        v.reverse();
                    }
                    let first = set.verts.len() as u32;
                    set.verts.extend(v.iter().map(|p| xyzw(p, 0.0)));
                    let lo = v.iter().fold([f32::MAX; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
                    let hi = v.iter().fold([f32::MIN; 2], |m, p| [m[0].max(p[0]), m[1].max(p[1])]);
                    ([lo[0], lo[1], 0.0, 0.0], [hi[0], hi[1], 0.0, 0.0], first, v.len() as u32)
                }
                Shape::Box => {
                    (xyzw(&o.min.expect("a validated box"), 0.0), xyzw(&o.max.expect("a validated box"), 0.0), 0, 0)
                }
            };
            let kind = match o.shape {
                Shape::Disc => BALL,
                Shape::Segment => SEGMENT,
                Shape::Polygon => POLYGON,
                Shape::Box => BOX,
            };
            set.obstacles.push(GpuObstacle { kind, first, count, spare: 0, a, b, ..Default::default() });
        }
        let index = ObstacleIndex::build(&set.obstacles, dim);
        set.layout =
            ObstacleLayout { first: 0, count: set.obstacles.len() as u32, origin: index.origin, grid: index.grid };
        set.cells = index.cells;
        set.ids = index.ids;
        set
    }

    /// Whether it holds no obstacle.
    pub fn is_empty(&self) -> bool {
        self.obstacles.is_empty()
    }

    /// Several sets back to back (a GPU ensemble's): each obstacle's vertex
    /// offset, each cell's entry offset and each entry's obstacle number made
    /// absolute; returns the joined set and each member's layout.
    pub fn concat(sets: &[ObstacleSet]) -> (ObstacleSet, Vec<ObstacleLayout>) {
        let mut out = ObstacleSet::default();
        let mut layouts = Vec::with_capacity(sets.len());
        for s in sets {
            let (o0, v0, c0, i0) =
                (out.obstacles.len() as u32, out.verts.len() as u32, out.cells.len() as u32, out.ids.len() as u32);
            out.obstacles.extend(s.obstacles.iter().map(|o| GpuObstacle { first: o.first + v0, ..*o }));
            out.verts.extend_from_slice(&s.verts);
            out.cells.extend(s.cells.iter().map(|c| c + i0));
            out.ids.extend(s.ids.iter().map(|k| k + o0));
            let mut l = s.layout;
            l.first = o0;
            l.grid[3] = c0;
            layouts.push(l);
        }
        out.layout = layouts.first().copied().unwrap_or_default();
        (out, layouts)
    }

    /// Sizes of its arrays (for the GPU buffers and the memory estimate).
    pub fn sizes(&self) -> ObstacleSizes {
        ObstacleSizes {
            obstacles: self.obstacles.len(),
            verts: self.verts.len(),
            cells: self.cells.len(),
            ids: self.ids.len(),
        }
    }

    /// The obstacle numbered `k` (absolute).
    #[inline]
    pub fn get(&self, k: u32) -> &GpuObstacle {
        &self.obstacles[k as usize]
    }

    /// Calls `f(k)` for every obstacle of the set whose bounding box meets the
    /// box of half-edge `r` about `p`, each once, in the index's order (cells
    /// by z, then y, then x; in a cell by obstacle number). The WGSL twin is
    /// `obstacles_near` + `next_obstacle` of shaders/obstacle.wgsl.
    #[inline]
    pub fn near<V: Vector>(&self, p: V, r: f32, f: impl FnMut(u32)) {
        index::near(self, p, r, f);
    }

    /// The closest point to `p` of the surface of obstacle `k`.
    #[inline]
    pub fn closest_point<V: Vector>(&self, k: u32, p: V) -> V {
        closest_point(self.get(k), &self.verts, p)
    }

    /// Whether `p` lies strictly inside obstacle `k` (never, for a segment).
    #[inline]
    pub fn inside<V: Vector>(&self, k: u32, p: V) -> bool {
        inside(self.get(k), &self.verts, p)
    }
}

/// Lengths of an [`ObstacleSet`]'s arrays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ObstacleSizes {
    /// Obstacles.
    pub obstacles: usize,
    /// Polygon vertices.
    pub verts: usize,
    /// Index cells (with the one past the last).
    pub cells: usize,
    /// Index entries.
    pub ids: usize,
}

impl ObstacleSizes {
    /// The sizes of a scenario's obstacles (what [`ObstacleSet::new`] makes).
    pub fn of(obstacles: &[ObstacleParams], dim: usize) -> Self {
        ObstacleSet::new(obstacles, dim).sizes()
    }

    /// The sum of two.
    pub fn plus(self, o: ObstacleSizes) -> Self {
        ObstacleSizes {
            obstacles: self.obstacles + o.obstacles,
            verts: self.verts + o.verts,
            cells: self.cells + o.cells,
            ids: self.ids + o.ids,
        }
    }
}

/// The point of space `V` of a `[x, y, z, w]` vector.
#[inline]
pub fn vec_of<V: Vector>(v: [f32; 4]) -> V {
    V::from_slice(&v[..V::DIM])
}

/// Obstacle `o`'s bounding box (min, max) in space `V`.
#[inline]
pub fn aabb<V: Vector>(o: &GpuObstacle) -> (V, V) {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    match o.kind {
        BALL => (a - V::splat(o.a[3]), a + V::splat(o.a[3])),
        SEGMENT => (a.zip_map(b, f32::min), a.zip_map(b, f32::max)),
        _ => (a, b),
    }
}

/// The closest point to `p` of segment `a`-`b` (its end `a` when degenerate).
#[inline]
pub fn closest_on_segment<V: Vector>(a: V, b: V, p: V) -> V {
    let e = b - a;
    let l2 = e.dot(e);
    if l2 <= 0.0 {
        return a;
    }
    let t = ((p - a).dot(e) / l2).clamp(0.0, 1.0);
    a + e * t
}

/// `(b - a) x (p - a)`, the planar cross product (components 0 and 1): positive
/// when `p` lies left of the directed line `a` to `b`.
#[inline]
pub fn cross2<V: Vector>(a: V, b: V, p: V) -> f32 {
    let (ex, ey) = (b.component(0) - a.component(0), b.component(1) - a.component(1));
    let (fx, fy) = (p.component(0) - a.component(0), p.component(1) - a.component(1));
    ex * fy - ey * fx
}

/// The closest point to `p` of obstacle `o`'s surface (its boundary: for a
/// point inside it, the nearest point of the boundary; for a segment, the
/// segment itself). `verts` holds the polygons' vertices. A ball's centre
/// itself maps to the point of its surface along +x.
#[inline]
pub fn closest_point<V: Vector>(o: &GpuObstacle, verts: &[[f32; 4]], p: V) -> V {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    match o.kind {
        BALL => {
            let e = p - a;
            let l = e.length();
            if l > 0.0 {
                a + e * (o.a[3] / l)
            } else {
                let mut x = [0.0f32; 3];
                x[0] = o.a[3];
                a + V::from_slice(&x[..V::DIM])
            }
        }
        SEGMENT => closest_on_segment(a, b, p),
        POLYGON => {
            let (first, n) = (o.first as usize, o.count as usize);
            let mut best = vec_of::<V>(verts[first]);
            let mut best_d = f32::INFINITY;
            for i in 0..n {
                let (u, w) = (vec_of::<V>(verts[first + i]), vec_of::<V>(verts[first + (i + 1) % n]));
                let q = closest_on_segment(u, w, p);
                let d = (q - p).length_squared();
                if d < best_d {
                    best_d = d;
                    best = q;
                }
            }
            best
        }
        _ => {
            // A box: outside, the point clamped into it; inside, the point
            // moved to its nearest face (the lowest axis on a tie, min face first).
            let c = p.zip_map(a, f32::max).zip_map(b, f32::min);
            if c != p {
                return c;
            }
            let (mut axis, mut to_max, mut best) = (0usize, false, f32::INFINITY);
            for i in 0..V::DIM {
                let (lo, hi) = (p.component(i) - a.component(i), b.component(i) - p.component(i));
                if lo < best {
                    (axis, to_max, best) = (i, false, lo);
                }
                if hi < best {
                    (axis, to_max, best) = (i, true, hi);
                }
            }
            let mut x = [0.0f32; 3];
            for (i, xi) in x.iter_mut().enumerate().take(V::DIM) {
                *xi = p.component(i);
            }
            x[axis] = if to_max { b.component(axis) } else { a.component(axis) };
            V::from_slice(&x[..V::DIM])
        }
    }
}

/// Whether `p` lies strictly inside obstacle `o` (a segment has no inside).
#[inline]
pub fn inside<V: Vector>(o: &GpuObstacle, verts: &[[f32; 4]], p: V) -> bool {
    let (a, b) = (vec_of::<V>(o.a), vec_of::<V>(o.b));
    match o.kind {
        BALL => (p - a).length_squared() < o.a[3] * o.a[3],
        SEGMENT => false,
        POLYGON => {
            let (first, n) = (o.first as usize, o.count as usize);
            (0..n).all(|i| cross2(vec_of::<V>(verts[first + i]), vec_of::<V>(verts[first + (i + 1) % n]), p) > 0.0)
        }
        _ => (0..V::DIM).all(|i| p.component(i) > a.component(i) && p.component(i) < b.component(i)),
    }
}
