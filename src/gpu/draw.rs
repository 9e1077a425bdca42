//! The GPU's frame drawing: render pipelines that read the agents' storage
//! buffers directly (a simulation's, bound by name, or a state uploaded for
//! the purpose), drawn into an RGBA8 texture that is read back with its row
//! padding removed. The module composes in the agents' dimension (`pos` is
//! `array<vecN>`); a planar frame draws links from the simulation's grid, a
//! view of a 3-D frame draws path segments instead and its agents in the
//! order of an index buffer (back to front). What a frame shows (the camera,
//! the palette, the rings, the order) is decided above, in
//! [`crate::gpu::render`], which hands this module plain values.

use crate::error::{Error, Result};
use crate::gpu::bind::{resolve, unbound};
use crate::gpu::context::{Bind, GpuContext, Members};
use crate::gpu::reflect::Reflection;
use crate::gpu::shader::{compose_in, Dim};
pub use crate::gpu::types::{GpuCircle, GpuSegment, GpuView};
use crate::params::{MAX_THREAT_GROUPS, NUM_CLASSES};

/// Most waypoint circles (and path segments) a view draws: the paths past
/// that many points are cut (`render::scene3` cuts them alike).
pub const MAX_PATH_POINTS: usize = 64;
/// Most circles a frame draws: the rings, the waypoints, the defense leader
/// and every threat group's leader.
const MAX_CIRCLES: usize = NUM_CLASSES + MAX_PATH_POINTS + 1 + MAX_THREAT_GROUPS + MAX_OBSTACLE_CIRCLES;
/// Most obstacle circles a frame draws (`render::obstacles`).
pub const MAX_OBSTACLE_CIRCLES: usize = 64;
/// Most obstacle segments a frame draws (`render::obstacles`: spans, outlines,
/// walls; past it the spans thin out to every second, third... row).
pub const MAX_OBSTACLE_SEGMENTS: usize = 1024;
/// Most segments a frame draws: the paths' and the obstacles' (spans, outlines, walls).
const MAX_SEGMENTS: usize = MAX_PATH_POINTS + MAX_OBSTACLE_SEGMENTS;
/// Texture format of frames (not sRGB: bytes are written as given, like the CPU renderer).
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The frame's texture and its readback buffer, for one size.
struct Target {
    width: u32,
    height: u32,
    /// Bytes per row of the readback buffer (rows padded to the copy alignment).
    padded: u32,
    tex: wgpu::Texture,
    buf: wgpu::Buffer,
}

/// Pipelines and per-size targets of the renderer.
pub struct GpuRenderer {
    agents: wgpu::RenderPipeline,
    links: Option<wgpu::RenderPipeline>,
    segments: wgpu::RenderPipeline,
    circles: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
    view: wgpu::Buffer,
    circle_buf: wgpu::Buffer,
    segment_buf: wgpu::Buffer,
    order_buf: wgpu::Buffer,
    /// The last sizes drawn (a 3-D frame's two views may differ in width).
    targets: Vec<Target>,
}

/// The entry points of `shaders/render.wgsl` (vertex, then fragment) a frame without links uses.
const ENTRIES: [&str; 5] = ["vs_agent", "vs_segment", "vs_circle", "fs_flat", "fs_circle"];
/// The links' entry point (it reads the simulation's grid).
const LINKS: &str = "vs_link";

/// The bind group layout of `layout` (binding, access, reflected from the
/// shader), seen by the vertex and fragment stages.
fn bind_group_layout(dev: &wgpu::Device, layout: &[(u32, Bind)]) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = layout
        .iter()
        .map(|&(binding, kind)| {
            let ty = match kind {
                Bind::Uniform => wgpu::BufferBindingType::Uniform,
                Bind::Read => wgpu::BufferBindingType::Storage { read_only: true },
                Bind::Write => wgpu::BufferBindingType::Storage { read_only: false },
            };
            wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }
        })
        .collect();
    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("render"), entries: &entries })
}

/// The renderer's own buffers, bound by name.
struct Own<'a> {
    circles: &'a wgpu::Buffer,
    segments: &'a wgpu::Buffer,
    order: &'a wgpu::Buffer,
    view: &'a wgpu::Buffer,
}

