//! The metric sums on the GPU (`shaders/metrics.wgsl`): two fixed-size
//! readbacks per step (counters and four tree sums) instead of the agent state.

use bytemuck::{Pod, Zeroable};

use crate::cpu::reduce_threats::REDUCE_WG;
use crate::error::Result;
use crate::gpu::context::Bind;
use crate::gpu::sim::{bind_pass, member_bindings, Bound, GpuSim};
use crate::gpu::types::{workgroup_size, GpuBlock, GpuStep, TreePlan};
use crate::metrics::MetricSums;
use crate::params::NUM_CLASSES;

use Bind::{Read as R, Uniform as U, Write as W};

/// What the metric passes need of a member besides its `Params` and `Step` (WGSL `MetricView`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMetricView {
    /// Centre of the member's threat group (for DRUR).
    pub centre: [f32; 2],
    /// 1 when `centre` is defined and differs from `q_d`.
    pub has_centre: u32,
    /// DRUR half-angle (radians).
    pub half_angle: f32,
    /// First of each class among the member's sorted keys.
    pub class_start: [u32; 4],
    /// Agents per class.
    pub class_count: [u32; 4],
    /// Layer width.
    pub w_skin: f32,
    /// Core radius.
    pub core_radius: f32,
    /// Keys sorted, all members (a power of two >= their defense agents).
    pub n_sorted: u32,
    /// Distance between the four trees in the partials buffer.
    pub tree_stride: u32,
    /// The member's first sort slot (the defense agents of the members before it).
    pub def_start: u32,
    /// Defense agents of all members.
    pub n_def_all: u32,
    /// Padding.
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<GpuMetricView>() == 80);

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
    views: wgpu::Buffer,
    partials: wgpu::Buffer,
    counters: wgpu::Buffer,
    /// The values read back: trees 0-2 and 3 (K vec4 each), then K counter sets.
    out: wgpu::Buffer,
    base: Vec<GpuMetricView>,
    agents: Bound,
    levels_n: Vec<Bound>,
    keys: Bound,
    stages: Vec<Bound>,
    gaps: Bound,
    levels_d: Vec<Bound>,
    /// Index of member 0's final sum of tree 0 and of tree 3.
    final_n: u64,
    final_d: u64,
    stride: u64,
    n_def_all: usize,
    extra_bytes: u64,
}

impl GpuMetrics {
    /// Bytes of the metric buffers.
    pub fn bytes(&self) -> u64 {
        self.partials.size() + self.counters.size() + self.out.size() + self.views.size() + self.extra_bytes
    }
}

/// Level passes of a tree whose levels after the first are `levels`.
fn level_passes(
    sim: &GpuSim,
    m: &wgpu::ShaderModule,
    partials: &wgpu::Buffer,
    levels: &[Vec<GpuBlock>],
) -> Result<(Vec<Bound>, u64)> {
    let mut out = Vec::new();
    let mut bytes = 0;
    for l in levels {
        let blocks = sim.ctx.storage_init("metric tree blocks", bytemuck::cast_slice(l), sim.len())?;
        bytes += blocks.size();
        out.push(bind_pass(
            &sim.ctx,
            m,
            "metrics_level",
            &[(9, W), (13, R)],
            &[partials, &blocks],
            l.len() * REDUCE_WG,
            REDUCE_WG as u32,
        )?);
    }
    Ok((out, bytes))
}

