//! What one view of a 3-D frame draws, decided once for both renderers: the
//! target shells as their outline circles (an orthographic view of a sphere
//! is a disc of its radius, so each shell's silhouette is the circle of its
//! target radius about `q_d`), the threat groups' paths (segments between
//! their waypoints, a small circle at each), the agents back to front, and
//! the leaders' circles. The agents' order: by depth toward the viewer,
//! farthest first, ties by agent id ([`depth_order`]), so that a nearer agent
//! is drawn over a farther one and the order is deterministic; the GPU draws
//! its instances in the same order (uploaded as an index buffer).
//!
//! No links are drawn in 3-D: the links of a shell, projected, fill the disc
//! inside its outline with a web that hides the depth order and the
//! barrier's cap; the outlines and the depth cue carry the structure.

use glam::{Vec2, Vec3A};

use super::view3::View3;
use super::{leader_circles_at, palette, Circle};
pub use crate::gpu::draw::MAX_PATH_POINTS;
use crate::params::{DefenseModel, MAX_THREAT_GROUPS, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::state::Leaders;

/// Radius of a waypoint's circle (pixels).
pub const WAYPOINT_RADIUS_PX: f32 = 3.5;
/// Stroke width of a waypoint's circle and of the target shells' outlines (pixels).
pub const OUTLINE_STROKE_PX: f32 = 1.5;

/// A line segment in sub-frame pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: Vec2,
    /// The other end.
    pub b: Vec2,
    /// Colour.
    pub color: [u8; 4],
}

/// Everything of one view but the agents: the circles drawn under the
/// agents (shells, then waypoints), the path segments, and the circles drawn
/// over them (the leaders).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewScene {
    /// Drawn first: the shells' outlines, then the waypoints' circles.
    pub under: Vec<Circle>,
    /// Drawn next: the threat paths.
    pub segments: Vec<Segment>,
    /// Drawn last, over the agents: the leaders.
    pub over: Vec<Circle>,
}

/// The colour of threat group `g`'s path: its leader's shade, halfway to white.
pub fn path_color(g: usize) -> [u8; 4] {
    let c = palette::THREAT_LEADERS[g.min(MAX_THREAT_GROUPS - 1)];
    [
        (c[0] as u16 + 255).div_ceil(2) as u8,
        (c[1] as u16 + 255).div_ceil(2) as u8,
        (c[2] as u16 + 255).div_ceil(2) as u8,
        255,
    ]
}

/// The view's scene of `sc` with `leaders`, the threat groups following `paths` (waypoints per group).
pub fn view_scene(sc: &Scenario, view: &View3, leaders: &Leaders<Vec3A>, paths: &[Vec<Vec3A>]) -> ViewScene {
    // The obstacles first: their discs under the shells, their spans and lines
    // before the paths.
    let (u, v, _, _) = view.kind.axes();
    let obstacles = super::obstacles::obstacle_marks(sc, &view.cam, (u, v));
    let mut under = obstacles.circles;
    if sc.render.rings && sc.model == DefenseModel::Adaptive {
        for k in (0..NUM_CLASSES).filter(|&k| sc.defense.counts[k] > 0) {
            under.push(Circle {
                center: view.to_px(leaders.q_d),
                radius: sc.skin.r_target[k] * view.cam.scale,
                thickness: OUTLINE_STROKE_PX,
                color: palette::SHELL,
            });
        }
    }
    let mut segments = obstacles.segments;
    let mut points = 0;
    for (g, (t, path)) in sc.threat_groups().iter().zip(paths).enumerate() {
        if t.count == 0 {
            continue;
        }
        // At most MAX_PATH_POINTS waypoints (and segments) in all, as the GPU draws.
        let path = &path[..path.len().min(MAX_PATH_POINTS - points)];
        points += path.len();
        let color = path_color(g);
        for w in path.windows(2) {
            segments.push(Segment { a: view.to_px(w[0]), b: view.to_px(w[1]), color });
        }
        for &w in path {
            under.push(Circle {
                center: view.to_px(w),
                radius: WAYPOINT_RADIUS_PX,
                thickness: OUTLINE_STROKE_PX,
                color,
            });
        }
    }
    let threats: Vec<Vec2> = leaders.threats().iter().map(|l| view.to_px(l.q)).collect();
    let over = leader_circles_at(sc, view.to_px(leaders.q_d), &threats);
    ViewScene { under, segments, over }
}

/// The agents' drawing order in `view`: farthest from the viewer first, ties
/// (equal depth) by id; non-finite depths first (they are not drawn).
pub fn depth_order(view: &View3, pos: &[Vec3A]) -> Vec<u32> {
    let mut keyed: Vec<(f32, u32)> = pos.iter().enumerate().map(|(i, &p)| (view.depth(p), i as u32)).collect();
    keyed.sort_by(|a, b| {
        let nan = |x: f32| !x.is_finite();
        nan(b.0).cmp(&nan(a.0)).then(a.0.total_cmp(&b.0)).then(a.1.cmp(&b.1))
    });
    keyed.into_iter().map(|(_, i)| i).collect()
}
