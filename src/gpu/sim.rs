//! The GPU backend: the same step as [`crate::cpu::CpuSim::step`], pass for
//! pass, as WGSL compute dispatches over storage buffers that stay on the GPU.
//! Between the sensing and the force passes the CPU runs the shared threat
//! analysis on a readback of fixed size (counters, one tree sum, radix
//! histograms of 256 bins). Agent state is read back only when asked
//! ([`GpuSim::read_agents`]: snapshots, metrics, frames).

use glam::Vec2;

use crate::analysis::{analyse_threats, centroid, ThreatAnalysis};
use crate::cpu::build_grid::{Grid, GridEntry};
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums, REDUCE_WG};
use crate::cpu::select_barrier::{RadixSelect, RADIX_BINS};
use crate::cpu::Derived;
use crate::error::Result;
use crate::gpu::context::{groups, Bind, GpuContext, Members, Pass};
use crate::gpu::types::{workgroup_size, GpuBlock, GpuCounters, GpuParams, GpuStep, MemberLayout, TreePlan};
use crate::params::DefenseModel;
use crate::scenario::Scenario;
use crate::state::{initial_agents, Agents, Leaders, MemberRange};
use crate::trace::{analysis_scalars, record, sums_scalars, trace_entries, Trace, TraceData};

use Bind::{Read as R, Write as W};

/// Storage buffers of the step (structure of arrays), sized once per run.
pub(crate) struct Buffers {
    pub(crate) params: wgpu::Buffer,
    pub(crate) step: wgpu::Buffer,
    pub(crate) member_of: wgpu::Buffer,
    pub(crate) pos: wgpu::Buffer,
    pub(crate) vel: wgpu::Buffer,
    pub(crate) class: wgpu::Buffer,
    pub(crate) alert: wgpu::Buffer,
    pub(crate) barrier: wgpu::Buffer,
    pub(crate) sensed: wgpu::Buffer,
    pub(crate) force: wgpu::Buffer,
    pub(crate) agent_bucket: wgpu::Buffer,
    pub(crate) bucket_count: wgpu::Buffer,
    pub(crate) bucket_start: wgpu::Buffer,
    pub(crate) block_sums: wgpu::Buffer,
    pub(crate) cursor: wgpu::Buffer,
    pub(crate) sorted_ids: wgpu::Buffer,
    pub(crate) coarse: wgpu::Buffer,
    pub(crate) orig_id: wgpu::Buffer,
    pub(crate) scratch: wgpu::Buffer,
    pub(crate) entries: wgpu::Buffer,
    pub(crate) keys: wgpu::Buffer,
    pub(crate) target: wgpu::Buffer,
    pub(crate) push: wgpu::Buffer,
    pub(crate) partials: wgpu::Buffer,
    pub(crate) counters: wgpu::Buffer,
    pub(crate) hist: wgpu::Buffer,
}

/// A pass with its bind group and how many invocations it runs.
pub(crate) struct Bound {
    pass: Pass,
    group: wgpu::BindGroup,
    invocations: usize,
    size: u32,
}

/// Every pass of the step, bound to the run's buffers.
struct Passes {
    grid: Vec<Bound>,
    /// Gathers into `scratch` (each followed by a copy back), then `reorder_ids`.
    reorder: Vec<(Bound, usize)>,
    detect: Bound,
    propagate: Bound,
    reduce_threats: Bound,
    reduce_spread: Bound,
    reduce_levels: Vec<Bound>,
    barrier_keys: Bound,
    barrier_histogram: Bound,
    barrier_mark: Bound,
    alpha: Bound,
    skin: Bound,
    barrier: Bound,
    barrier_reaction: Bound,
    olfati_saber: Bound,
    contact: Bound,
    integrate: Bound,
}

/// One member of a GPU simulation (the only one, for a single simulation).
pub struct GpuMember {
    /// The scenario.
    pub sc: Scenario,
    /// Leaders (advanced on the CPU, uploaded each step).
    pub leaders: Leaders,
    /// Where the member's agents lie in the shared buffers.
    pub range: MemberRange,
}

/// A simulation on the GPU backend, or an ensemble of independent ones in
/// one set of buffers: every pass is one dispatch over the agents of all
/// members, each agent reading its member's constants; each analysis stage
/// is one readback for all members.
pub struct GpuSim {
    /// The members (one for a single simulation).
    pub members: Vec<GpuMember>,
    /// Steps taken.
    pub step_index: u32,
    pub(crate) ctx: GpuContext,
    pub(crate) buf: Buffers,
    passes: Passes,
    pub(crate) renderer: Option<crate::gpu::render::GpuRenderer>,
    pub(crate) metrics: Option<crate::gpu::metrics::GpuMetrics>,
    n: usize,
    n_def: usize,
    table: usize,
    /// Index (in vec2 values) of member 0's final tree sum in `partials`.
    finals: u64,
    host: Agents,
    host_step: Option<u32>,
    profiler: std::cell::RefCell<Option<Profiler>>,
    analyses: Vec<ThreatAnalysis>,
    sels: Vec<RadixSelect>,
    pub(crate) sums: Vec<crate::metrics::MetricSums>,
    pub(crate) steps: Vec<GpuStep>,
    /// How the members' constants reach the shaders.
    pub(crate) mode: Members,
    /// The external force, once one was set.
    pub(crate) external: Option<crate::gpu::external::ExternalForce>,
}