impl GpuMetrics {
    fn new(sim: &GpuSim) -> Result<Self> {
        let ctx = &sim.ctx;
        let n = sim.len();
        let k = sim.members.len();
        let ranges: Vec<_> = sim.members.iter().map(|m| m.range).collect();
        let n_def_all: usize = ranges.iter().map(|r| r.n_defense).sum();
        let mut def_start = Vec::with_capacity(k);
        let mut acc = 0u32;
        for r in &ranges {
            def_start.push(acc);
            acc += r.n_defense as u32;
        }
        let plan_n = TreePlan::new(&ranges.iter().map(|r| (r.start as u32, r.len as u32)).collect::<Vec<_>>());
        let plan_d =
            TreePlan::new(&ranges.iter().zip(&def_start).map(|(r, &d)| (d, r.n_defense as u32)).collect::<Vec<_>>());
        let stride = plan_n.partials.max(plan_d.partials);
        // A power of two, at least one local block (padding keys sort last).
        let n_sorted = n_def_all.max(BITONIC_BLOCK).next_power_of_two();
        let partials = ctx.storage("metric partials", (16 * 4 * stride) as u64, n, 16)?;
        let counters = ctx.storage("metric counters", 32 * k as u64, n, 1)?;
        let out = ctx.storage("metric results", (4 * 16 * k + 32 * k) as u64, n, 1)?;
        let keys = ctx.storage("sort keys", (8 * n_sorted) as u64, n, 16)?;
        let base: Vec<GpuMetricView> = sim
            .members
            .iter()
            .zip(&def_start)
            .map(|(m, &d)| {
                let sc = &m.sc;
                let mut class_start = [0u32; 4];
                let mut class_count = [0u32; 4];
                let mut acc = 0;
                for c in 0..NUM_CLASSES {
                    class_start[c] = acc;
                    class_count[c] = sc.defense.counts[c];
                    acc += sc.defense.counts[c];
                }
                GpuMetricView {
                    centre: [0.0; 2],
                    has_centre: 0,
                    half_angle: sc.metrics.drur_half_angle_deg.to_radians(),
                    class_start,
                    class_count,
                    w_skin: sc.skin.w_skin,
                    core_radius: sc.metrics.core_radius,
                    n_sorted: n_sorted as u32,
                    tree_stride: stride as u32,
                    def_start: d,
                    n_def_all: n_def_all as u32,
                    _pad: [0; 2],
                }
            })
            .collect();
        let views = ctx.storage_init("metric views", bytemuck::cast_slice(&base), n)?;
        let m = ctx.module("metrics", include_str!("../../shaders/metrics.wgsl"), false, sim.mode)?;
        let b = &sim.buf;
        let rw = REDUCE_WG as u32;
        let mut extra_bytes = keys.size();
        let blocks_n = ctx.storage_init("metric tree blocks", bytemuck::cast_slice(&plan_n.levels[0]), n)?;
        let shifted_d = plan_d.shifted(3 * stride);
        let blocks_d = ctx.storage_init("metric tree blocks", bytemuck::cast_slice(&shifted_d[0]), n)?;
        extra_bytes += blocks_n.size() + blocks_d.size();
        let (l, v) = member_bindings(
            b,
            sim.mode,
            &[(4, R), (5, R), (6, R), (8, R), (9, W), (10, W), (12, R), (13, R)],
            &[&b.pos, &b.vel, &b.class, &b.barrier, &partials, &counters, &views, &blocks_n],
        );
        let agents = bind_pass(ctx, &m, "metrics_agents", &l, &v, plan_n.levels[0].len() * REDUCE_WG, rw)?;
        let (l, v) = member_bindings(
            b,
            sim.mode,
            &[(4, R), (6, R), (7, R), (10, W), (11, W), (12, R)],
            &[&b.pos, &b.class, &b.alert, &counters, &keys, &views],
        );
        let keys_pass = bind_pass(ctx, &m, "metrics_keys", &l, &v, n.max(n_sorted), workgroup_size())?;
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
                    &[(11, W), (12, R), (14, U)],
                    &[&keys, &views, &u],
                    n_sorted / 2,
                    (BITONIC_BLOCK / 2) as u32,
                )
            } else {
                bind_pass(
                    ctx,
                    &m,
                    "metrics_bitonic",
                    &[(11, W), (12, R), (14, U)],
                    &[&keys, &views, &u],
                    n_sorted,
                    workgroup_size(),
                )
            }
        };
        stages.push(stage(0, 0, true)?);
        let mut kk = 2 * BITONIC_BLOCK;
        while kk <= n_sorted {
            let mut j = kk / 2;
            while j >= BITONIC_BLOCK {
                stages.push(stage(j, kk, false)?);
                j /= 2;
            }
            stages.push(stage(BITONIC_BLOCK / 2, kk, true)?);
            kk *= 2;
        }
        let gaps = bind_pass(
            ctx,
            &m,
            "metrics_gaps",
            &[(9, W), (11, W), (12, R), (13, R)],
            &[&partials, &keys, &views, &blocks_d],
            shifted_d[0].len() * REDUCE_WG,
            rw,
        )?;
        let mut levels_n = Vec::new();
        for t in 0..3 {
            let (l, bytes) = level_passes(sim, &m, &partials, &plan_n.shifted(t * stride)[1..])?;
            levels_n.extend(l);
            extra_bytes += bytes;
        }
        let (levels_d, bytes) = level_passes(sim, &m, &partials, &shifted_d[1..])?;
        extra_bytes += bytes;
        ctx.check("creating the metric passes")?;
        Ok(GpuMetrics {
            views,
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
            final_n: plan_n.finals as u64,
            final_d: (3 * stride + plan_d.finals) as u64,
            stride: stride as u64,
            n_def_all,
            extra_bytes,
        })
    }
}

