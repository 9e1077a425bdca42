//! The camera of a frame: world to pixels, and how it is chosen. Unless the
//! scenario fixes it (`render.camera_center`), the camera fits a world box
//! (every agent of the frame, or of every panel of a figure, and the target
//! rings drawn) into the frame's free area: inside the margins that keep an
//! agent's triangle, its barrier outline and the leader circles whole, right
//! of the legend and below the title band (see [`super::overlay::layout`]).

use glam::Vec2;

use super::{BARRIER_OUTLINE_SCALE, LEADER_RADIUS_PX, LEADER_STROKE_PX};
use crate::params::{DefenseModel, NUM_CLASSES};
use crate::scenario::Scenario;
use crate::state::Leaders;

/// An axis-aligned box in world coordinates (empty until a point is added).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower-left corner.
    pub lo: Vec2,
    /// Upper-right corner.
    pub hi: Vec2,
}

impl Default for Bounds {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Bounds {
    /// The box of no point.
    pub const EMPTY: Bounds = Bounds { lo: Vec2::splat(f32::INFINITY), hi: Vec2::splat(f32::NEG_INFINITY) };

    /// Whether no point was added.
    pub fn is_empty(&self) -> bool {
        !(self.lo.x <= self.hi.x && self.lo.y <= self.hi.y)
    }

    /// Grows the box to hold `p` (non-finite points are skipped: they cannot be drawn).
    pub fn add(&mut self, p: Vec2) {
        if p.is_finite() {
            self.lo = self.lo.min(p);
            self.hi = self.hi.max(p);
        }
    }

    /// Grows the box to hold a disk of radius `r` around `c`.
    pub fn add_disk(&mut self, c: Vec2, r: f32) {
        self.add(c - Vec2::splat(r));
        self.add(c + Vec2::splat(r));
    }

    /// Grows the box to hold every point of `ps`.
    pub fn add_all(&mut self, ps: &[Vec2]) {
        for &p in ps {
            self.add(p);
        }
    }

    /// The box holding both.
    pub fn union(self, o: Bounds) -> Bounds {
        Bounds { lo: self.lo.min(o.lo), hi: self.hi.max(o.hi) }
    }

    /// What a frame must show of a state: every agent, both leaders, and the
    /// target rings where they are drawn.
    pub fn of_frame(sc: &Scenario, leaders: &Leaders, pos: &[Vec2]) -> Bounds {
        let mut b = Bounds::EMPTY;
        b.add_all(pos);
        b.add(leaders.q_d);
        for (l, t) in leaders.threats().iter().zip(sc.threat_groups()) {
            if t.count > 0 {
                b.add(l.q);
            }
        }
        if sc.render.rings && sc.model == DefenseModel::Adaptive {
            for k in (0..NUM_CLASSES).filter(|&k| sc.defense.counts[k] > 0) {
                b.add_disk(leaders.q_d, sc.skin.r_target[k]);
            }
        }
        b
    }
}

/// Pixel margins of the area a fitted camera may use, from each edge of the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inset {
    /// From the left edge (the legend column and the agent margin).
    pub left: f32,
    /// From the top edge (the title band and the agent margin).
    pub top: f32,
    /// From the right edge.
    pub right: f32,
    /// From the bottom edge.
    pub bottom: f32,
}

/// Pixels an agent's drawing reaches beyond its position: the barrier
/// outline's tip (`BARRIER_OUTLINE_SCALE` agent half-lengths) or a leader
/// circle with its stroke, whichever is larger, plus 3 px of air.
pub fn agent_margin_px(agent_size_px: f32) -> f32 {
    (agent_size_px * BARRIER_OUTLINE_SCALE).max(LEADER_RADIUS_PX + 0.5 * LEADER_STROKE_PX) + 3.0
}

/// Maps world coordinates to pixels (y up in the world, down in the image).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// World point at the image centre.
    pub center: Vec2,
    /// Pixels per world unit.
    pub scale: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// Pixel coordinates (origin top-left, pixel centres at +0.5) of a world point.
    pub fn to_px(&self, p: Vec2) -> Vec2 {
        let d = (p - self.center) * self.scale;
        Vec2::new(self.width as f32 * 0.5 + d.x, self.height as f32 * 0.5 - d.y)
    }

    /// The camera that shows `b` as large as fits inside `inset` of a
    /// `width` x `height` frame, centred in that area. A box thinner than one
    /// world unit is widened to one unit (a single agent is not magnified without bound).
    pub fn fit(b: &Bounds, inset: &Inset, width: u32, height: u32) -> Camera {
        let b = if b.is_empty() { Bounds { lo: Vec2::ZERO, hi: Vec2::ZERO } } else { *b };
        let mid = 0.5 * (b.lo + b.hi);
        let size = (b.hi - b.lo).max(Vec2::ONE);
        let avail_w = (width as f32 - inset.left - inset.right).max(8.0);
        let avail_h = (height as f32 - inset.top - inset.bottom).max(8.0);
        let scale = (avail_w / size.x).min(avail_h / size.y);
        // The free area's centre in pixels, and the world point that lands there.
        let cx = inset.left + 0.5 * avail_w;
        let cy = inset.top + 0.5 * avail_h;
        let center = Vec2::new(mid.x - (cx - 0.5 * width as f32) / scale, mid.y + (cy - 0.5 * height as f32) / scale);
        Camera { center, scale, width, height }
    }

    /// The camera of a frame of `sc`: fixed when the scenario says so
    /// (`render.camera_center`, `render.camera_width` across the image);
    /// otherwise fitted to `b` inside `inset`.
    pub fn for_frame(sc: &Scenario, b: &Bounds, inset: &Inset, width: u32, height: u32) -> Camera {
        match sc.render.camera_center {
            Some(c) => {
                Camera { center: Vec2::new(c[0], c[1]), scale: width as f32 / sc.render.camera_width, width, height }
            }
            None => Camera::fit(b, inset, width, height),
        }
    }
}
