//! Device setup, kept apart from the GPU work: adapter choice, device with the
//! adapter's limits, error handlers that record instead of panicking, shader
//! modules composed from `shaders/`, compute passes with explicit layouts, and
//! one readback helper.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use wgpu::util::DeviceExt;

use crate::error::{Error, Result};

/// What wgpu reports about an adapter, for listings and manifests.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AdapterSummary {
    /// Adapter name (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)").
    pub name: String,
    /// Backend (Vulkan, Gl, Metal, Dx12).
    pub backend: String,
    /// Device type (DiscreteGpu, IntegratedGpu, Cpu, ...).
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
    /// `max_storage_buffer_binding_size`.
    pub max_storage_buffer_binding_size: u64,
    /// `max_buffer_size`.
    pub max_buffer_size: u64,
    /// `max_compute_workgroups_per_dimension`.
    pub max_compute_workgroups_per_dimension: u32,
    /// `max_storage_buffers_per_shader_stage`.
    pub max_storage_buffers_per_shader_stage: u32,
    /// `max_compute_invocations_per_workgroup`.
    pub max_compute_invocations_per_workgroup: u32,
    /// Whether timestamp queries are supported.
    pub timestamp_query: bool,
}

impl AdapterSummary {
    fn of(a: &wgpu::Adapter) -> Self {
        let info = a.get_info();
        let l = a.limits();
        AdapterSummary {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info).trim().to_string(),
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
            max_compute_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
            timestamp_query: a.features().contains(wgpu::Features::TIMESTAMP_QUERY),
        }
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env())
}

/// The names `WGPU_BACKEND` may list (comma separated), as wgpu reads them.
pub const WGPU_BACKEND_NAMES: &str = "vulkan (vk), metal (mtl), dx12 (d3d12), gl (gles, opengl), webgpu";

/// The backends to search: all, or those `WGPU_BACKEND` lists; an unknown
/// name there is an error naming the variable and the allowed values (wgpu
/// itself would only log it and find no adapter).
pub fn backends() -> Result<wgpu::Backends> {
    let Ok(v) = std::env::var("WGPU_BACKEND") else { return Ok(wgpu::Backends::all()) };
    let known = ["vulkan", "vk", "metal", "mtl", "dx12", "d3d12", "gl", "gles", "opengl", "webgpu", "noop"];
    let bad: Vec<&str> = v.split(',').map(str::trim).filter(|b| !known.contains(&b.to_lowercase().as_str())).collect();
    let set = wgpu::Backends::from_comma_list(&v);
    if !bad.is_empty() || set.is_empty() {
        return Err(Error::BadOption {
            option: "WGPU_BACKEND",
            message: format!(
                "`{v}` is not a list of wgpu backends (unknown: {}); allowed, comma separated: {WGPU_BACKEND_NAMES}; \
                 or unset it to search all",
                if bad.is_empty() { "none given".to_string() } else { bad.join(", ") }
            ),
        });
    }
    Ok(set)
}

fn enumerate() -> Result<Vec<wgpu::Adapter>> {
    let b = backends()?;
    Ok(pollster::block_on(instance().enumerate_adapters(b)))
}

/// Every adapter wgpu sees (all backends, or those of `WGPU_BACKEND`; none
/// when that is invalid, which [`backends`] reports).
pub fn list_adapters() -> Vec<AdapterSummary> {
    enumerate().map(|v| v.iter().map(AdapterSummary::of).collect()).unwrap_or_default()
}

/// Whether an adapter is a software rasterizer on the CPU (lavapipe, llvmpipe, WARP).
fn is_software(a: &wgpu::Adapter) -> bool {
    a.get_info().device_type == wgpu::DeviceType::Cpu
}

/// Ranks adapters: discrete, integrated, virtual, CPU; Vulkan/Metal/DX12 before GL.
fn rank(a: &wgpu::Adapter) -> (u8, u8) {
    let info = a.get_info();
    let t = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let b = if info.backend == wgpu::Backend::Gl { 1 } else { 0 };
    (t, b)
}

