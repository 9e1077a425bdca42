//! The metric sums on the GPU (`shaders/metrics.wgsl`): two fixed-size
//! readbacks per step (counters and four tree sums) instead of the agent state.

use bytemuck::{Pod, Zeroable};

use crate::cpu::reduce_threats::{tree_levels, REDUCE_WG};
use crate::error::Result;
use crate::gpu::context::Bind;
use crate::gpu::sim::{bind_pass, Bound, GpuSim};
use crate::gpu::types::{workgroup_size, GpuLevel};
use crate::metrics::MetricSums;
use crate::params::NUM_CLASSES;

use Bind::{Read as R, Uniform as U, Write as W};

/// What the metric passes need besides `Params` and `Step` (WGSL `MetricView`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMetricView {
    /// Centre of the threat group (for DRUR).
    pub centre: [f32; 2],
    /// 1 when `centre` is defined and differs from `q_d`.
    pub has_centre: u32,
    /// DRUR half-angle (radians).
    pub half_angle: f32,
    /// First id of each class.
    pub class_start: [u32; 4],
    /// Agents per class.
    pub class_count: [u32; 4],
    /// Layer width.
    pub w_skin: f32,
    /// Core radius.
    pub core_radius: f32,
    /// Keys sorted (a power of two >= N_defense).
    pub n_sorted: u32,
    /// Distance between the four trees in the partials buffer.
    pub tree_stride: u32,
}
const _: () = assert!(std::mem::size_of::<GpuMetricView>() == 64);

/// Keys sorted inside one workgroup by `metrics_bitonic_local` (WGSL `BLOCK`).
pub const BITONIC_BLOCK: usize = 512;

/// One bitonic stage (WGSL `Stage`): `k = 0` is the full sort of every block.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuStage {
    /// Partner distance.
    pub j: u32,
    /// Sequence length.
    pub k: u32,
    /// Padding.
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<GpuStage>() == 16);

/// Buffers and passes of the metric reductions.
pub struct GpuMetrics {
    view: wgpu::Buffer,
    partials: wgpu::Buffer,
    counters: wgpu::Buffer,
    /// The values read back: trees 0-2 and 3 (4 x vec4), then the counters.
    out: wgpu::Buffer,
    base: GpuMetricView,
    agents: Bound,
    levels_n: Vec<Bound>,
    keys: Bound,
    stages: Vec<Bound>,
    gaps: Bound,
    levels_d: Vec<Bound>,
    final_n: u64,
    final_d: u64,
    keys_bytes: u64,
}

impl GpuMetrics {
    /// Bytes of the metric buffers.
    pub fn bytes(&self) -> u64 {
        self.partials.size() + self.counters.size() + self.out.size() + self.keys_bytes
    }
}

/// Level bind groups of one tree (tree `t`, over `n` values).
fn level_passes(
    sim: &GpuSim,
    m: &wgpu::ShaderModule,
    partials: &wgpu::Buffer,
    t: usize,
    n: usize,
    stride: usize,
) -> Result<(Vec<Bound>, u64)> {
    let levels = tree_levels(n);
    let mut out = Vec::new();
    let mut off = 0usize;
    for w in levels.windows(2) {
        let l = GpuLevel {
            n_in: w[0] as u32,
            in_offset: (t * stride + off) as u32,
            out_offset: (t * stride + off + w[0]) as u32,
            _pad: 0,
        };
        let u = sim.ctx.uniform("metrics level", bytemuck::bytes_of(&l));
        out.push(bind_pass(&sim.ctx, m, "metrics_level", &[(9, W), (13, U)], &[partials, &u], w[0], REDUCE_WG as u32)?);
        off += w[0];
    }
    let total: usize = levels.iter().sum();
    Ok((out, (t * stride + total - 1) as u64))
}