impl GpuSim {
    /// The metric sums of the current state of every member, reduced on the GPU.
    pub fn metric_sums(&mut self) -> Result<&[MetricSums]> {
        if self.metrics.is_none() {
            self.metrics = Some(GpuMetrics::new(self)?);
        }
        let k = self.members.len();
        // The Steps hold the leaders of the state (after the last step).
        for (m, st) in self.steps.iter_mut().enumerate() {
            *st = GpuStep::from((&self.members[m].leaders, &crate::analysis::ThreatAnalysis::default()));
        }
        let gm = self.metrics.as_ref().expect("created above");
        let ctx = &self.ctx;
        ctx.queue.write_buffer(&self.buf.step, 0, bytemuck::cast_slice(&self.steps));
        ctx.queue.write_buffer(&gm.views, 0, bytemuck::cast_slice(&gm.base));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&gm.counters, 0, None);
        self.dispatch(&mut enc, &gm.agents);
        for l in &gm.levels_n {
            self.dispatch(&mut enc, l);
        }
        let kb = 16 * k as u64;
        for t in 0..3u64 {
            enc.copy_buffer_to_buffer(&gm.partials, 16 * (t * gm.stride + gm.final_n), &gm.out, t * kb, kb);
        }
        self.submit(enc);
        let t: Vec<[f32; 4]> = bytemuck::cast_slice(&ctx.read(&gm.out, 0, 3 * kb)?).to_vec();
        for (m, s) in self.sums.iter_mut().enumerate() {
            let (t0, t1, t2) = (t[m], t[k + m], t[2 * k + m]);
            *s = MetricSums {
                sum_r: std::array::from_fn(|c| t0[c] as f64),
                sum_r2: std::array::from_fn(|c| t1[c] as f64),
                threat_sum_pos: [t2[0] as f64, t2[1] as f64],
                threat_sum_vel: [t2[2] as f64, t2[3] as f64],
                ..Default::default()
            };
        }
        // The DRUR direction needs each threat group's centre: a second phase.
        let mut views = gm.base.clone();
        for ((v, s), mb) in views.iter_mut().zip(&self.sums).zip(&self.members) {
            if let Some(c) = crate::metrics::threat_centre(s, mb.range.n_threat()) {
                if c != mb.leaders.q_d {
                    v.centre = c.into();
                    v.has_centre = 1;
                }
            }
        }
        ctx.queue.write_buffer(&gm.views, 0, bytemuck::cast_slice(&views));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        self.dispatch(&mut enc, &gm.keys);
        if gm.n_def_all > 0 {
            for st in &gm.stages {
                self.dispatch(&mut enc, st);
            }
            self.dispatch(&mut enc, &gm.gaps);
            for l in &gm.levels_d {
                self.dispatch(&mut enc, l);
            }
            enc.copy_buffer_to_buffer(&gm.partials, 16 * gm.final_d, &gm.out, 3 * kb, kb);
        }
        enc.copy_buffer_to_buffer(&gm.counters, 0, &gm.out, 4 * kb, 32 * k as u64);
        self.submit(enc);
        let raw = ctx.read(&gm.out, 3 * kb, kb + 32 * k as u64)?;
        let (gaps, counts) = raw.split_at(kb as usize);
        let gaps: &[[f32; 4]] = bytemuck::cast_slice(gaps);
        let counts: &[[u32; 8]] = bytemuck::cast_slice(counts);
        for (m, s) in self.sums.iter_mut().enumerate() {
            if self.members[m].range.n_defense > 0 {
                s.gap_dev2 = std::array::from_fn(|c| gaps[m][c] as f64);
            }
            let r = counts[m];
            s.in_band = r[0];
            s.in_strict = r[1];
            s.core = r[2];
            s.n_barrier = r[3];
            s.drur_count = r[4];
            s.non_finite = r[5];
        }
        Ok(&self.sums)
    }
}
