//! The camera of a 3-D frame: two orthographic views side by side in one
//! image, a top view (x-y, seen from +z) left and a side view (x-z, seen from
//! -y) right, at ONE scale (a length reads the same in both, so the scale bar
//! is shared). Each view is drawn as a sub-frame of its own (the frame's
//! columns `x0..x0 + cam.width`) by a planar [`Camera`] over the view's plane
//! coordinates, and carries the depth range (the box's far and near faces
//! along its line of sight) that the depth cue is read against. Unless the
//! scenario fixes it (`render.camera_center`), the camera fits a 3-D box
//! ([`Bounds3`]: every agent, both leaders and the target shells) into each
//! view's free area (right of the legend, below the title and the view labels,
//! see [`layout3`]); the frames of a run or of a figure's panel share it, as in 2-D.

use glam::{Vec2, Vec3A};

use super::camera::{agent_margin_px, Camera, Inset};
use super::overlay::{layout, Layout};
use crate::params::{DefenseModel, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::state::Leaders;

/// An axis-aligned box in 3-D world coordinates (empty until a point is added).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds3 {
    /// The lowest corner.
    pub lo: Vec3A,
    /// The highest corner.
    pub hi: Vec3A,
}

impl Default for Bounds3 {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Bounds3 {
    /// The box of no point.
    pub const EMPTY: Bounds3 = Bounds3 { lo: Vec3A::splat(f32::INFINITY), hi: Vec3A::splat(f32::NEG_INFINITY) };

    /// Whether no point was added.
    pub fn is_empty(&self) -> bool {
        !self.lo.cmple(self.hi).all()
    }

    /// Grows the box to hold `p` (non-finite points are skipped: they cannot be drawn).
    pub fn add(&mut self, p: Vec3A) {
        if p.is_finite() {
            self.lo = self.lo.min(p);
            self.hi = self.hi.max(p);
        }
    }

    /// Grows the box to hold a ball of radius `r` about `c`.
    pub fn add_ball(&mut self, c: Vec3A, r: f32) {
        self.add(c - Vec3A::splat(r));
        self.add(c + Vec3A::splat(r));
    }

    /// The box holding both.
    pub fn union(self, o: Bounds3) -> Bounds3 {
        Bounds3 { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }

    /// What a 3-D frame must show of a state: every agent, both leaders, and
    /// the target shells where they are drawn (as in 2-D, the threats'
    /// waypoints are not fitted: a path may run out of the frame).
    pub fn of_frame(sc: &Scenario, leaders: &Leaders<Vec3A>, pos: &[Vec3A]) -> Bounds3 {
        let mut b = Bounds3::EMPTY;
        for &p in pos {
            b.add(p);
        }
        b.add(leaders.q_d);
        for (l, t) in leaders.threats().iter().zip(sc.threat_groups()) {
            if t.count > 0 {
                b.add(l.q);
            }
        }
        if sc.render.rings && sc.model == DefenseModel::Adaptive {
            for k in (0..NUM_CLASSES).filter(|&k| sc.defense.counts[k] > 0) {
                b.add_ball(leaders.q_d, sc.skin.r_target[k]);
            }
        }
        b
    }
}

/// Which of the two views.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewKind {
    /// The top view: x right, y up, seen from +z (larger z is nearer).
    Top,
    /// The side view: x right, z up, seen from -y (smaller y is nearer), so
    /// that x, z and the line of sight +y form a right-handed frame.
    Side,
}

impl ViewKind {
    /// Both views, left to right.
    pub const ALL: [ViewKind; 2] = [ViewKind::Top, ViewKind::Side];

    /// (the plane's horizontal axis, its vertical axis, the depth axis, the
    /// sign that makes depth grow toward the viewer).
    pub fn axes(self) -> (usize, usize, usize, f32) {
        match self {
            ViewKind::Top => (0, 1, 2, 1.0),
            ViewKind::Side => (0, 2, 1, -1.0),
        }
    }

