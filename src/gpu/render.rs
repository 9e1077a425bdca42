//! The off-screen wgpu renderer of the GPU backend: what a frame shows (the
//! camera's view, the palette, the rings and leaders) handed to the
//! simulation's drawing ([`crate::gpu::draw`]). The twin of
//! [`crate::render::cpu::render_cpu`]; for 3-D frames ([`GpuFrames3`]) of
//! [`crate::render::cpu3::render_cpu_3d`].

use crate::error::Result;
use crate::gpu::draw::{Draws, GpuRenderer, RendererSpec};
pub use crate::gpu::draw::{GpuCircle, GpuSegment, GpuView};
use crate::gpu::shader::Dim;
use crate::gpu::sim::GpuSim;
use crate::render::{leader_circles, palette, ring_circles, Camera, Circle, Frame, BARRIER_OUTLINE_SCALE, THREAT_SIZE};
use crate::scenario::Scenario;

mod frames3;
pub use frames3::GpuFrames3;

pub(crate) fn unorm(c: [u8; 4]) -> [f32; 4] {
    c.map(|x| x as f32 / 255.0)
}

impl From<&Circle> for GpuCircle {
    fn from(c: &Circle) -> Self {
        GpuCircle {
            center: c.center.into(),
            radius: c.radius,
            thickness: c.thickness,
            color: unorm(c.color),
            _pad: Default::default(),
        }
    }
}

/// The WGSL `View` of a planar frame of `sc` seen by `cam` (`n_defense`
/// defense agents; the plane x-y, no depth cue, agents in id order).
pub(crate) fn view_of(sc: &Scenario, cam: &Camera, n_defense: usize) -> GpuView {
    GpuView {
        n_defense: n_defense as u32,
        axis_u: 0,
        axis_v: 1,
        axis_d: 0,
        depth_sign: 1.0,
        depth_far: 0.0,
        depth_near: 0.0,
        shade_far: 1.0,
        size_far: 1.0,
        cue: 0,
        sorted: 0,
        center: cam.center.into(),
        scale: cam.scale,
        size_px: sc.render.agent_size_px,
        viewport: [cam.width as f32, cam.height as f32],
        max_links: sc.render.max_links.max(1),
        threat_size: THREAT_SIZE,
        outline_scale: BARRIER_OUTLINE_SCALE,
        defense: palette::DEFENSE.map(unorm),
        alerted: palette::ALERTED.map(unorm),
        threat: palette::THREAT_GROUPS.map(unorm),
        barrier: palette::BARRIER_CLUSTERS.map(unorm),
        link: unorm(palette::LINK),
        _pad: Default::default(),
    }
}

impl GpuSim {
    /// Renders the current state seen by `cam` (without the overlay) from the GPU buffers.
    pub fn render(&mut self, cam: &Camera) -> Result<Frame> {
        // The renderer binds the agent arrays: undo a look-ahead first.
        self.settle()?;
        if self.renderer.is_none() {
            let buf = &self.buf;
            let agents = |v: &str| buf.by_wgsl(v);
            let spec = RendererSpec {
                agents: &agents,
                dim: Dim::Two,
                mode: self.mode,
                members: self.members.len(),
                n_agents: 1,
                links: true,
            };
            self.renderer = Some(GpuRenderer::new(&self.ctx, &spec)?);
        }
        let sc = &self.members[0].sc;
        let leaders = self.leaders();
        let rings = ring_circles(sc, cam, &leaders);
        let leader_marks = leader_circles(sc, cam, &leaders);
        // The obstacles' discs first of the circles (under the rings), their
        // spans and lines as segments (render::obstacles; the CPU's order).
        let obstacles = crate::render::obstacles::obstacle_marks(sc, cam, (0, 1));
        let circles: Vec<GpuCircle> =
            obstacles.circles.iter().chain(&rings).chain(&leader_marks).map(GpuCircle::from).collect();
        let segments: Vec<GpuSegment> = obstacles
            .segments
            .iter()
            .map(|s| GpuSegment { color: unorm(s.color), a: s.a.into(), b: s.b.into(), _pad: Default::default() })
            .collect();
        let view = view_of(sc, cam, self.n_defense());
        let links = sc.render.links && sc.render.max_links > 0;
        if sc.render.links {
            self.rebuild_grid()?;
        }
        let n_def = self.n_defense() as u32;
        let draws = Draws {
            rings: (obstacles.circles.len() + rings.len()) as u32,
            circles: circles.len() as u32,
            links: if links { n_def * view.max_links } else { 0 },
            segments: segments.len() as u32,
            agents: self.len() as u32,
            background: palette::BACKGROUND.map(|c| c as f64 / 255.0),
        };
        let (width, height) = (cam.width, cam.height);
        let r = self
            .renderer
            .as_mut()
            .ok_or_else(|| crate::Error::Internal { message: "the renderer was not created".into() })?;
        let rgba = r.draw(&self.ctx, &view, (&circles, &segments, &[]), &draws, (width, height))?;
        Ok(Frame { width, height, rgba })
    }
}
