//! The GPU's frame drawing: render pipelines that read the simulation's
//! storage buffers directly (no agent readback), drawn into an RGBA8 texture
//! that is read back with its row padding removed. The simulation owns its
//! [`GpuRenderer`] (it binds the simulation's buffers); what a frame shows
//! (the camera, the palette, the rings) is decided above, in
//! [`crate::gpu::render`], which hands this module plain values.

use crate::error::{Error, Result};
use crate::gpu::bind::{reflected_module, resolve, unbound};
use crate::gpu::buffers::Buffers;
use crate::gpu::context::{Bind, GpuContext, Members};
use crate::gpu::reflect::Reflection;
pub use crate::gpu::types::{GpuCircle, GpuView};
use crate::params::{MAX_THREAT_GROUPS, NUM_CLASSES};

/// Most circles a frame draws: the rings, the defense leader and every threat group's leader.
const MAX_CIRCLES: usize = NUM_CLASSES + 1 + MAX_THREAT_GROUPS;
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

/// Pipelines and per-size target of the renderer.
pub struct GpuRenderer {
    agents: wgpu::RenderPipeline,
    links: wgpu::RenderPipeline,
    circles: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
    view: wgpu::Buffer,
    circle_buf: wgpu::Buffer,
    target: Option<Target>,
}

/// The entry points of `shaders/render.wgsl` (vertex, then fragment).
const ENTRIES: [&str; 5] = ["vs_agent", "vs_link", "vs_circle", "fs_flat", "fs_circle"];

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

/// The render's bind group layout and group: every variable the entry points
/// reach, bound by name to `circles`, `V` (`view`) or the simulation's buffers.
fn bind_group(
    ctx: &GpuContext,
    buf: &Buffers,
    refl: &Reflection,
    circles: &wgpu::Buffer,
    view: &wgpu::Buffer,
) -> Result<(wgpu::BindGroupLayout, wgpu::BindGroup)> {
    let lookup = |var: &str| match var {
        "circles" => Some(circles),
        "V" => Some(view),
        v => buf.by_wgsl(v),
    };
    let (layout, bufs) = resolve(&refl.bindings(&ENTRIES)?, lookup)
        .map_err(|var| unbound("render", &var, "the renderer or the simulation"))?;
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

impl GpuRenderer {
    /// The renderer of the simulation whose buffers are `buf` (`members` of them, bound as `mode`).
    pub(crate) fn new(ctx: &GpuContext, buf: &Buffers, mode: Members, members: usize) -> Result<Self> {
        let dev = &ctx.device;
        if members > 1 {
            return Err(crate::Error::BadOption {
                option: "render",
                message: "frames are drawn of single simulations, not of ensembles".into(),
            });
        }
        let (module, refl) = reflected_module(ctx, "render", include_str!("../../shaders/render.wgsl"), true, mode)?;
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        let view = ctx.uniform("view", bytemuck::bytes_of(&GpuView::default()));
        let circle_buf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("circles"),
            size: (MAX_CIRCLES * std::mem::size_of::<GpuCircle>()) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (layout, group) = bind_group(ctx, buf, &refl, &circle_buf, &view)?;
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("render"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        use wgpu::PrimitiveTopology::{LineList, TriangleList};
        let agents = pipeline(dev, &module, &pl, ("vs_agent", "fs_flat"), TriangleList);
        let links = pipeline(dev, &module, &pl, ("vs_link", "fs_flat"), LineList);
        let circles = pipeline(dev, &module, &pl, ("vs_circle", "fs_circle"), TriangleList);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::ShaderValidation {
                pass: "render".into(),
                adapter: ctx.summary.name.clone(),
                message: e.to_string(),
            });
        }
        Ok(GpuRenderer { agents, links, circles, group, view, circle_buf, target: None })
    }

    /// The target for `width` x `height` frames, made when the size changes.
    fn target(&mut self, dev: &wgpu::Device, width: u32, height: u32) -> &Target {
        if self.target.as_ref().is_none_or(|t| (t.width, t.height) != (width, height)) {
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
            self.target = Some(Target { width, height, padded, tex, buf });
        }
        self.target.as_ref().expect("target made above")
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
    if d.links > 0 {
        rp.set_pipeline(&r.links);
        rp.draw(0..2, 0..d.links);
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
    /// (the rings, then the leaders) and the instances `draws`; returns its
    /// RGBA bytes, row after row.
    pub(crate) fn draw(
        &mut self,
        ctx: &GpuContext,
        view: &GpuView,
        circles: &[GpuCircle],
        draws: &Draws,
        (width, height): (u32, u32),
    ) -> Result<Vec<u8>> {
        let r = self;
        ctx.queue.write_buffer(&r.view, 0, bytemuck::bytes_of(view));
        ctx.queue.write_buffer(&r.circle_buf, 0, bytemuck::cast_slice(circles));
        r.target(&ctx.device, width, height);
        let (r, t) = (&*r, r.target.as_ref().expect("target made above"));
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
