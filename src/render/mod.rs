//! Frames of the swarm, rendered off-screen: the picture's conventions (the
//! paper's figures: defense classes in three shades of red, dark to light;
//! threats blue; alerted agents gold; barrier units outlined; links within
//! communication radius; leaders as circles; target rings faint; with several
//! threat groups each in its own shade of blue, and with the clustered
//! analysis each cluster's barrier units in their own dark outline), the camera
//! ([`camera`]), the border, title, scale bar and legend ([`overlay`]), and
//! PNG output. Two renderers draw the same
//! picture: [`cpu::render_cpu`] (tiny-skia, no adapter needed) and the wgpu
//! renderer of the GPU backend ([`crate::gpu::render`]), which draws straight
//! from the simulation's storage buffers.

pub mod camera;
pub mod cpu;
pub mod cpu3;
pub mod dim;
pub mod obstacles;
pub mod overlay;
pub mod points;
pub mod scene3;
pub mod text;
pub mod view3;

use std::path::Path;

use crate::error::{Error, Result};
use crate::params::{MAX_CLUSTERS, MAX_THREAT_GROUPS, NUM_CLASSES, THREAT_CLASS};
use crate::scenario::Scenario;
use crate::state::Leaders;
use glam::Vec2;

pub use crate::params::RenderParams;
pub use camera::{Bounds, Camera, Inset};
pub use dim::Drawn;
pub use overlay::overlay;
pub use view3::{Bounds3, Camera3, View3, ViewKind};

/// RGBA colours (0..=255) of the picture.
pub mod palette {
    use crate::params::{MAX_CLUSTERS, MAX_THREAT_GROUPS};

    /// Background.
    pub const BACKGROUND: [u8; 4] = [255, 255, 255, 255];
    /// Defense classes, inner (darkest) to outer (lightest).
    pub const DEFENSE: [[u8; 4]; 3] = [[140, 0, 0, 255], [215, 40, 40, 255], [255, 140, 140, 255]];
    /// Alerted defense agents: gold, dark to light by class (a hue of their
    /// own, so an alerted agent is never mistaken for the dark inner class).
    pub const ALERTED: [[u8; 4]; 3] = [[180, 140, 0, 255], [225, 180, 0, 255], [250, 225, 0, 255]];
    /// Threat agents by group (`[[threats]]`, class `THREAT_CLASS + g`):
    /// shades of blue, group 0 first (royal blue, the one-group colour), then
    /// cerulean, navy and light blue, each at least 90 of 255 from the others
    /// in some channel.
    pub const THREAT_GROUPS: [[u8; 4]; MAX_THREAT_GROUPS] =
        [[30, 70, 220, 255], [0, 160, 200, 255], [20, 20, 120, 255], [120, 160, 255, 255]];
    /// Threat agents of group 0 (and of a one-group scenario).
    pub const THREAT: [u8; 4] = THREAT_GROUPS[0];
    /// Barrier-unit outline by cluster (a unit's `barrier` value is its
    /// cluster + 1): near-black for cluster 1 (every unit of the single
    /// analysis), then dark magenta, dark green and dark petrol: all dark rims
    /// around the light outer-class and gold triangles, each at least 90 of
    /// 255 from the others in some channel.
    pub const BARRIER_CLUSTERS: [[u8; 4]; MAX_CLUSTERS] =
        [[20, 20, 20, 255], [140, 0, 110, 255], [0, 110, 40, 255], [0, 90, 130, 255]];
    /// Barrier-unit outline of cluster 1 (the single analysis' only one).
    pub const BARRIER: [u8; 4] = BARRIER_CLUSTERS[0];
    /// Links between agents within communication radius.
    pub const LINK: [u8; 4] = [200, 200, 200, 255];
    /// Target rings.
    pub const RING: [u8; 4] = [225, 225, 225, 255];
    /// Obstacles (issue 22): a warm grey, darker than the links and rings,
    /// lighter than every agent colour.
    pub const OBSTACLE: [u8; 4] = [176, 164, 146, 255];
    /// Target shells' outlines in a 3-D frame (darker than the rings: agents
    /// fill the disc inside each, so the outline must read over them).
    pub const SHELL: [u8; 4] = [170, 170, 170, 255];
    /// Defense leader circle.
    pub const DEFENSE_LEADER: [u8; 4] = [200, 0, 0, 255];
    /// Threat leader circle by group: each a darker shade of its group's colour.
    pub const THREAT_LEADERS: [[u8; 4]; MAX_THREAT_GROUPS] =
        [[0, 40, 200, 255], [0, 110, 150, 255], [0, 0, 70, 255], [60, 110, 230, 255]];
    /// Threat leader circle of group 0.
    pub const THREAT_LEADER: [u8; 4] = THREAT_LEADERS[0];
    /// Text.
    pub const TEXT: [u8; 4] = [20, 20, 20, 255];
}