    /// The view's label, drawn above it.
    pub fn label(self) -> &'static str {
        match self {
            ViewKind::Top => "top, x-y (from +z)",
            ViewKind::Side => "side, x-z (from -y)",
        }
    }
}

/// The depth cue's darkest shade (the farthest agents' colour is multiplied by it).
pub const SHADE_FAR: f32 = 0.55;
/// The depth cue's smallest size (the farthest agents' triangles are scaled by it).
pub const SIZE_FAR: f32 = 0.7;

/// One view of a 3-D frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View3 {
    /// Which view.
    pub kind: ViewKind,
    /// The planar camera of the view's sub-frame (its size is the sub-frame's).
    pub cam: Camera,
    /// The sub-frame's first column in the frame.
    pub x0: u32,
    /// Depth (toward the viewer) of the farthest point the cue distinguishes.
    pub far: f32,
    /// Depth of the nearest.
    pub near: f32,
}

impl View3 {
    /// The point's coordinates in the view's plane (world units).
    pub fn plane(&self, p: Vec3A) -> Vec2 {
        let (u, v, _, _) = self.kind.axes();
        Vec2::new(p[u], p[v])
    }

    /// The point's depth toward the viewer (world units).
    pub fn depth(&self, p: Vec3A) -> f32 {
        let (_, _, d, sign) = self.kind.axes();
        sign * p[d]
    }

    /// Where the point lies between the far (0) and the near (1) face of the
    /// camera's box, clamped; 1 when the box has no depth.
    pub fn nearness(&self, p: Vec3A) -> f32 {
        let span = self.near - self.far;
        if span > 0.0 {
            ((self.depth(p) - self.far) / span).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// The sub-frame pixel of a world point.
    pub fn to_px(&self, p: Vec3A) -> Vec2 {
        self.cam.to_px(self.plane(p))
    }
}

/// The (shade, size) factors of the depth cue at `nearness` (0 far, 1 near):
/// linear from ([`SHADE_FAR`], [`SIZE_FAR`]) to (1, 1).
pub fn depth_cue(nearness: f32) -> (f32, f32) {
    (SHADE_FAR + (1.0 - SHADE_FAR) * nearness, SIZE_FAR + (1.0 - SIZE_FAR) * nearness)
}

/// The camera of a 3-D frame: both views and their shared scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera3 {
    /// The top view (left), then the side view (right).
    pub views: [View3; 2],
    /// Pixels per world unit, in both views.
    pub scale: f32,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
}

/// Where a 3-D frame's parts go: the 2-D overlay's layout (title band, scale
/// bar, legend column), the view labels' baseline, each view's sub-frame
/// (first column, width) and the inset a fitted camera keeps clear of in it.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout3 {
    /// The planar layout of the whole frame (title, scale bar, legend).
    pub base: Layout,
    /// Baseline of the view labels (pixels from the top).
    pub label_baseline: f32,
    /// Each view's sub-frame: (first column, width).
    pub columns: [(u32, u32); 2],
    /// Each view's inset inside its sub-frame.
    pub insets: [Inset; 2],
}

/// Pixels between the two views' free areas (a separator line runs down the middle).
pub const VIEW_GAP_PX: f32 = 6.0;

/// The layout of a `width` x `height` 3-D frame of `sc`: the area right of
/// the legend is split into two equal free areas, one per view; the top
/// view's sub-frame also holds the legend column.
pub fn layout3(sc: &Scenario, width: u32, height: u32) -> Layout3 {
    let base = layout(sc, width, height);
    let m = agent_margin_px(sc.render.agent_size_px);
    let lf = 0.8 * base.font_px;
    // The view labels' row lies below the title band.
    let band = base.inset.top - m;
    let label_baseline = band + lf + 2.0;
    let top = label_baseline + 0.35 * lf + m;
    let free = (width as f32 - base.legend_px - 1.0).max(16.0);
    let split = (base.legend_px + 0.5 * free).round().clamp(1.0, width as f32 - 1.0) as u32;
    let columns = [(0, split), (split, width - split)];
    let half_gap = 0.5 * VIEW_GAP_PX;
    let insets = [
        Inset { left: base.legend_px + m, top, right: half_gap + m, bottom: 1.0 + m },
        Inset { left: half_gap + m, top, right: 1.0 + m, bottom: 1.0 + m },
    ];
    Layout3 { base, label_baseline, columns, insets }
}

