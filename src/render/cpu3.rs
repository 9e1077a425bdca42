//! The CPU renderer of a 3-D frame (tiny-skia, no antialiasing, as the
//! planar one): each view drawn into a sub-frame of its own in the order of
//! [`super::scene3`] (shells' outlines and waypoints, paths, the agents back
//! to front, leaders), the sub-frames placed side by side, then the overlay
//! ([`overlay3`]: the planar overlay's border, title, shared scale bar and
//! legend, plus each view's label and a separator between the views). The
//! twin of the GPU's 3-D drawing (`shaders/render.wgsl` composed in 3-D).

use glam::{Vec2, Vec3A};
use tiny_skia::PixmapMut;

use super::cpu::{fill_triangle, stroke_circle, stroke_segment};
use super::scene3::{depth_order, view_scene};
use super::view3::{depth_cue, layout3, Camera3, View3};
use super::{agent_color, agent_triangle, barrier_outline, palette, text, Frame, BARRIER_OUTLINE_SCALE, THREAT_SIZE};
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

/// `color`'s RGB multiplied by `shade` (rounded), its alpha kept: the depth cue's darkening.
pub fn shaded(color: [u8; 4], shade: f32) -> [u8; 4] {
    let s = |c: u8| (c as f32 * shade).round().clamp(0.0, 255.0) as u8;
    [s(color[0]), s(color[1]), s(color[2]), color[3]]
}

/// Draws agent `i` of `agents` into `pm` as `view` sees it: its barrier
/// outline (scaled by the depth cue's size), then its triangle (scaled and
/// shaded by the cue), heading along its velocity in the view's plane.
fn draw_agent(pm: &mut PixmapMut, sc: &Scenario, view: &View3, agents: &Agents<Vec3A>, i: usize) {
    let p = agents.pos[i];
    if !p.is_finite() {
        return;
    }
    let (shade, size_f) = depth_cue(view.nearness(p));
    let c = view.to_px(p);
    let heading = view.plane(agents.vel[i]);
    let defense = i < agents.n_defense;
    let size = sc.render.agent_size_px * if defense { 1.0 } else { THREAT_SIZE } * size_f;
    if let Some(outline) = barrier_outline(agents.barrier[i]).filter(|_| defense) {
        fill_triangle(pm, agent_triangle(c, heading, size * BARRIER_OUTLINE_SCALE), outline);
    }
    let color = shaded(agent_color(agents.class[i], agents.alert[i] != 0), shade);
    fill_triangle(pm, agent_triangle(c, heading, size), color);
}

/// One view's sub-frame.
fn render_view(
    sc: &Scenario,
    view: &View3,
    agents: &Agents<Vec3A>,
    leaders: &Leaders<Vec3A>,
    paths: &[Vec<Vec3A>],
) -> Frame {
    let (width, height) = (view.cam.width, view.cam.height);
    let mut frame = Frame { width, height, rgba: palette::BACKGROUND.repeat((width * height) as usize) };
    let mut pm = PixmapMut::from_bytes(&mut frame.rgba, width, height).expect("sub-frame size");
    let scene = view_scene(sc, view, leaders, paths);
    for c in &scene.under {
        stroke_circle(&mut pm, c);
    }
    for s in &scene.segments {
        stroke_segment(&mut pm, s);
    }
    for i in depth_order(view, &agents.pos) {
        draw_agent(&mut pm, sc, view, agents, i as usize);
    }
    for c in &scene.over {
        stroke_circle(&mut pm, c);
    }
    frame
}

/// Places the views' sub-frames side by side into one frame (each at its first column).
pub fn compose_views(cam: &Camera3, views: &[Frame; 2]) -> Frame {
    let (w, h) = (cam.width, cam.height);
    let mut out = Frame { width: w, height: h, rgba: palette::BACKGROUND.repeat((w * h) as usize) };
    for (v, f) in cam.views.iter().zip(views) {
        let row = 4 * f.width as usize;
        for y in 0..h.min(f.height) as usize {
            let dst = 4 * (y * w as usize + v.x0 as usize);
            let n = row.min(4 * (w - v.x0) as usize);
            out.rgba[dst..dst + n].copy_from_slice(&f.rgba[y * row..y * row + n]);
        }
    }
    out
}

/// Renders the 3-D frame of `agents` seen by `cam` (without the overlay), the
/// threat groups' paths through the scenario's waypoints.
pub fn render_cpu_3d(sc: &Scenario, agents: &Agents<Vec3A>, leaders: &Leaders<Vec3A>, cam: &Camera3) -> Frame {
    render_cpu_3d_with_paths(sc, agents, leaders, cam, &super::points::waypoints_3d(sc))
}

/// [`render_cpu_3d`] with the threat groups' paths given (waypoints per group).
pub fn render_cpu_3d_with_paths(
    sc: &Scenario,
    agents: &Agents<Vec3A>,
    leaders: &Leaders<Vec3A>,
    cam: &Camera3,
    paths: &[Vec<Vec3A>],
) -> Frame {
    let views = cam.views.map(|v| render_view(sc, &v, agents, leaders, paths));
    compose_views(cam, &views)
}

/// Colour of the separator between the views and of the view labels' cue note.
pub const SEPARATOR: [u8; 4] = [200, 200, 200, 255];
/// The depth cue's note, right of the side view's label.
pub const CUE_NOTE: &str = "farther: darker, smaller";

/// Adds the overlay of a 3-D frame: the planar overlay (border, step label,
/// the scale bar at the views' shared scale, legend), each view's label above
/// it, the depth cue's note, and a separator line between the views.
pub fn overlay3(frame: &mut Frame, step: u32, sc: &Scenario, cam: &Camera3) {
    let lay = layout3(sc, frame.width, frame.height);
    let lf = 0.8 * lay.base.font_px;
    let sep = cam.views[1].x0;
    let y0 = (lay.label_baseline - lf).max(0.0) as u32;
    for y in y0..frame.height {
        let i = 4 * (y * frame.width + sep) as usize;
        frame.rgba[i..i + 4].copy_from_slice(&SEPARATOR);
    }
    super::overlay(frame, step, sc, &cam.frame_camera());
    let mut pm = PixmapMut::from_bytes(&mut frame.rgba, frame.width, frame.height).expect("frame size");
    let m = super::camera::agent_margin_px(sc.render.agent_size_px);
    let label_x = |k: usize| (cam.views[k].x0 as f32 + lay.insets[k].left - m).max(6.0);
    for (k, v) in cam.views.iter().enumerate() {
        text::draw_text(&mut pm, v.kind.label(), Vec2::new(label_x(k), lay.label_baseline), lf, palette::TEXT);
    }
    let label_end = label_x(1) + text::text_width(cam.views[1].kind.label(), lf) + 16.0;
    let note_w = text::text_width(CUE_NOTE, lf);
    let note_x = frame.width as f32 - 12.0 - note_w;
    if note_x > label_end {
        text::draw_text(&mut pm, CUE_NOTE, Vec2::new(note_x, lay.label_baseline), lf, [110, 110, 110, 255]);
    }
}