/// Colour of agent of `class` (a threat of group `class - THREAT_CLASS`
/// when `class >= THREAT_CLASS`).
pub fn agent_color(class: u32, alerted: bool) -> [u8; 4] {
    let k = class as usize;
    if class >= THREAT_CLASS {
        threat_color(class - THREAT_CLASS)
    } else if alerted {
        palette::ALERTED[k]
    } else {
        palette::DEFENSE[k]
    }
}

/// Colour of threat group `group` (the last shade for an out-of-range group,
/// as `shaders/render.wgsl` clamps it).
pub fn threat_color(group: u32) -> [u8; 4] {
    palette::THREAT_GROUPS[(group as usize).min(MAX_THREAT_GROUPS - 1)]
}

/// The barrier outline of a defense agent whose `barrier` value is `barrier`
/// (its cluster + 1; 0: not a barrier unit, no outline). Clusters past the
/// palette's last take its last shade, as `shaders/render.wgsl` clamps them.
pub fn barrier_outline(barrier: u32) -> Option<[u8; 4]> {
    let k = barrier.checked_sub(1)? as usize;
    Some(palette::BARRIER_CLUSTERS[k.min(MAX_CLUSTERS - 1)])
}

/// The camera of a frame: fixed when the scenario says so; else fitted to
/// `shared` (the box every panel of a figure shares) when given, or to the
/// state itself (every agent in `pos`, both leaders, the rings drawn), inside
/// the overlay's inset.
pub fn frame_camera(
    sc: &Scenario,
    leaders: &Leaders,
    pos: &[Vec2],
    shared: Option<&Bounds>,
    width: u32,
    height: u32,
) -> Camera {
    let b = match shared {
        Some(b) => *b,
        None => Bounds::of_frame(sc, leaders, pos),
    };
    Camera::for_frame(sc, &b, &overlay::layout(sc, width, height).inset, width, height)
}

/// Triangle of an agent at pixel `c` heading along `v` (world velocity; +x
/// when at rest), half-length `s` pixels: tip, then the two back corners.
pub fn agent_triangle(c: Vec2, v: Vec2, s: f32) -> [Vec2; 3] {
    // Image y points down: flip the world heading.
    let dir = if v.length_squared() > 0.0 { Vec2::new(v.x, -v.y).normalize() } else { Vec2::X };
    let perp = Vec2::new(-dir.y, dir.x);
    [c + dir * s, c - dir * (0.6 * s) + perp * (0.55 * s), c - dir * (0.6 * s) - perp * (0.55 * s)]
}

/// Scale of the barrier outline triangle relative to the agent's.
pub const BARRIER_OUTLINE_SCALE: f32 = 1.7;
/// Half-length of a threat triangle relative to a defense one.
pub const THREAT_SIZE: f32 = 0.85;
/// Radius of a leader's circle (pixels).
pub const LEADER_RADIUS_PX: f32 = 7.0;
/// Stroke width of a leader's circle (pixels).
pub const LEADER_STROKE_PX: f32 = 2.5;

/// A circle drawn as a ring of `thickness` pixels: (centre px, radius px, thickness px, colour).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circle {
    /// Centre in pixels.
    pub center: Vec2,
    /// Radius in pixels.
    pub radius: f32,
    /// Stroke width in pixels.
    pub thickness: f32,
    /// Colour.
    pub color: [u8; 4],
}

/// The target rings (if on), drawn first.
pub fn ring_circles(sc: &Scenario, cam: &Camera, leaders: &Leaders) -> Vec<Circle> {
    if !sc.render.rings || sc.model != crate::params::DefenseModel::Adaptive {
        return Vec::new();
    }
    (0..NUM_CLASSES)
        .filter(|&k| sc.defense.counts[k] > 0)
        .map(|k| Circle {
            center: cam.to_px(leaders.q_d),
            radius: sc.skin.r_target[k] * cam.scale,
            thickness: 1.5,
            color: palette::RING,
        })
        .collect()
}

/// The two leaders' circles, drawn last.
pub fn leader_circles(sc: &Scenario, cam: &Camera, leaders: &Leaders) -> Vec<Circle> {
    let threats: Vec<Vec2> = leaders.threats().iter().map(|l| cam.to_px(l.q)).collect();
    leader_circles_at(sc, cam.to_px(leaders.q_d), &threats)
}