fn bytes_of<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// The largest storage buffer a simulation of `n` agents needs: (name, bytes),
/// with the sizes used by [`GpuSim::from_state`] and the metric reductions.
fn largest_buffer(n: usize) -> Option<(&'static str, u64)> {
    let table = Grid::table_size(n) as u64;
    let n = n as u64;
    [
        ("entries", 24 * n),
        ("pos", 8 * n),
        ("bucket_start", 4 * (table + 1)),
        ("coarse", 4 * Grid::coarse_size(n as usize) as u64),
        ("sort keys", 8 * n),
    ]
    .into_iter()
    .max_by_key(|&(_, b)| b)
}

/// Timestamp queries available per profiling round (two per pass).
const PROFILE_QUERIES: u32 = 4096;

/// GPU pass timing with timestamp queries (for `skinswarm bench`).
struct Profiler {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    labels: Vec<String>,
    totals: Vec<(String, f64)>,
}

impl Profiler {
    /// Reserves two queries for a pass, if room is left.
    fn claim(&mut self, name: &str) -> Option<u32> {
        let i = 2 * self.labels.len() as u32;
        if i + 2 > PROFILE_QUERIES {
            return None;
        }
        self.labels.push(name.to_string());
        Some(i)
    }
}

/// The bindings of a pass: Params (0) and Step (1), in an ensemble the member
/// of each agent (16), then the pass's own.
pub(crate) fn member_bindings<'a>(
    b: &'a Buffers,
    mode: Members,
    layout: &[(u32, Bind)],
    bufs: &[&'a wgpu::Buffer],
) -> (Vec<(u32, Bind)>, Vec<&'a wgpu::Buffer>) {
    let mut l = vec![(0, mode.bind()), (1, mode.bind())];
    let mut v: Vec<&wgpu::Buffer> = vec![&b.params, &b.step];
    if mode == Members::Many {
        l.push((16, R));
        v.push(&b.member_of);
    }
    l.extend_from_slice(layout);
    v.extend_from_slice(bufs);
    (l, v)
}

/// Creates a pass and binds it to `bufs` (in the layout's order).
pub(crate) fn bind_pass(
    ctx: &GpuContext,
    module: &wgpu::ShaderModule,
    entry: &str,
    layout: &[(u32, Bind)],
    bufs: &[&wgpu::Buffer],
    invocations: usize,
    size: u32,
) -> Result<Bound> {
    let pass = ctx.pass(module, entry, layout)?;
    let group = ctx.bind(&pass, bufs);
    Ok(Bound { pass, group, invocations, size })
}

impl GpuSim {
    /// A GPU simulation at the scenario's initial state, on the best adapter.
    pub fn new(sc: &Scenario) -> Result<Self> {
        Self::from_state(sc, initial_agents(sc), Leaders::initial(sc), GpuContext::new()?)
    }

    /// A GPU simulation from a given state on a given context.
    pub fn from_state(sc: &Scenario, agents: Agents, leaders: Leaders, ctx: GpuContext) -> Result<Self> {
        let range = MemberRange { start: 0, n_defense: agents.n_defense, len: agents.len() };
        Self::assemble(vec![GpuMember { sc: sc.clone(), leaders, range }], agents, ctx)
    }

    /// An ensemble at the members' initial states. The members may differ in
    /// every parameter, seed and agent count, but share the defense model and
    /// the renumbering period (the passes dispatched depend on them).
    pub fn ensemble(members: &[Scenario], ctx: GpuContext) -> Result<Self> {
        let first = members.first().ok_or_else(|| crate::Error::BadOption {
            option: "ensemble",
            message: "an ensemble needs at least one member".into(),
        })?;
        for (m, sc) in members.iter().enumerate() {
            if sc.model != first.model || sc.grid.reorder_every != first.grid.reorder_every {
                return Err(crate::Error::BadOption {
                    option: "ensemble",
                    message: format!(
                        "member {m} ({}) has model {:?} and grid.reorder_every {}, member 0 has {:?} and {}: \
                         the GPU backend steps an ensemble's members together, so these must be equal \
                         (the CPU backend has no such limit)",
                        sc.name, sc.model, sc.grid.reorder_every, first.model, first.grid.reorder_every
                    ),
                });
            }
        }
        let parts: Vec<Agents> = members.iter().map(initial_agents).collect();
        let (agents, ranges) = Agents::concat(&parts);
        let members = members
            .iter()
            .zip(ranges)
            .map(|(sc, range)| GpuMember { sc: sc.clone(), leaders: Leaders::initial(sc), range })
            .collect();
        Self::assemble(members, agents, ctx)
    }

    /// The scenario of the first member.
    pub fn scenario(&self) -> &Scenario {
        &self.members[0].sc
    }

    /// The leaders of the first member.
    pub fn leaders(&self) -> Leaders {
        self.members[0].leaders
    }