impl GpuMetrics {
    fn new(sim: &GpuSim) -> Result<Self> {
        let ctx = &sim.ctx;
        let sc = &sim.sc;
        let (n, d) = (sim.len(), sim.n_defense());
        let stride: usize = tree_levels(n).iter().sum();
        // A power of two, at least one local block (padding keys sort last).
        let n_sorted = d.max(BITONIC_BLOCK).next_power_of_two();
        let partials = ctx.storage("metric partials", (16 * 4 * stride) as u64, n, 16)?;
        let counters = ctx.storage("metric counters", 32, n, 1)?;
        let out = ctx.storage("metric results", 96, n, 1)?;
        let keys = ctx.storage("sort keys", (8 * n_sorted) as u64, n, 16)?;
        let mut class_start = [0u32; 4];
        let mut class_count = [0u32; 4];
        let mut acc = 0;
        for k in 0..NUM_CLASSES {
            class_start[k] = acc;
            class_count[k] = sc.defense.counts[k];
            acc += sc.defense.counts[k];
        }
        let base = GpuMetricView {
            centre: [0.0; 2],
            has_centre: 0,
            half_angle: sc.metrics.drur_half_angle_deg.to_radians(),
            class_start,
            class_count,
            w_skin: sc.skin.w_skin,
            core_radius: sc.metrics.core_radius,
            n_sorted: n_sorted as u32,
            tree_stride: stride as u32,
        };
        let view = ctx.uniform("metric view", bytemuck::bytes_of(&base));
        let m = ctx.module("metrics", include_str!("../../shaders/metrics.wgsl"), false)?;
        let b = &sim.buf;
        let rw = REDUCE_WG as u32;
        let agents = bind_pass(
            ctx,
            &m,
            "metrics_agents",
            &[(0, U), (1, U), (4, R), (5, R), (6, R), (8, R), (9, W), (10, W), (12, U)],
            &[&b.params, &b.step, &b.pos, &b.vel, &b.class, &b.barrier, &partials, &counters, &view],
            n,
            rw,
        )?;
        let keys_pass = bind_pass(
            ctx,
            &m,
            "metrics_keys",
            &[(0, U), (1, U), (4, R), (6, R), (11, W), (12, U)],
            &[&b.params, &b.step, &b.pos, &b.class, &keys, &view],
            n_sorted,
            workgroup_size(),
        )?;
        // Bitonic sort: stages with partners closer than a block run inside
        // workgroups (shared memory), the others one dispatch each.
        let mut stages = Vec::new();
        let stage = |j: usize, k: usize, local: bool| -> Result<Bound> {
            let u =
                ctx.uniform("bitonic stage", bytemuck::bytes_of(&GpuStage { j: j as u32, k: k as u32, _pad: [0; 2] }));
            if local {
                bind_pass(
                    ctx,
                    &m,
                    "metrics_bitonic_local",
                    &[(11, W), (12, U), (14, U)],
                    &[&keys, &view, &u],
                    n_sorted / 2,
                    (BITONIC_BLOCK / 2) as u32,
                )
            } else {
                bind_pass(
                    ctx,
                    &m,
                    "metrics_bitonic",
                    &[(11, W), (12, U), (14, U)],
                    &[&keys, &view, &u],
                    n_sorted,
                    workgroup_size(),
                )
            }
        };
        stages.push(stage(0, 0, true)?);
        let mut k = 2 * BITONIC_BLOCK;
        while k <= n_sorted {
            let mut j = k / 2;
            while j >= BITONIC_BLOCK {
                stages.push(stage(j, k, false)?);
                j /= 2;
            }
            stages.push(stage(BITONIC_BLOCK / 2, k, true)?);
            k *= 2;
        }
        let gaps = bind_pass(
            ctx,
            &m,
            "metrics_gaps",
            &[(0, U), (1, U), (4, R), (7, R), (9, W), (10, W), (11, W), (12, U)],
            &[&b.params, &b.step, &b.pos, &b.alert, &partials, &counters, &keys, &view],
            d,
            rw,
        )?;
        let mut levels_n = Vec::new();
        let mut final_n = 0;
        for t in 0..3 {
            let (l, f) = level_passes(sim, &m, &partials, t, n, stride)?;
            levels_n.extend(l);
            if t == 0 {
                final_n = f;
            }
        }
        let (levels_d, final_d) = level_passes(sim, &m, &partials, 3, d, stride)?;
        ctx.check("creating the metric passes")?;
        Ok(GpuMetrics {
            view,
            partials,
            counters,
            out,
            base,
            agents,
            levels_n,
            keys: keys_pass,
            stages,
            gaps,
            levels_d,
            final_n,
            final_d,
            keys_bytes: keys.size(),
        })
    }
}