/// The render's bind group layout and group: every variable the entry points
/// `entries` reach, bound by name to the renderer's own buffers or those `agents` names.
fn bind_group<'a: 'o, 'o>(
    ctx: &GpuContext,
    agents: &dyn Fn(&str) -> Option<&'a wgpu::Buffer>,
    refl: &Reflection,
    entries: &[&str],
    own: Own<'o>,
) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup)> {
    let lookup = |var: &str| -> Option<&'o wgpu::Buffer> {
        match var {
            "circles" => Some(own.circles),
            "segments" => Some(own.segments),
            "order" => Some(own.order),
            "V" => Some(own.view),
            v => agents(v),
        }
    };
    let (layout, bufs) = resolve(&refl.bindings(entries)?, lookup)
        .map_err(|var| unbound("render", &var, "the renderer or the agents' buffers"))?;
    let dev = &ctx.device;
    let bgl = bind_group_layout(dev, &layout);
    let entries: Vec<wgpu::BindGroupEntry> = layout
        .iter()
        .zip(&bufs)
        .map(|(&(binding, _), buf)| wgpu::BindGroupEntry { binding, resource: buf.as_entire_binding() })
        .collect();
    let group =
        dev.create_bind_group(&wgpu::BindGroupDescriptor { label: Some("render"), layout: &bgl, entries: &entries });
    Ok((bgl, group))
}

/// A render pipeline of `module` drawing `topology` with the vertex entry `vs` and the fragment entry `fs`.
fn pipeline(
    dev: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    (vs, fs): (&str, &str),
    topology: wgpu::PrimitiveTopology,
) -> wgpu::RenderPipeline {
    dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(vs),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(vs),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState { topology, ..Default::default() },
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A storage buffer the renderer writes each frame.
fn frame_buffer(dev: &wgpu::Device, label: &str, bytes: usize) -> wgpu::Buffer {
    dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).next_multiple_of(16) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// `shaders/render.wgsl` composed in `dim` (with the grid, for the links)
/// and compiled, with its reflection.
fn render_module(ctx: &GpuContext, dim: Dim, mode: Members) -> Result<(wgpu::ShaderModule, Reflection)> {
    let full = compose_in(dim, include_str!("../../shaders/render.wgsl"), true, mode);
    let refl = Reflection::new("render", &full)?;
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("render"),
        source: wgpu::ShaderSource::Wgsl(full.into()),
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::ShaderValidation {
            pass: "render".into(),
            adapter: ctx.summary.name.clone(),
            message: e.to_string(),
        });
    }
    Ok((module, refl))
}

/// What a renderer binds and draws.
pub(crate) struct RendererSpec<'a> {
    /// The agents' buffers by WGSL name (`pos`, `vel`, `agent_class`, ...;
    /// with `links`, the grid and `P` too).
    pub agents: &'a dyn Fn(&str) -> Option<&'a wgpu::Buffer>,
    /// The dimension the agents' vectors are laid out in.
    pub dim: Dim,
    /// How the simulation's constants are bound.
    pub mode: Members,
    /// Members of the simulation (frames are drawn of one only).
    pub members: usize,
    /// Agents (the length of the draw order).
    pub n_agents: usize,
    /// Whether frames draw links (planar frames: from the simulation's grid).
    pub links: bool,
}

impl GpuRenderer {
    /// The renderer of the agents `spec` names.
    pub(crate) fn new(ctx: &GpuContext, spec: &RendererSpec<'_>) -> Result<Self> {
        let dev = &ctx.device;
        if spec.members > 1 {
            return Err(crate::Error::BadOption {
                option: "render",
                message: "frames are drawn of single simulations, not of ensembles".into(),
            });
        }
        let (module, refl) = render_module(ctx, spec.dim, spec.mode)?;
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let view = ctx.uniform("view", bytemuck::bytes_of(&GpuView::default()));
        let circle_buf = frame_buffer(dev, "circles", MAX_CIRCLES * std::mem::size_of::<GpuCircle>());
        let segment_buf = frame_buffer(dev, "segments", MAX_SEGMENTS * std::mem::size_of::<GpuSegment>());
        let order_buf = frame_buffer(dev, "draw order", 4 * spec.n_agents);
        let mut entries = ENTRIES.to_vec();
        if spec.links {
            entries.push(LINKS);
        }
        let own = Own { circles: &circle_buf, segments: &segment_buf, order: &order_buf, view: &view };
        let (layout, group) = bind_group(ctx, spec.agents, &refl, &entries, own)?;
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("render"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        use wgpu::PrimitiveTopology::{LineList, TriangleList};
        let agents = pipeline(dev, &module, &pl, ("vs_agent", "fs_flat"), TriangleList);
        let links = spec.links.then(|| pipeline(dev, &module, &pl, (LINKS, "fs_flat"), LineList));
        let segments = pipeline(dev, &module, &pl, ("vs_segment", "fs_flat"), LineList);
        let circles = pipeline(dev, &module, &pl, ("vs_circle", "fs_circle"), TriangleList);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::ShaderValidation {
                pass: "render".into(),
                adapter: ctx.summary.name.clone(),
                message: e.to_string(),
            });
        }
        Ok(GpuRenderer {
            agents,
            links,
            segments,
            circles,
            group,
            view,
            circle_buf,
            segment_buf,
            order_buf,
            targets: Vec::new(),
        })
    }

    /// The target for `width` x `height` frames (the last two sizes are kept).
    fn target(&mut self, dev: &wgpu::Device, width: u32, height: u32) -> usize {
        if let Some(k) = self.targets.iter().position(|t| (t.width, t.height) == (width, height)) {
            return k;
        }
        {
            let padded = (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
            let tex = dev.create_texture(&wgpu::TextureDescriptor {
                label: Some("frame"),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            });
            let buf = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("frame readback"),
                size: padded as u64 * height as u64,
                usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            if self.targets.len() >= 2 {
                self.targets.remove(0);
            }
            self.targets.push(Target { width, height, padded, tex, buf });
        }
        self.targets.len() - 1
    }
}