    fn assemble(members: Vec<GpuMember>, agents: Agents, ctx: GpuContext) -> Result<Self> {
        let n = agents.len();
        let n_def = agents.n_defense;
        let k = members.len();
        // Each member has its own grid and coarse tables, one after another.
        let mut layouts = Vec::with_capacity(k);
        let (mut table, mut coarse) = (0usize, 0usize);
        for m in &members {
            let (t, c) = (Grid::table_size(m.range.len), Grid::coarse_size(m.range.len));
            layouts.push(MemberLayout {
                first: m.range.start as u32,
                n_defense: m.range.n_defense as u32,
                n: m.range.len as u32,
                table_start: table as u32,
                table: t as u32,
                coarse_start: coarse as u32,
                coarse: c as u32,
                n_all: n as u32,
                table_all: 0,
            });
            table += t;
            coarse += c;
        }
        layouts.iter_mut().for_each(|l| l.table_all = table as u32);
        let plan =
            TreePlan::new(&members.iter().map(|m| (m.range.start as u32, m.range.len as u32)).collect::<Vec<_>>());
        // Check every size against the adapter's limit before allocating anything,
        // and say how many agents would fit.
        let limit = ctx.summary.max_storage_buffer_binding_size.min(ctx.summary.max_buffer_size);
        if let Some((what, bytes)) = largest_buffer(n).filter(|&(_, b)| b > limit) {
            let mut lo = 1usize;
            let mut hi = n;
            while lo + 1 < hi {
                let mid = lo + (hi - lo) / 2;
                if largest_buffer(mid).is_some_and(|(_, b)| b <= limit) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Err(crate::Error::TooLarge {
                what: what.into(),
                n,
                bytes,
                limit,
                n_fit: lo,
                adapter: ctx.summary.name.clone(),
            });
        }
        let st = |what: &str, bytes: usize, per: usize| ctx.storage(what, bytes as u64, n, per as u64);
        let params: Vec<GpuParams> =
            members.iter().zip(&layouts).map(|(m, l)| GpuParams::new(&m.sc, &Derived::new(&m.sc), l)).collect();
        let member_of: Vec<u32> =
            members.iter().enumerate().flat_map(|(i, m)| std::iter::repeat_n(i as u32, m.range.len)).collect();
        let mode = if k == 1 { Members::One } else { Members::Many };
        // Per-defender buffers are indexed by agent: up to the last member's defense.
        let def_end = members.iter().map(|m| m.range.start + m.range.n_defense).max().unwrap_or(0);
        let (params_buf, step_buf) = match mode {
            Members::One => {
                (ctx.uniform("params", bytes_of(&params)), ctx.uniform("step", bytemuck::bytes_of(&GpuStep::default())))
            }
            Members::Many => {
                (ctx.storage_init("params", bytes_of(&params), n)?, st("step", std::mem::size_of::<GpuStep>() * k, 0)?)
            }
        };
        let buf = Buffers {
            params: params_buf,
            step: step_buf,
            member_of: ctx.storage_init("member_of", bytes_of(&member_of), n)?,
            pos: st("pos", 8 * n, 8)?,
            vel: st("vel", 8 * n, 8)?,
            class: st("class", 4 * n, 4)?,
            alert: st("alert", 4 * n, 4)?,
            barrier: st("barrier", 4 * n, 4)?,
            sensed: st("sensed", 4 * n, 4)?,
            force: st("force", 8 * n, 8)?,
            agent_bucket: st("agent_bucket", 4 * n, 4)?,
            bucket_count: st("bucket_count", 4 * table, 16)?,
            bucket_start: st("bucket_start", 4 * (table + 1), 16)?,
            block_sums: st("block_sums", 4 * table.div_ceil(REDUCE_WG), 1)?,
            cursor: st("cursor", 4 * table, 16)?,
            sorted_ids: st("sorted_ids", 4 * n, 4)?,
            coarse: st("coarse", 4 * coarse, 4)?,
            orig_id: st("orig_id", 4 * n, 4)?,
            scratch: st("scratch", 8 * n, 8)?,
            entries: st("entries", 24 * n, 24)?,
            keys: st("keys", 4 * def_end, 4)?,
            target: st("target", 4 * def_end, 4)?,
            push: st("push", 8 * def_end, 8)?,
            partials: st("partials", 8 * plan.partials, 1)?,
            counters: st("counters", std::mem::size_of::<GpuCounters>() * k, 1)?,
            hist: st("hist", 4 * RADIX_BINS * k, 1)?,
        };
        let tree: Vec<wgpu::Buffer> =
            plan.levels.iter().map(|l| ctx.storage_init("tree blocks", bytes_of(l), n)).collect::<Result<_>>()?;
        let passes = Self::build_passes(&ctx, &buf, mode, (n, n_def, table), &tree)?;
        let mut sim = GpuSim {
            step_index: 0,
            ctx,
            buf,
            passes,
            n,
            n_def,
            table,
            finals: plan.finals as u64,
            host: agents,
            host_step: None,
            renderer: None,
            metrics: None,
            profiler: std::cell::RefCell::new(None),
            analyses: vec![ThreatAnalysis::default(); k],
            sels: vec![RadixSelect::new(0, 0); k],
            sums: vec![crate::metrics::MetricSums::default(); k],
            steps: vec![GpuStep::default(); k],
            mode,
            members,
            external: None,
        };
        sim.upload()?;
        Ok(sim)
    }

    fn build_passes(
        ctx: &GpuContext,
        b: &Buffers,
        mode: Members,
        (n, n_def, table): (usize, usize, usize),
        tree: &[wgpu::Buffer],
    ) -> Result<Passes> {
        let wg = workgroup_size();
        let rw = REDUCE_WG as u32;
        // Defense passes: a single simulation's defense is 0..n_def; an
        // ensemble's lies in every member's range, so they run over all agents.
        let nd = if mode == Members::One { n_def } else { n };
        let bound = |module: &wgpu::ShaderModule,
                     entry: &str,
                     layout: &[(u32, Bind)],
                     bufs: &[&wgpu::Buffer],
                     invocations: usize,
                     size: u32| {
            let (l, v) = member_bindings(b, mode, layout, bufs);
            bind_pass(ctx, module, entry, &l, &v, invocations, size)
        };
        let m_grid = ctx.module("build_grid", include_str!("../../shaders/build_grid.wgsl"), false, mode)?;
        let grid = vec![
            bound(
                &m_grid,
                "grid_count",
                &[(2, R), (3, W), (4, W)],
                &[&b.pos, &b.agent_bucket, &b.bucket_count],
                n,
                wg,
            )?,
            bound(
                &m_grid,
                "grid_scan_local",
                &[(4, W), (5, W), (6, W)],
                &[&b.bucket_count, &b.bucket_start, &b.block_sums],
                table,
                rw,
            )?,
            bound(&m_grid, "grid_scan_blocks", &[(5, W), (6, W)], &[&b.bucket_start, &b.block_sums], 1, 1)?,
            bound(
                &m_grid,
                "grid_scan_add",
                &[(5, W), (6, W), (7, W)],
                &[&b.bucket_start, &b.block_sums, &b.cursor],
                table,
                rw,
            )?,
            bound(
                &m_grid,
                "grid_scatter",
                &[(3, W), (7, W), (8, W)],
                &[&b.agent_bucket, &b.cursor, &b.sorted_ids],
                n,
                wg,
            )?,
            bound(&m_grid, "grid_sort", &[(5, W), (8, W)], &[&b.bucket_start, &b.sorted_ids], table, wg)?,
            bound(&m_grid, "grid_fill", &[(2, R), (8, W), (9, W)], &[&b.pos, &b.sorted_ids, &b.entries], n, wg)?,
            bound(&m_grid, "grid_coarse", &[(2, R), (10, W)], &[&b.pos, &b.coarse], n, wg)?,
        ];
        // Passes that read the grid: bucket starts (2) and entries (3) first.
        let g = |extra: &[(u32, Bind)]| -> Vec<(u32, Bind)> {
            let mut v = vec![(2, R), (3, R)];
            v.extend_from_slice(extra);
            v
        };
        let m = ctx.module("detect", include_str!("../../shaders/detect.wgsl"), true, mode)?;
        let detect = bound(
            &m,
            "detect",
            &g(&[(4, R), (5, R), (6, R), (7, W), (15, R)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.class, &b.alert, &b.sensed, &b.coarse],
            n,
            wg,
        )?;
        let m = ctx.module("propagate", include_str!("../../shaders/propagate.wgsl"), true, mode)?;
        let propagate = bound(
            &m,
            "propagate",
            &g(&[(4, R), (5, R), (6, R), (7, W)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.class, &b.sensed, &b.alert],
            nd,
            wg,
        )?;
        let m = ctx.module("reduce_threats", include_str!("../../shaders/reduce_threats.wgsl"), false, mode)?;
        let blocks0 = tree[0].size() as usize / std::mem::size_of::<GpuBlock>() * REDUCE_WG;
        let reduce_threats = bound(
            &m,
            "reduce_threats",
            &[(4, R), (5, R), (6, R), (7, R), (8, W), (9, W), (10, R)],
            &[&b.pos, &b.class, &b.alert, &b.sensed, &b.partials, &b.counters, &tree[0]],
            blocks0,
            rw,
        )?;
        let reduce_spread = bound(
            &m,
            "reduce_spread",
            &[(4, R), (7, R), (8, W), (10, R)],
            &[&b.pos, &b.sensed, &b.partials, &tree[0]],
            blocks0,
            rw,
        )?;
        let mut reduce_levels = Vec::new();
        for t in &tree[1..] {
            let blocks = t.size() as usize / std::mem::size_of::<GpuBlock>() * REDUCE_WG;
            reduce_levels.push(bound(&m, "reduce_level", &[(8, W), (10, R)], &[&b.partials, t], blocks, rw)?);
        }
        let m = ctx.module("select_barrier", include_str!("../../shaders/select_barrier.wgsl"), false, mode)?;
        let barrier_keys = bound(&m, "barrier_keys", &[(4, R), (5, W)], &[&b.pos, &b.keys], nd, wg)?;
        let barrier_histogram = bound(
            &m,
            "barrier_histogram",
            &[(5, W), (6, R), (7, R), (8, W)],
            &[&b.keys, &b.class, &b.alert, &b.hist],
            nd,
            wg,
        )?;
        let barrier_mark = bound(
            &m,
            "barrier_mark",
            &[(5, W), (6, R), (7, R), (9, W)],
            &[&b.keys, &b.class, &b.alert, &b.barrier],
            nd,
            wg,
        )?;
        let m = ctx.module("alpha", include_str!("../../shaders/alpha.wgsl"), true, mode)?;
        let alpha = bound(
            &m,
            "alpha",
            &g(&[(4, R), (5, R), (6, R), (7, W)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.vel, &b.class, &b.force],
            nd,
            wg,
        )?;
        let m = ctx.module("skin", include_str!("../../shaders/skin.wgsl"), false, mode)?;
        let skin = bound(&m, "skin", &[(4, R), (5, R), (6, R), (7, W)], &[&b.pos, &b.vel, &b.class, &b.force], nd, wg)?;
        let m = ctx.module("barrier", include_str!("../../shaders/barrier.wgsl"), true, mode)?;
        let barrier = bound(
            &m,
            "barrier",
            &g(&[(4, R), (5, R), (6, R), (7, W), (8, W), (9, W)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.class, &b.barrier, &b.force, &b.target, &b.push],
            nd,
            wg,
        )?;
        let barrier_reaction = bound(
            &m,
            "barrier_reaction",
            &g(&[(4, R), (7, W), (8, W), (9, W)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.force, &b.target, &b.push],
            n,
            wg,
        )?;
        let m = ctx.module("olfati_saber", include_str!("../../shaders/olfati_saber.wgsl"), true, mode)?;
        let olfati_saber = bound(
            &m,
            "olfati_saber",
            &g(&[(4, R), (5, R), (6, R), (7, W)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.vel, &b.class, &b.force],
            n,
            wg,
        )?;
        let m = ctx.module("contact", include_str!("../../shaders/contact.wgsl"), true, mode)?;
        let contact = bound(
            &m,
            "contact",
            &g(&[(4, R), (5, R), (6, W), (15, R)]),
            &[&b.bucket_start, &b.entries, &b.pos, &b.class, &b.force, &b.coarse],
            n,
            wg,
        )?;
        let m = ctx.module("integrate", include_str!("../../shaders/integrate.wgsl"), false, mode)?;
        let integrate =
            bound(&m, "integrate", &[(4, W), (5, W), (6, R), (7, R)], &[&b.pos, &b.vel, &b.class, &b.force], n, wg)?;
        ctx.check("creating the pipelines")?;
        // Renumbering: (pass, bytes per agent) for each per-agent array, then the ids.
        let mut reorder = Vec::new();
        for (buf, vec2) in [
            (&b.pos, true),
            (&b.vel, true),
            (&b.class, false),
            (&b.alert, false),
            (&b.barrier, false),
            (&b.orig_id, false),
        ] {
            let (entry, src, dst, per) = if vec2 { ("reorder_vec2", 11, 12, 8) } else { ("reorder_u32", 13, 14, 4) };
            reorder.push((
                bound(&m_grid, entry, &[(9, W), (src, R), (dst, W)], &[&b.entries, buf, &b.scratch], n, wg)?,
                per,
            ));
        }
        reorder.push((bound(&m_grid, "reorder_ids", &[(9, W)], &[&b.entries], n, wg)?, 0));
        Ok(Passes {
            grid,
            reorder,
            detect,
            propagate,
            reduce_threats,
            reduce_spread,
            reduce_levels,
            barrier_keys,
            barrier_histogram,
            barrier_mark,
            alpha,
            skin,
            barrier,
            barrier_reaction,
            olfati_saber,
            contact,
            integrate,
        })
    }

    /// The adapter's name.
    pub fn adapter_name(&self) -> &str {
        &self.ctx.summary.name
    }

    /// Bytes of the GPU buffers: the step's, and the metric reductions' once
    /// created (the renderer's frame target is not counted).
    pub fn buffer_bytes(&self) -> u64 {
        let b = &self.buf;
        [
            &b.pos,
            &b.vel,
            &b.class,
            &b.alert,
            &b.barrier,
            &b.sensed,
            &b.force,
            &b.agent_bucket,
            &b.bucket_count,
            &b.bucket_start,
            &b.block_sums,
            &b.cursor,
            &b.sorted_ids,
            &b.coarse,
            &b.orig_id,
            &b.scratch,
            &b.entries,
            &b.keys,
            &b.target,
            &b.push,
            &b.partials,
            &b.counters,
            &b.hist,
        ]
        .iter()
        .map(|x| x.size())
        .sum::<u64>()
            + self.metrics.as_ref().map_or(0, |m| m.bytes())
    }

    /// Replaces the state on the GPU (for `verify`: both backends from one state).
    pub fn set_state(&mut self, agents: &Agents, leaders: Leaders, step_index: u32) -> Result<()> {
        assert_eq!(agents.len(), self.n, "agent count is fixed per run");
        assert_eq!(self.members.len(), 1, "set_state is for single simulations");
        self.host = agents.clone();
        self.members[0].leaders = leaders;
        self.step_index = step_index;
        self.upload()
    }

    /// Uploads the host copy of the agents.
    fn upload(&mut self) -> Result<()> {
        let q = &self.ctx.queue;
        let a = &self.host;
        q.write_buffer(&self.buf.pos, 0, bytes_of(&a.pos));
        q.write_buffer(&self.buf.vel, 0, bytes_of(&a.vel));
        q.write_buffer(&self.buf.class, 0, bytes_of(&a.class));
        q.write_buffer(&self.buf.alert, 0, bytes_of(&a.alert));
        q.write_buffer(&self.buf.barrier, 0, bytes_of(&a.barrier));
        q.write_buffer(&self.buf.orig_id, 0, bytes_of(&a.orig_id));
        self.host_step = Some(self.step_index);
        self.ctx.check("uploading the agents")
    }

    fn read_vec2(&self, b: &wgpu::Buffer, count: usize) -> Result<Vec<Vec2>> {
        Ok(bytemuck::cast_slice(&self.ctx.read(b, 0, 8 * count as u64)?).to_vec())
    }

    fn read_u32(&self, b: &wgpu::Buffer, count: usize) -> Result<Vec<u32>> {
        Ok(bytemuck::cast_slice(&self.ctx.read(b, 0, 4 * count as u64)?).to_vec())
    }

    /// The agents after the last step (read back from the GPU once per step at most).
    pub fn read_agents(&mut self) -> Result<&Agents> {
        if self.host_step != Some(self.step_index) {
            self.host.pos = self.read_vec2(&self.buf.pos, self.n)?;
            self.host.vel = self.read_vec2(&self.buf.vel, self.n)?;
            self.host.alert = self.read_u32(&self.buf.alert, self.n)?;
            self.host.barrier = self.read_u32(&self.buf.barrier, self.n)?;
            self.host.class = self.read_u32(&self.buf.class, self.n)?;
            self.host.orig_id = self.read_u32(&self.buf.orig_id, self.n)?;
            self.host_step = Some(self.step_index);
        }
        Ok(&self.host)
    }

    /// Times every pass with GPU timestamp queries from now on (false when the
    /// adapter has none).
    pub fn enable_profiling(&self) -> bool {
        if !self.ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return false;
        }
        let queries = self.ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: PROFILE_QUERIES,
        });
        let resolve = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: 8 * PROFILE_QUERIES as u64,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        *self.profiler.borrow_mut() = Some(Profiler { queries, resolve, labels: Vec::new(), totals: Vec::new() });
        true
    }

    /// Reads the timestamps written so far and returns the accumulated
    /// milliseconds per pass name (empty when not profiling).
    pub fn pass_milliseconds(&self) -> Result<Vec<(String, f64)>> {
        let mut guard = self.profiler.borrow_mut();
        let Some(p) = guard.as_mut() else { return Ok(Vec::new()) };
        if !p.labels.is_empty() {
            let n = 2 * p.labels.len() as u32;
            let mut enc = self.ctx.device.create_command_encoder(&Default::default());
            enc.resolve_query_set(&p.queries, 0..n, &p.resolve, 0);
            self.ctx.queue.submit([enc.finish()]);
            let raw = self.ctx.read(&p.resolve, 0, 8 * n as u64)?;
            let ts: &[u64] = bytemuck::cast_slice(&raw);
            let period_ms = self.ctx.queue.get_timestamp_period() as f64 * 1e-6;
            for (k, name) in p.labels.drain(..).enumerate() {
                let ms = ts[2 * k + 1].saturating_sub(ts[2 * k]) as f64 * period_ms;
                match p.totals.iter_mut().find(|t| t.0 == name) {
                    Some(t) => t.1 += ms,
                    None => p.totals.push((name, ms)),
                }
            }
        }
        Ok(p.totals.clone())
    }

    /// Rebuilds the neighbour grid from the current positions (for rendering links).
    pub(crate) fn rebuild_grid(&self) {
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.buf.bucket_count, 0, None);
        enc.clear_buffer(&self.buf.coarse, 0, None);
        for b in &self.passes.grid {
            self.dispatch(&mut enc, b);
        }
        self.ctx.queue.submit([enc.finish()]);
    }

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no agents.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of defense agents.
    pub fn n_defense(&self) -> usize {
        self.n_def
    }

    pub(crate) fn dispatch(&self, enc: &mut wgpu::CommandEncoder, b: &Bound) {
        let (x, y) = groups(b.invocations, b.size, self.ctx.summary.max_compute_workgroups_per_dimension);
        let mut prof = self.profiler.borrow_mut();
        let slot = prof.as_mut().and_then(|p| p.claim(&b.pass.name));
        let writes = slot.map(|i| wgpu::ComputePassTimestampWrites {
            query_set: &prof.as_ref().expect("profiling").queries,
            beginning_of_pass_write_index: Some(i),
            end_of_pass_write_index: Some(i + 1),
        });
        let mut cp = enc
            .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(&b.pass.name), timestamp_writes: writes });
        cp.set_pipeline(&b.pass.pipeline);
        cp.set_bind_group(0, &b.group, &[]);
        cp.dispatch_workgroups(x, y, 1);
    }

    pub(crate) fn submit(&self, enc: wgpu::CommandEncoder) -> wgpu::CommandEncoder {
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.device.create_command_encoder(&Default::default())
    }

    /// Uploads every member's Step: its leaders, analysis and selection state.
    fn write_steps(&mut self, an: &[ThreatAnalysis], sel: &[RadixSelect]) {
        for (m, st) in self.steps.iter_mut().enumerate() {
            *st = GpuStep::from((&self.members[m].leaders, &an[m], &sel[m]));
        }
        self.ctx.queue.write_buffer(&self.buf.step, 0, bytes_of(&self.steps));
    }

    /// Reads every member's final tree sum and counters.
    fn read_sums(&self) -> Result<(Vec<Vec2>, Vec<GpuCounters>)> {
        let k = self.members.len() as u64;
        let v = bytemuck::cast_slice(&self.ctx.read(&self.buf.partials, 8 * self.finals, 8 * k)?).to_vec();
        let c = bytemuck::cast_slice(&self.ctx.read(&self.buf.counters, 0, 16 * k)?).to_vec();
        Ok((v, c))
    }

    /// Submits the encoder and records buffers when tracing.
    fn flush(
        &self,
        enc: wgpu::CommandEncoder,
        trace: &mut Option<&mut Trace>,
        pass: &'static str,
        what: &[(&'static str, &wgpu::Buffer, usize, bool)],
    ) -> Result<wgpu::CommandEncoder> {
        if trace.is_none() {
            return Ok(enc);
        }
        let enc = self.submit(enc);
        for &(name, b, count, is_vec2) in what {
            let data = if is_vec2 {
                TraceData::Vec2(self.read_vec2(b, count)?)
            } else {
                TraceData::U32(self.read_u32(b, count)?)
            };
            record(trace, pass, name, || data);
        }
        Ok(enc)
    }

    /// Advances one step; with `trace` (single simulations), records every
    /// pass's outputs. Returns each member's threat analysis.
    pub fn step_traced(&mut self, mut trace: Option<&mut Trace>) -> Result<&[ThreatAnalysis]> {
        if self.profiler.borrow().is_some() {
            // Fold the previous step's timestamps into the totals, freeing the queries.
            self.pass_milliseconds()?;
        }
        let k = self.members.len();
        assert!(trace.is_none() || k == 1, "traces are recorded for single simulations");
        let (n, n_def) = (self.n, self.n_def);
        let sc0 = &self.members[0].sc;
        let adaptive = sc0.model == DefenseModel::Adaptive;
        let every = sc0.grid.reorder_every;
        let skin = self.members.iter().any(|m| m.sc.skin.enabled);
        // The per-member analyses and selections, in buffers kept between steps.
        let mut analyses = std::mem::take(&mut self.analyses);
        analyses.clear();
        analyses.resize(k, ThreatAnalysis::default());
        let mut sels = std::mem::take(&mut self.sels);
        sels.clear();
        sels.resize(k, RadixSelect::new(0, 0));
        self.write_steps(&analyses, &sels);
        let p = &self.passes;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());

        // Sensing.
        enc.clear_buffer(&self.buf.bucket_count, 0, None);
        enc.clear_buffer(&self.buf.coarse, 0, None);
        for b in &p.grid {
            self.dispatch(&mut enc, b);
        }
        if every > 0 && self.step_index % every == 0 {
            let arrays =
                [&self.buf.pos, &self.buf.vel, &self.buf.class, &self.buf.alert, &self.buf.barrier, &self.buf.orig_id];
            for ((pass, per), dst) in p.reorder.iter().zip(arrays) {
                self.dispatch(&mut enc, pass);
                enc.copy_buffer_to_buffer(&self.buf.scratch, 0, dst, 0, (per * n) as u64);
            }
            self.dispatch(&mut enc, &p.reorder[6].0);
        }
        if trace.is_some() {
            enc = self.submit(enc);
            let entries: Vec<GridEntry> =
                bytemuck::cast_slice(&self.ctx.read(&self.buf.entries, 0, 24 * n as u64)?).to_vec();
            let start = self.read_u32(&self.buf.bucket_start, self.table + 1)?;
            record(&mut trace, "build_grid", "bucket_start", || TraceData::U32(start));
            trace_entries(&mut trace, &entries);
        }
        if adaptive {
            self.dispatch(&mut enc, &p.detect);
            enc = self.flush(enc, &mut trace, "detect", &[("sensed", &self.buf.sensed, n, false)])?;
            self.dispatch(&mut enc, &p.propagate);
            enc = self.flush(enc, &mut trace, "propagate", &[("alert", &self.buf.alert, n_def, false)])?;

            // Threat analysis: two fixed-size reductions per member, then the shared function.
            enc.clear_buffer(&self.buf.counters, 0, None);
            self.dispatch(&mut enc, &p.reduce_threats);
            for l in &p.reduce_levels {
                self.dispatch(&mut enc, l);
            }
            self.submit(enc);
            let (sum_pos, counters) = self.read_sums()?;
            let sums: Vec<ThreatSums> = (0..k)
                .map(|m| ThreatSums {
                    n_perceived: counters[m].n_perceived,
                    sum_pos: sum_pos[m],
                    n_alerted: counters[m].n_alerted,
                    n_alerted_outer: counters[m].n_alerted_outer,
                })
                .collect();
            for (a, s) in analyses.iter_mut().zip(&sums) {
                a.p_c = centroid(s).unwrap_or(Vec2::ZERO);
            }
            self.write_steps(&analyses, &sels);
            let p = &self.passes;
            let mut e = self.ctx.device.create_command_encoder(&Default::default());
            self.dispatch(&mut e, &p.reduce_spread);
            for l in &p.reduce_levels {
                self.dispatch(&mut e, l);
            }
            self.submit(e);
            let (spread_v, _) = self.read_sums()?;
            for m in 0..k {
                let spread = SpreadSums { sum_dist: spread_v[m].x, sum_dist2: spread_v[m].y };
                let mb = &self.members[m];
                record(&mut trace, "reduce_threats", "sums", || sums_scalars(&sums[m], &spread));
                analyses[m] = analyse_threats(&sums[m], &spread, mb.range.n_defense, mb.leaders.q_d, &mb.sc.response);
                record(&mut trace, "analyse_threats", "analysis", || analysis_scalars(&analyses[m]));
                sels[m] = RadixSelect::new(analyses[m].n_barrier, sums[m].n_alerted_outer);
            }

            // Barrier selection: radix passes with a 256-bin readback per member each.
            self.write_steps(&analyses, &sels);
            let p = &self.passes;
            enc = self.ctx.device.create_command_encoder(&Default::default());
            if sels.iter().any(|s| s.need_any) {
                self.dispatch(&mut enc, &p.barrier_keys);
            }
            while sels.iter().any(|s| !s.done) {
                enc.clear_buffer(&self.buf.hist, 0, None);
                self.dispatch(&mut enc, &self.passes.barrier_histogram);
                self.submit(enc);
                let raw = self.ctx.read(&self.buf.hist, 0, (4 * RADIX_BINS * k) as u64)?;
                let hist: &[u32] = bytemuck::cast_slice(&raw);
                for (m, sel) in sels.iter_mut().enumerate().filter(|(_, s)| !s.done) {
                    let h: &[u32; RADIX_BINS] = hist[m * RADIX_BINS..][..RADIX_BINS].try_into().expect("256 bins");
                    if !sel.feed(h) {
                        return Err(crate::Error::Gpu {
                            during: "selecting the barrier units".into(),
                            message: format!(
                                "member {m}: a radix histogram holds fewer than the {} candidates still needed",
                                sel.need
                            ),
                        });
                    }
                }
                self.write_steps(&analyses, &sels);
                enc = self.ctx.device.create_command_encoder(&Default::default());
            }
            let p = &self.passes;
            self.dispatch(&mut enc, &p.barrier_mark);
            enc = self.flush(enc, &mut trace, "select_barrier", &[("barrier", &self.buf.barrier, n_def, false)])?;

            // Forces on the defense.
            self.dispatch(&mut enc, &p.alpha);
            enc = self.flush(enc, &mut trace, "alpha", &[("force", &self.buf.force, n_def, true)])?;
            if skin {
                self.dispatch(&mut enc, &p.skin);
                enc = self.flush(enc, &mut trace, "skin", &[("force", &self.buf.force, n_def, true)])?;
            }
            self.dispatch(&mut enc, &p.barrier);
            enc = self.flush(
                enc,
                &mut trace,
                "barrier",
                &[
                    ("force", &self.buf.force, n_def, true),
                    ("target", &self.buf.target, n_def, false),
                    ("push", &self.buf.push, n_def, true),
                ],
            )?;
        }
        let p = &self.passes;
        self.dispatch(&mut enc, &p.olfati_saber);
        enc = self.flush(enc, &mut trace, "olfati_saber", &[("force", &self.buf.force, n, true)])?;
        if adaptive && analyses.iter().any(|a| a.n_barrier > 0) {
            self.dispatch(&mut enc, &p.barrier_reaction);
            enc = self.flush(enc, &mut trace, "barrier_reaction", &[("force", &self.buf.force, n, true)])?;
        }
        self.dispatch(&mut enc, &p.contact);
        enc = self.flush(enc, &mut trace, "contact", &[("force", &self.buf.force, n, true)])?;
        match &self.external {
            Some(x) if x.active => self.dispatch(&mut enc, &x.pass),
            _ => self.dispatch(&mut enc, &p.integrate),
        }
        enc = self.flush(
            enc,
            &mut trace,
            "integrate",
            &[("pos", &self.buf.pos, n, true), ("vel", &self.buf.vel, n, true)],
        )?;
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.check("running a step")?;
        for m in &mut self.members {
            m.leaders.advance(&m.sc);
        }
        self.step_index += 1;
        self.analyses = analyses;
        self.sels = sels;
        Ok(&self.analyses)
    }

    /// Advances one step.
    pub fn step(&mut self) -> Result<&[ThreatAnalysis]> {
        self.step_traced(None)
    }

    /// Waits until the GPU has finished all submitted work.
    pub fn finish(&self) -> Result<()> {
        self.ctx
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| crate::Error::Gpu { during: "waiting for the GPU".into(), message: e.to_string() })?;
        self.ctx.check("running a step")
    }
}