/// The device, its queue, and the errors wgpu reported outside error scopes.
pub struct GpuContext {
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter is.
    pub summary: AdapterSummary,
    uncaptured: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
    staging: Mutex<Option<wgpu::Buffer>>,
    /// Host waits on the device so far: every [`GpuContext::read`] and every
    /// [`GpuContext::wait`] (each a blocking poll).
    round_trips: AtomicU64,
}

impl GpuContext {
    /// Opens the best adapter (or the first whose name contains
    /// `SKINSWARM_ADAPTER`), with the adapter's own limits.
    pub fn new() -> Result<Self> {
        let mut adapters = enumerate()?;
        if let Ok(want) = std::env::var("SKINSWARM_ADAPTER") {
            let want = want.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&want));
            if adapters.is_empty() {
                return Err(Error::NoAdapter { detail: format!(" whose name contains SKINSWARM_ADAPTER={want}") });
            }
        }
        adapters.sort_by_key(rank);
        let adapter = adapters.into_iter().next().ok_or_else(|| Error::NoAdapter { detail: String::new() })?;
        Self::open(adapter)
    }

    /// The context `--backend auto` uses: with `SKINSWARM_ADAPTER` set, the
    /// adapter it names (even a software one: asked for by name); otherwise
    /// the best hardware adapter. `Ok(Err(why))` when there is none to use:
    /// only software adapters, or none at all (the reason, for the one-line
    /// note and `run.json`).
    pub fn auto() -> Result<std::result::Result<Self, String>> {
        if std::env::var_os("SKINSWARM_ADAPTER").is_some() {
            return match Self::new() {
                Ok(ctx) => Ok(Ok(ctx)),
                Err(e) => Ok(Err(format!("no adapter to use as SKINSWARM_ADAPTER asks ({e})"))),
            };
        }
        let (mut hard, soft): (Vec<_>, Vec<_>) = enumerate()?.into_iter().partition(|a| !is_software(a));
        hard.sort_by_key(rank);
        match hard.into_iter().next() {
            Some(a) => Ok(Self::open(a).map_err(|e| e.to_string())),
            None if soft.is_empty() => Ok(Err("no GPU adapter".into())),
            None => {
                let names: Vec<String> = soft.iter().map(|a| a.get_info().name).collect();
                Ok(Err(format!(
                    "only software adapters ({}), slower than the CPU backend; `--backend gpu` uses one anyway",
                    names.join(", ")
                )))
            }
        }
    }

    /// Opens a device on `adapter`.
    fn open(adapter: wgpu::Adapter) -> Result<Self> {
        let summary = AdapterSummary::of(&adapter);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("skinswarm"),
            // Timestamp queries, where the adapter has them, time the passes in `bench`.
            required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu {
            during: format!("opening the device on {}", summary.name),
            message: e.to_string(),
        })?;
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let lost = Arc::new(Mutex::new(None));
        {
            let u = uncaptured.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                u.lock().expect("error list lock").push(e.to_string());
            }));
            let l = lost.clone();
            device.set_device_lost_callback(move |reason, msg| {
                *l.lock().expect("lost lock") = Some(format!("{reason:?}: {msg}"));
            });
        }
        Ok(GpuContext {
            adapter,
            device,
            queue,
            summary,
            uncaptured,
            lost,
            staging: Mutex::new(None),
            round_trips: AtomicU64::new(0),
        })
    }

    /// Fails with the first error wgpu reported since the last check, if any.
    pub fn check(&self, during: &str) -> Result<()> {
        if let Some(reason) = self.lost.lock().expect("lost lock").clone() {
            return Err(Error::DeviceLost { reason });
        }
        let mut u = self.uncaptured.lock().expect("error list lock");
        if !u.is_empty() {
            let message = u.join("; ");
            u.clear();
            return Err(Error::Gpu { during: during.to_string(), message });
        }
        Ok(())
    }

    /// Compiles `shaders/common.wgsl` (+ `grid.wgsl`) + the pass source into a module,
    /// reporting validation errors as [`Error::ShaderValidation`].
    pub fn module(&self, name: &str, source: &str, with_grid: bool, members: Members) -> Result<wgpu::ShaderModule> {
        self.module_in(crate::kernel::dim::Dim::Two, name, source, with_grid, members)
    }

    /// [`GpuContext::module`] composed in dimension `dim`.
    pub fn module_in(
        &self,
        dim: crate::kernel::dim::Dim,
        name: &str,
        source: &str,
        with_grid: bool,
        members: Members,
    ) -> Result<wgpu::ShaderModule> {
        let full = crate::gpu::shader::compose_in(dim, source, with_grid, members);
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let m = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(full.into()),
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::ShaderValidation {
                pass: name.to_string(),
                adapter: self.summary.name.clone(),
                message: e.to_string(),
            });
        }
        Ok(m)
    }

    /// A compute pass with an explicit layout of `bindings`.
    pub fn pass(&self, module: &wgpu::ShaderModule, entry: &str, bindings: &[(u32, Bind)]) -> Result<Pass> {
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .map(|&(binding, kind)| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: match kind {
                    Bind::Uniform => wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    Bind::Read | Bind::Write => wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: kind == Bind::Read },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                },
                count: None,
            })
            .collect();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let layout = self
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(entry), entries: &entries });
        let pl = self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(entry),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(&pl),
            module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::ShaderValidation {
                pass: entry.to_string(),
                adapter: self.summary.name.clone(),
                message: e.to_string(),
            });
        }
        Ok(Pass { name: entry.to_string(), pipeline, layout, bindings: bindings.iter().map(|b| b.0).collect() })
    }

    /// A bind group of `pass` from `buffers`, given in the pass's binding order.
    pub fn bind(&self, pass: &Pass, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        assert_eq!(buffers.len(), pass.bindings.len(), "pass {} binds {} buffers", pass.name, pass.bindings.len());
        let entries: Vec<wgpu::BindGroupEntry> = pass
            .bindings
            .iter()
            .zip(buffers)
            .map(|(&binding, b)| wgpu::BindGroupEntry { binding, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&pass.name),
            layout: &pass.layout,
            entries: &entries,
        })
    }

    /// A storage buffer of `bytes` bytes (at least 16), checked against the
    /// adapter's limits before allocation; out-of-memory is reported as such.
    pub fn storage(&self, what: &str, bytes: u64, n_agents: usize, bytes_per_agent: u64) -> Result<wgpu::Buffer> {
        let bytes = bytes.max(16).next_multiple_of(16);
        let limit = self.summary.max_storage_buffer_binding_size.min(self.summary.max_buffer_size);
        if bytes > limit {
            return Err(Error::TooLarge {
                what: what.to_string(),
                n: n_agents,
                bytes,
                limit,
                n_fit: (limit / bytes_per_agent.max(1)) as usize,
                adapter: self.summary.name.clone(),
            });
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let b = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(what),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if pollster::block_on(scope.pop()).is_some() {
            return Err(Error::OutOfMemory { what: what.to_string(), bytes, adapter: self.summary.name.clone() });
        }
        Ok(b)
    }

    /// A small storage buffer the GPU writes indirect dispatch arguments into.
    pub fn indirect_args(&self, what: &str) -> Result<wgpu::Buffer> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let b = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(what),
            size: 16,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::INDIRECT
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if pollster::block_on(scope.pop()).is_some() {
            return Err(Error::OutOfMemory { what: what.to_string(), bytes: 16, adapter: self.summary.name.clone() });
        }
        Ok(b)
    }

    /// A storage buffer holding `data` (checked and reported as [`GpuContext::storage`]).
    pub fn storage_init(&self, what: &str, data: &[u8], n_agents: usize) -> Result<wgpu::Buffer> {
        let b = self.storage(what, data.len() as u64, n_agents, 1)?;
        self.queue.write_buffer(&b, 0, data);
        Ok(b)
    }

    /// A uniform buffer holding `data`.
    pub fn uniform(&self, what: &str, data: &[u8]) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(what),
            contents: data,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        })
    }

    /// Host round trips so far: how many times the host waited on the device
    /// (every [`GpuContext::read`] and [`GpuContext::wait`]); `bench` reports
    /// them per step.
    pub fn round_trips(&self) -> u64 {
        self.round_trips.load(Ordering::Relaxed)
    }

    /// Waits until the device has finished all submitted work (a blocking
    /// poll, counted in [`GpuContext::round_trips`]).
    pub fn wait(&self) -> Result<()> {
        self.round_trips.fetch_add(1, Ordering::Relaxed);
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| self.poll_error(e))?;
        Ok(())
    }

    /// Copies `bytes` bytes at `offset` of `buf` back to the host (blocking,
    /// one host round trip). One staging buffer is kept and grown as needed.
    pub fn read(&self, buf: &wgpu::Buffer, offset: u64, bytes: u64) -> Result<Vec<u8>> {
        Ok(self.read_many(&[(buf, offset, bytes)])?.pop().expect("one part read"))
    }

    /// Copies several ranges `(buffer, offset, bytes)` back to the host in one
    /// map of the staging buffer: one host round trip for them all (each part
    /// placed at a multiple of 4 bytes in the staging buffer).
    pub fn read_many(&self, parts: &[(&wgpu::Buffer, u64, u64)]) -> Result<Vec<Vec<u8>>> {
        let at: Vec<u64> = parts
            .iter()
            .scan(0u64, |end, &(_, _, bytes)| {
                let start = *end;
                *end += bytes.next_multiple_of(4);
                Some(start)
            })
            .collect();
        let total = parts.iter().map(|p| p.2.next_multiple_of(4)).sum::<u64>().max(4);
        let mut guard = self.staging.lock().expect("staging lock");
        if guard.as_ref().is_none_or(|s| s.size() < total) {
            *guard = Some(self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("staging"),
                size: total.max(4096).next_power_of_two(),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        let staging = guard.as_ref().expect("staging buffer exists");
        let mut enc = self.device.create_command_encoder(&Default::default());
        for (&(buf, offset, bytes), &to) in parts.iter().zip(&at) {
            if bytes > 0 {
                enc.copy_buffer_to_buffer(buf, offset, staging, to, bytes.next_multiple_of(4));
            }
        }
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..total);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| Error::Gpu { during: "reading back a buffer".into(), message: e.to_string() })?
            .map_err(|e| Error::Gpu { during: "mapping a readback buffer".into(), message: e.to_string() })?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::Gpu { during: "mapping a readback buffer".into(), message: e.to_string() })?;
            parts.iter().zip(&at).map(|(p, &to)| view[to as usize..(to + p.2) as usize].to_vec()).collect()
        };
        staging.unmap();
        self.check("reading back a buffer")?;
        Ok(out)
    }

    fn poll_error(&self, e: wgpu::PollError) -> Error {
        if let Some(reason) = self.lost.lock().expect("lost lock").clone() {
            return Error::DeviceLost { reason };
        }
        Error::Gpu { during: "waiting for the GPU".into(), message: e.to_string() }
    }
}

/// How a pass binds a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bind {
    /// `var<uniform>`.
    Uniform,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    Write,
}

/// A compute pipeline with its bind-group layout.
pub struct Pass {
    /// Entry point name.
    pub name: String,
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Its bind-group layout.
    pub layout: wgpu::BindGroupLayout,
    /// Binding numbers, in order.
    pub bindings: Vec<u32>,
}

pub use crate::gpu::shader::{
    compose, groups, scan_invocations, wgsl_header, Members, COMMON_WGSL, GRID_WGSL, MEMBERS_MANY_WGSL,
    MEMBERS_ONE_WGSL, SCAN_PER,
};