/// The leaders' circles with the defense leader at pixel `q_d` and each used
/// threat group's leader at `threats[g]` (pixels): the defense leader's, then
/// those of the groups that have agents.
pub fn leader_circles_at(sc: &Scenario, q_d: Vec2, threats: &[Vec2]) -> Vec<Circle> {
    let circle = |center, color| Circle { center, radius: LEADER_RADIUS_PX, thickness: LEADER_STROKE_PX, color };
    let mut v = vec![circle(q_d, palette::DEFENSE_LEADER)];
    for (g, (&q, t)) in threats.iter().zip(sc.threat_groups()).enumerate() {
        if t.count > 0 {
            v.push(circle(q, palette::THREAT_LEADERS[g.min(MAX_THREAT_GROUPS - 1)]));
        }
    }
    v
}

/// An RGBA8 image, row-major, no padding.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba: Vec<u8>,
}

impl Frame {
    /// Writes the frame as PNG, atomically; returns the digest of the bytes
    /// written ([`crate::ledger::digest`]).
    pub fn write_png(&self, path: &Path) -> Result<String> {
        let mut bytes = Vec::new();
        image::RgbaImage::from_raw(self.width, self.height, self.rgba.clone())
            .expect("frame buffer matches its size")
            .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
            .map_err(|e| Error::Io {
                path: path.to_path_buf(),
                action: "encoding PNG",
                source: std::io::Error::other(e),
            })?;
        crate::output::write_atomic(path, &bytes)?;
        Ok(crate::ledger::digest(&bytes))
    }
}

/// Which steps get a frame (`--frames every=N` or `--frames at=a,b,c`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FrameSchedule {
    /// Every N steps (and step 0).
    Every(u32),
    /// At the listed steps.
    At(Vec<u32>),
}

impl FrameSchedule {
    /// Parses `every=N` or `at=a,b,c`; `steps` bounds the listed steps.
    pub fn parse(s: &str, steps: u32) -> Result<Self> {
        let bad = |message: String| Error::BadOption { option: "--frames", message };
        let (k, v) = s.split_once('=').ok_or_else(|| bad(format!("`{s}`: expected every=N or at=STEP,STEP,...")))?;
        match k.trim() {
            "every" => {
                let n: u32 =
                    v.trim().parse().map_err(|_| bad(format!("every={v}: N must be an integer in [1, {steps}]")))?;
                if n == 0 || n > steps.max(1) {
                    return Err(bad(format!("every={n}: N must be an integer in [1, {steps}]")));
                }
                Ok(FrameSchedule::Every(n))
            }
            "at" => {
                let mut list = Vec::new();
                for t in v.split(',') {
                    let x: u32 = t
                        .trim()
                        .parse()
                        .map_err(|_| bad(format!("at=...{t}...: steps must be integers in [0, {steps}]")))?;
                    if x > steps {
                        return Err(bad(format!("at=...{x}...: steps must be integers in [0, {steps}]")));
                    }
                    list.push(x);
                }
                list.sort_unstable();
                list.dedup();
                Ok(FrameSchedule::At(list))
            }
            other => Err(bad(format!("`{other}`: expected every=N or at=STEP,STEP,..."))),
        }
    }

    /// Whether step `t` gets a frame.
    pub fn contains(&self, t: u32) -> bool {
        match self {
            FrameSchedule::Every(n) => t % n == 0,
            FrameSchedule::At(v) => v.binary_search(&t).is_ok(),
        }
    }
}

/// Parses `--size WxH` (each side in [64, 8192]).
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || Error::BadOption {
        option: "--size",
        message: format!("`{s}`: expected WIDTHxHEIGHT with each side an integer in [64, 8192], e.g. 800x600"),
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Image difference of two frames of equal size: (mean absolute channel
/// difference in 0..=255, fraction of pixels whose largest channel difference exceeds 64).
pub fn frame_difference(a: &Frame, b: &Frame) -> (f64, f64) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut sum = 0u64;
    let mut far = 0usize;
    for (p, q) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
        let mut m = 0u8;
        for c in 0..3 {
            let d = p[c].abs_diff(q[c]);
            sum += d as u64;
            m = m.max(d);
        }
        far += (m > 64) as usize;
    }
    let px = (a.width * a.height) as f64;
    (sum as f64 / (3.0 * px), far as f64 / px)
}

/// A difference image: black where equal, bright where frames differ.
pub fn difference_image(a: &Frame, b: &Frame) -> Frame {
    let rgba = a
        .rgba
        .chunks_exact(4)
        .zip(b.rgba.chunks_exact(4))
        .flat_map(|(p, q)| {
            let d = (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0);
            [d, d, d, 255]
        })
        .collect();
    Frame { width: a.width, height: a.height, rgba }
}
