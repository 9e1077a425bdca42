//! The CPU renderer: the frame drawn with tiny-skia (no antialiasing, so that
//! edges are sampled at pixel centres like the GPU rasteriser), from host
//! agent state. The same order and geometry as `shaders/render.wgsl`:
//! target rings, links, per agent (in id order) the barrier outline (in its
//! cluster's shade) then the agent's triangle (a threat in its group's), leaders.

use glam::Vec2;
use tiny_skia::{Color, FillRule, Paint, PathBuilder, PixmapMut, Stroke, Transform};

use super::{
    agent_color, agent_triangle, barrier_outline, leader_circles, palette, ring_circles, Camera, Circle, Frame,
    BARRIER_OUTLINE_SCALE, THREAT_SIZE,
};
use crate::cpu::build_grid::{build_grid, Grid};
use crate::obstacle::ObstacleSet;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

fn paint(color: [u8; 4]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(color[0], color[1], color[2], color[3]));
    p.anti_alias = false;
    p
}

/// Fills a triangle (pixel coordinates).
pub fn fill_triangle(pm: &mut PixmapMut, t: [Vec2; 3], color: [u8; 4]) {
    let mut pb = PathBuilder::new();
    pb.move_to(t[0].x, t[0].y);
    pb.line_to(t[1].x, t[1].y);
    pb.line_to(t[2].x, t[2].y);
    pb.close();
    if let Some(path) = pb.finish() {
        pm.fill_path(&path, &paint(color), FillRule::Winding, Transform::identity(), None);
    }
}

/// Strokes a one-pixel line segment (pixel coordinates).
pub fn stroke_segment(pm: &mut PixmapMut, s: &super::scene3::Segment) {
    let mut pb = PathBuilder::new();
    pb.move_to(s.a.x, s.a.y);
    pb.line_to(s.b.x, s.b.y);
    if let Some(path) = pb.finish() {
        pm.stroke_path(
            &path,
            &paint(s.color),
            &Stroke { width: 1.0, ..Stroke::default() },
            Transform::identity(),
            None,
        );
    }
}

/// Strokes a circle (pixel coordinates).
pub fn stroke_circle(pm: &mut PixmapMut, c: &Circle) {
    if let Some(path) = PathBuilder::from_circle(c.center.x, c.center.y, c.radius) {
        let stroke = Stroke { width: c.thickness, ..Stroke::default() };
        pm.stroke_path(&path, &paint(c.color), &stroke, Transform::identity(), None);
    }
}

/// The links drawn for agent `i`: the first `max_links` defense agents `j > i`
/// (in grid visit order) closer than the larger of the two communication
/// radii and, with `sight` (the scenario's obstacles where
/// `sensing.line_of_sight` is on), not cut by an obstacle: the links that are
/// up (issue 22; the network's per-step losses are not drawn).
pub fn links_of(
    i: usize,
    a: &Agents,
    grid: &Grid,
    (sc, sight): (&Scenario, Option<&ObstacleSet>),
    r: &[f32; 3],
    r_max: f32,
) -> Vec<usize> {
    let mut out = Vec::new();
    let p = a.pos[i];
    let ri = r[a.class[i] as usize];
    grid.visit(p, r_max, 0, |j, pj| {
        if j < a.n_defense && j > i && out.len() < sc.render.max_links as usize {
            let link = ri.max(r[a.class[j] as usize]);
            if (pj - p).length() < link && sight.is_none_or(|o| !crate::sight::occluded(o, p, pj)) {
                out.push(j);
            }
        }
    });
    out
}

/// Renders the frame of `agents` seen by `cam` (without the overlay: border, label, scale bar, legend).
pub fn render_cpu(sc: &Scenario, agents: &Agents, leaders: &Leaders, cam: &Camera) -> Frame {
    let (width, height) = (cam.width, cam.height);
    let mut frame = Frame { width, height, rgba: palette::BACKGROUND.repeat((width * height) as usize) };
    let mut pm = PixmapMut::from_bytes(&mut frame.rgba, width, height).expect("frame size");
    // The obstacles' discs under the rings, their spans and lines after the
    // links (the GPU's order: circles, links, segments, agents).
    let obstacles = super::obstacles::obstacle_marks(sc, cam, (0, 1));
    for c in obstacles.circles.iter().chain(&ring_circles(sc, cam, leaders)) {
        stroke_circle(&mut pm, c);
    }
    if sc.render.links && agents.n_defense > 0 {
        let derived = crate::cpu::Derived::new(sc);
        let mut grid = Grid::new(agents.len(), sc.cell_size());
        build_grid(&mut grid, &agents.pos, agents.n_defense);
        let line = paint(palette::LINK);
        let stroke = Stroke { width: 1.0, ..Stroke::default() };
        let set = sc.sensing.line_of_sight.then(|| ObstacleSet::new(&sc.obstacles, 2));
        for i in 0..agents.n_defense {
            for j in links_of(i, agents, &grid, (sc, set.as_ref()), &derived.r, derived.r_max) {
                let (p, q) = (cam.to_px(agents.pos[i]), cam.to_px(agents.pos[j]));
                let mut pb = PathBuilder::new();
                pb.move_to(p.x, p.y);
                pb.line_to(q.x, q.y);
                if let Some(path) = pb.finish() {
                    pm.stroke_path(&path, &line, &stroke, Transform::identity(), None);
                }
            }
        }
    }
    for seg in &obstacles.segments {
        stroke_segment(&mut pm, seg);
    }
    let s = sc.render.agent_size_px;
    for i in 0..agents.len() {
        let c = cam.to_px(agents.pos[i]);
        let defense = i < agents.n_defense;
        let size = if defense { s } else { s * THREAT_SIZE };
        if let Some(outline) = barrier_outline(agents.barrier[i]).filter(|_| defense) {
            fill_triangle(&mut pm, agent_triangle(c, agents.vel[i], size * BARRIER_OUTLINE_SCALE), outline);
        }
        let color = agent_color(agents.class[i], agents.alert[i] != 0);
        fill_triangle(&mut pm, agent_triangle(c, agents.vel[i], size), color);
    }
    for c in leader_circles(sc, cam, leaders) {
        stroke_circle(&mut pm, &c);
    }
    frame
}
