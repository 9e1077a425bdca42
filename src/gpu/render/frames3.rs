//! 3-D frames on the GPU: a host state (`Agents<Vec3A>`) uploaded into
//! storage buffers laid out as the 3-D simulation's (`pos`, `vel` as
//! `array<vec3<f32>>`, 16 bytes a vector, and the per-agent words), and each
//! view of the frame drawn by `shaders/render.wgsl` composed in 3-D: the
//! shells' outlines and waypoints, the paths, the agents back to front (the
//! order of [`crate::render::scene3::depth_order`], uploaded as an index
//! buffer; the depth cue computed in the vertex shader from `pos`), the
//! leaders; the views placed side by side as the CPU places them. The twin
//! of [`crate::render::cpu3::render_cpu_3d`]. A 3-D GPU simulation binds its
//! own buffers by the same names instead of uploading.

use glam::Vec3A;

use super::{unorm, view_of, Draws, GpuCircle, GpuRenderer, GpuSegment, GpuView, RendererSpec};
use crate::error::Result;
use crate::gpu::context::GpuContext;
use crate::gpu::shader::{Dim, Members};
use crate::render::cpu3::compose_views;
use crate::render::scene3::{depth_order, view_scene};
use crate::render::view3::{Camera3, View3, SHADE_FAR, SIZE_FAR};
use crate::render::{palette, Frame};
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

/// The uploaded state's buffers.
struct State {
    n: usize,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    class: wgpu::Buffer,
    alert: wgpu::Buffer,
    barrier: wgpu::Buffer,
}

/// Draws 3-D frames of host states on a GPU adapter.
pub struct GpuFrames3 {
    ctx: GpuContext,
    /// The state buffers and the renderer binding them, for `n` agents.
    drawn: Option<(State, GpuRenderer)>,
}

impl GpuFrames3 {
    /// A renderer on `ctx`.
    pub fn new(ctx: GpuContext) -> Self {
        GpuFrames3 { ctx, drawn: None }
    }

    /// Uploads `a` (making the buffers and the renderer when the count changes).
    fn upload(&mut self, a: &Agents<Vec3A>) -> Result<()> {
        let n = a.len();
        if self.drawn.as_ref().is_none_or(|(s, _)| s.n != n) {
            let ctx = &self.ctx;
            let buf = |what: &str, bytes: &[u8]| ctx.storage_init(what, bytes, n);
            let s = State {
                n,
                pos: buf("pos", bytemuck::cast_slice(&a.pos))?,
                vel: buf("vel", bytemuck::cast_slice(&a.vel))?,
                class: buf("class", bytemuck::cast_slice(&a.class))?,
                alert: buf("alert", bytemuck::cast_slice(&a.alert))?,
                barrier: buf("barrier", bytemuck::cast_slice(&a.barrier))?,
            };
            let agents = |v: &str| match v {
                "pos" => Some(&s.pos),
                "vel" => Some(&s.vel),
                "agent_class" => Some(&s.class),
                "alert" => Some(&s.alert),
                "barrier_bits" => Some(&s.barrier),
                _ => None,
            };
            let spec = RendererSpec {
                agents: &agents,
                dim: Dim::Three,
                mode: Members::One,
                members: 1,
                n_agents: n,
                links: false,
            };
            let r = GpuRenderer::new(ctx, &spec)?;
            self.drawn = Some((s, r));
            return Ok(());
        }
        let (s, _) = self.drawn.as_ref().expect("made above");
        let q = &self.ctx.queue;
        q.write_buffer(&s.pos, 0, bytemuck::cast_slice(&a.pos));
        q.write_buffer(&s.vel, 0, bytemuck::cast_slice(&a.vel));
        q.write_buffer(&s.class, 0, bytemuck::cast_slice(&a.class));
        q.write_buffer(&s.alert, 0, bytemuck::cast_slice(&a.alert));
        q.write_buffer(&s.barrier, 0, bytemuck::cast_slice(&a.barrier));
        Ok(())
    }

    /// The 3-D frame of `agents` seen by `cam` (without the overlay), the
    /// threat groups' paths through the scenario's waypoints.
    pub fn render(
        &mut self,
        sc: &Scenario,
        agents: &Agents<Vec3A>,
        leaders: &Leaders<Vec3A>,
        cam: &Camera3,
    ) -> Result<Frame> {
        self.render_with_paths(sc, agents, leaders, cam, &crate::render::points::waypoints_3d(sc))
    }

    /// [`GpuFrames3::render`] with the threat groups' paths given (waypoints per group).
    pub fn render_with_paths(
        &mut self,
        sc: &Scenario,
        agents: &Agents<Vec3A>,
        leaders: &Leaders<Vec3A>,
        cam: &Camera3,
        paths: &[Vec<Vec3A>],
    ) -> Result<Frame> {
        self.upload(agents)?;
        let mut views = Vec::with_capacity(2);
        for v in &cam.views {
            views.push(self.render_view(sc, v, agents, leaders, paths)?);
        }
        let views: [Frame; 2] = views.try_into().map_err(|_| crate::Error::Internal { message: "two views".into() })?;
        Ok(compose_views(cam, &views))
    }

    fn render_view(
        &mut self,
        sc: &Scenario,
        v: &View3,
        agents: &Agents<Vec3A>,
        leaders: &Leaders<Vec3A>,
        paths: &[Vec<Vec3A>],
    ) -> Result<Frame> {
        let scene = view_scene(sc, v, leaders, paths);
        let circles: Vec<GpuCircle> = scene.under.iter().chain(&scene.over).map(GpuCircle::from).collect();
        let segments: Vec<GpuSegment> = scene
            .segments
            .iter()
            .map(|s| GpuSegment { color: unorm(s.color), a: s.a.into(), b: s.b.into(), _pad: Default::default() })
            .collect();
        let order = depth_order(v, &agents.pos);
        let (u, w, d, sign) = v.kind.axes();
        let view = GpuView {
            axis_u: u as u32,
            axis_v: w as u32,
            axis_d: d as u32,
            depth_sign: sign,
            depth_far: v.far,
            depth_near: v.near,
            shade_far: SHADE_FAR,
            size_far: SIZE_FAR,
            cue: 1,
            sorted: 1,
            ..view_of(sc, &v.cam, agents.n_defense)
        };
        let draws = Draws {
            rings: scene.under.len() as u32,
            circles: circles.len() as u32,
            links: 0,
            segments: segments.len() as u32,
            agents: agents.len() as u32,
            background: palette::BACKGROUND.map(|c| c as f64 / 255.0),
        };
        let (width, height) = (v.cam.width, v.cam.height);
        let (_, r) = self.drawn.as_mut().ok_or_else(|| crate::Error::Internal { message: "no renderer".into() })?;
        let rgba = r.draw(&self.ctx, &view, (&circles, &segments, &order), &draws, (width, height))?;
        Ok(Frame { width, height, rgba })
    }
}
