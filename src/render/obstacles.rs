//! Obstacles in frames (issue 22), the same marks for both renderers: a disc
//! (a ball, in a view of space) is a filled circle (a [`Circle`] of half the
//! radius stroked as wide as the radius, which both renderers fill from the
//! centre out); a box (in every view: its rectangle in the view's plane) and
//! a convex polygon are filled by one horizontal span per pixel row (a
//! [`Segment`] through the row's centre) and outlined; a wall is a line three
//! pixels wide. The marks are drawn under everything else (the circles first
//! of the circles, the spans and lines before the agents), in the obstacle
//! colour `palette::OBSTACLE`.

use glam::Vec2;

use super::scene3::Segment;
use super::{palette, Camera, Circle};
use crate::obstacle::{ObstacleSet, BALL, BOX, POLYGON, SEGMENT};
use crate::scenario::Scenario;

pub use crate::gpu::draw::{MAX_OBSTACLE_CIRCLES, MAX_OBSTACLE_SEGMENTS};

/// The marks of a scenario's obstacles in a frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObstacleMarks {
    /// Filled discs, drawn first.
    pub circles: Vec<Circle>,
    /// Spans, outlines and walls.
    pub segments: Vec<Segment>,
}

/// The obstacles of `sc` seen by `cam` in the plane of components `u`, `v`
/// (a planar frame: 0 and 1; a view of space: its axes).
pub fn obstacle_marks(sc: &Scenario, cam: &Camera, (u, v): (usize, usize)) -> ObstacleMarks {
    let mut marks = ObstacleMarks::default();
    if sc.obstacles.is_empty() {
        return marks;
    }
    let set = ObstacleSet::new(&sc.obstacles, sc.dim as usize);
    let px = |p: &[f32; 4]| cam.to_px(Vec2::new(p[u], p[v]));
    let color = palette::OBSTACLE;
    let mut polygons: Vec<Vec<Vec2>> = Vec::new();
    for o in &set.obstacles {
        match o.kind {
            BALL if marks.circles.len() < MAX_OBSTACLE_CIRCLES => {
                let r = o.a[3] * cam.scale;
                marks.circles.push(Circle { center: px(&o.a), radius: 0.5 * r, thickness: r, color });
            }
            SEGMENT => {
                let (a, b) = (px(&o.a), px(&o.b));
                let n = (b - a).perp().normalize_or_zero();
                for k in [-1.0, 0.0, 1.0] {
                    marks.segments.push(Segment { a: a + n * k, b: b + n * k, color });
                }
            }
            BOX => {
                let (lo, hi) = (px(&o.a), px(&o.b));
                polygons.push(vec![lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)]);
            }
            POLYGON => {
                let verts = &set.verts[o.first as usize..(o.first + o.count) as usize];
                polygons.push(verts.iter().map(px).collect());
            }
            _ => {}
        }
    }
    let outline: usize = polygons.iter().map(Vec::len).sum();
    let rows: usize = polygons.iter().map(|p| span_rows(p).len()).sum();
    let room = MAX_OBSTACLE_SEGMENTS.saturating_sub(marks.segments.len() + outline).max(1);
    let every = rows.div_ceil(room).max(1);
    for p in &polygons {
        for (k, y) in span_rows(p).into_iter().enumerate() {
            if k % every == 0 {
                if let Some((x0, x1)) = span(p, y) {
                    marks.segments.push(Segment { a: Vec2::new(x0, y), b: Vec2::new(x1, y), color });
                }
            }
        }
        for i in 0..p.len() {
            marks.segments.push(Segment { a: p[i], b: p[(i + 1) % p.len()], color });
        }
    }
    marks.segments.truncate(MAX_OBSTACLE_SEGMENTS);
    marks
}

/// The pixel-row centres `k + 0.5` a convex polygon (pixels) covers.
fn span_rows(p: &[Vec2]) -> Vec<f32> {
    let (lo, hi) = p.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), q| (l.min(q.y), h.max(q.y)));
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let (first, last) = ((lo - 0.5).ceil().max(-1.0), (hi - 0.5).floor().min(1e5));
    (first as i64..=last as i64).map(|k| k as f32 + 0.5).collect()
}

/// Where the row `y` crosses a convex polygon: its leftmost and rightmost points.
fn span(p: &[Vec2], y: f32) -> Option<(f32, f32)> {
    let (mut x0, mut x1) = (f32::INFINITY, f32::NEG_INFINITY);
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        if (a.y <= y && y <= b.y) || (b.y <= y && y <= a.y) {
            let x = if a.y == b.y { a.x.min(b.x) } else { a.x + (b.x - a.x) * (y - a.y) / (b.y - a.y) };
            let xe = if a.y == b.y { a.x.max(b.x) } else { x };
            x0 = x0.min(x);
            x1 = x1.max(xe);
        }
    }
    (x0 <= x1).then_some((x0, x1))
}