/// How many instances each draw of a frame has.
pub(crate) struct Draws {
    /// Target rings (the first circles).
    pub rings: u32,
    /// All circles: the rings, then the leaders.
    pub circles: u32,
    /// Link instances (`n_defense * max_links`; 0 without links).
    pub links: u32,
    /// Path segments (3-D views).
    pub segments: u32,
    /// Agents.
    pub agents: u32,
    /// The background colour (RGBA in 0..=1).
    pub background: [f64; 4],
}

/// Records the frame's render pass into `enc`: rings, links, agents, leaders.
fn encode_draws(enc: &mut wgpu::CommandEncoder, r: &GpuRenderer, tv: &wgpu::TextureView, d: &Draws) {
    let bg = d.background;
    let mut rp = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("frame"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: tv,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color { r: bg[0], g: bg[1], b: bg[2], a: bg[3] }),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    rp.set_bind_group(0, &r.group, &[]);
    if d.rings > 0 {
        rp.set_pipeline(&r.circles);
        rp.draw(0..6, 0..d.rings);
    }
    if let (Some(links), true) = (&r.links, d.links > 0) {
        rp.set_pipeline(links);
        rp.draw(0..2, 0..d.links);
    }
    if d.segments > 0 {
        rp.set_pipeline(&r.segments);
        rp.draw(0..2, 0..d.segments);
    }
    if d.agents > 0 {
        rp.set_pipeline(&r.agents);
        rp.draw(0..6, 0..d.agents);
    }
    rp.set_pipeline(&r.circles);
    rp.draw(0..6, d.rings..d.circles);
}

impl GpuRenderer {
    /// Draws a `width` x `height` frame seen through `view`, with `circles`
    /// (the rings, then the leaders), `segments`, the agents in `order` (when
    /// the view says `sorted`) and the instances `draws`; returns its RGBA
    /// bytes, row after row.
    pub(crate) fn draw(
        &mut self,
        ctx: &GpuContext,
        view: &GpuView,
        (circles, segments, order): (&[GpuCircle], &[GpuSegment], &[u32]),
        draws: &Draws,
        (width, height): (u32, u32),
    ) -> Result<Vec<u8>> {
        let r = self;
        let (circles, segments) =
            (&circles[..circles.len().min(MAX_CIRCLES)], &segments[..segments.len().min(MAX_SEGMENTS)]);
        ctx.queue.write_buffer(&r.view, 0, bytemuck::bytes_of(view));
        ctx.queue.write_buffer(&r.circle_buf, 0, bytemuck::cast_slice(circles));
        if !segments.is_empty() {
            ctx.queue.write_buffer(&r.segment_buf, 0, bytemuck::cast_slice(segments));
        }
        if !order.is_empty() {
            if (order.len() * 4) as u64 > r.order_buf.size() {
                return Err(Error::Internal {
                    message: format!("a draw order of {} agents for a renderer made for fewer", order.len()),
                });
            }
            ctx.queue.write_buffer(&r.order_buf, 0, bytemuck::cast_slice(order));
        }
        let k = r.target(&ctx.device, width, height);
        let (r, t) = (&*r, &r.targets[k]);
        let tv = t.tex.create_view(&Default::default());
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        encode_draws(&mut enc, r, &tv, draws);
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.tex,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
        ctx.queue.submit([enc.finish()]);
        let raw = ctx.read(&t.buf, 0, t.padded as u64 * height as u64)?;
        let mut rgba = Vec::with_capacity((4 * width * height) as usize);
        for row in raw.chunks_exact(t.padded as usize) {
            rgba.extend_from_slice(&row[..(4 * width) as usize]);
        }
        ctx.check("rendering a frame")?;
        Ok(rgba)
    }
}