impl GpuSim {
    /// The metric sums of the current state, reduced on the GPU.
    pub fn metric_sums(&mut self) -> Result<&[MetricSums]> {
        if self.metrics.is_none() {
            self.metrics = Some(GpuMetrics::new(self)?);
        }
        let gm = self.metrics.as_ref().expect("created above");
        let ctx = &self.ctx;
        // The Step uniform holds the leaders of the state (after the last step).
        let step = crate::gpu::types::GpuStep::from((
            &self.leaders,
            &crate::analysis::ThreatAnalysis::default(),
            &crate::cpu::select_barrier::RadixSelect::new(0, 0),
        ));
        ctx.queue.write_buffer(&self.buf.step, 0, bytemuck::bytes_of(&step));
        ctx.queue.write_buffer(&gm.view, 0, bytemuck::bytes_of(&gm.base));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&gm.counters, 0, None);
        self.dispatch(&mut enc, &gm.agents);
        for l in &gm.levels_n {
            self.dispatch(&mut enc, l);
        }
        let stride = gm.base.tree_stride as u64;
        for t in 0..3u64 {
            enc.copy_buffer_to_buffer(&gm.partials, 16 * (t * stride + gm.final_n), &gm.out, 16 * t, 16);
        }
        self.submit(enc);
        let t: [[f32; 4]; 3] = bytemuck::pod_read_unaligned(&ctx.read(&gm.out, 0, 48)?);
        let mut s = MetricSums {
            sum_r: std::array::from_fn(|k| t[0][k] as f64),
            sum_r2: std::array::from_fn(|k| t[1][k] as f64),
            threat_sum_pos: [t[2][0] as f64, t[2][1] as f64],
            threat_sum_vel: [t[2][2] as f64, t[2][3] as f64],
            ..Default::default()
        };
        // The DRUR direction needs the threat group's centre: a second phase.
        let mut view = gm.base;
        if let Some(c) = crate::metrics::threat_centre(&s, self.len() - self.n_defense()) {
            if c != self.leaders.q_d {
                view.centre = c.into();
                view.has_centre = 1;
            }
        }
        ctx.queue.write_buffer(&gm.view, 0, bytemuck::bytes_of(&view));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        if self.n_defense() > 0 {
            self.dispatch(&mut enc, &gm.keys);
            for st in &gm.stages {
                self.dispatch(&mut enc, st);
            }
            self.dispatch(&mut enc, &gm.gaps);
            for l in &gm.levels_d {
                self.dispatch(&mut enc, l);
            }
            enc.copy_buffer_to_buffer(&gm.partials, 16 * gm.final_d, &gm.out, 48, 16);
        }
        enc.copy_buffer_to_buffer(&gm.counters, 0, &gm.out, 64, 32);
        self.submit(enc);
        let r: [u32; 12] = bytemuck::pod_read_unaligned(&ctx.read(&gm.out, 48, 48)?);
        if self.n_defense() > 0 {
            s.gap_dev2 = std::array::from_fn(|k| f32::from_bits(r[k]) as f64);
        }
        s.in_band = r[4];
        s.in_strict = r[5];
        s.core = r[6];
        s.n_barrier = r[7];
        s.drur_count = r[8];
        self.sums[0] = s;
        Ok(&self.sums)
    }
}