impl Camera3 {
    /// The camera showing `b` in both views of `lay` at one scale, as large as
    /// fits in both free areas, each view centred in its own (a box thinner
    /// than one world unit is widened to one unit, as in 2-D).
    pub fn fit(b: &Bounds3, lay: &Layout3, width: u32, height: u32) -> Camera3 {
        let b = if b.is_empty() { Bounds3 { lo: Vec3A::ZERO, hi: Vec3A::ZERO } } else { *b };
        let size = (b.hi - b.lo).max(Vec3A::ONE);
        let mid = 0.5 * (b.lo + b.hi);
        let avail = |k: usize| {
            let i = &lay.insets[k];
            let w = lay.columns[k].1 as f32;
            ((w - i.left - i.right).max(8.0), (height as f32 - i.top - i.bottom).max(8.0))
        };
        let mut scale = f32::INFINITY;
        for (k, kind) in ViewKind::ALL.into_iter().enumerate() {
            let (u, v, _, _) = kind.axes();
            let (aw, ah) = avail(k);
            scale = scale.min((aw / size[u]).min(ah / size[v]));
        }
        let views = std::array::from_fn(|k| {
            let kind = ViewKind::ALL[k];
            let (u, v, d, sign) = kind.axes();
            let (aw, ah) = avail(k);
            let (w, i) = (lay.columns[k].1, &lay.insets[k]);
            // The free area's centre in sub-frame pixels, and the plane point that lands there.
            let (cx, cy) = (i.left + 0.5 * aw, i.top + 0.5 * ah);
            let center = Vec2::new(mid[u] - (cx - 0.5 * w as f32) / scale, mid[v] + (cy - 0.5 * height as f32) / scale);
            let (far, near) = if sign > 0.0 { (b.lo[d], b.hi[d]) } else { (-b.hi[d], -b.lo[d]) };
            View3 { kind, cam: Camera { center, scale, width: w, height }, x0: lay.columns[k].0, far, near }
        });
        Camera3 { views, scale, width, height }
    }

    /// The camera of a 3-D frame of `sc`: fixed when the scenario says so
    /// (`render.camera_center`, a 3-D point, with `render.camera_width`
    /// across each view, and the cue over a cube of that side about the
    /// centre); otherwise fitted to `b`.
    pub fn for_frame(sc: &Scenario, b: &Bounds3, width: u32, height: u32) -> Camera3 {
        let lay = layout3(sc, width, height);
        match super::points::camera_center_3d(sc) {
            Some(c) => {
                let half = 0.5 * sc.render.camera_width;
                let mut cube = Bounds3::EMPTY;
                cube.add_ball(c, half);
                let mut cam = Camera3::fit(&cube, &lay, width, height);
                for (k, v) in cam.views.iter_mut().enumerate() {
                    let w = lay.columns[k].1;
                    let scale = w as f32 / sc.render.camera_width;
                    v.cam = Camera { center: v.plane(c), scale, width: w, height };
                }
                cam.scale = cam.views[0].cam.scale.min(cam.views[1].cam.scale);
                for v in &mut cam.views {
                    v.cam.scale = cam.scale;
                }
                cam
            }
            None => Camera3::fit(b, &lay, width, height),
        }
    }

    /// The planar camera of the whole frame at the views' scale: what the
    /// overlay's scale bar reads (its centre is not used).
    pub fn frame_camera(&self) -> Camera {
        Camera { center: Vec2::ZERO, scale: self.scale, width: self.width, height: self.height }
    }
}
