//! The GPU backend: the step list [`crate::step::STEP`] as WGSL compute
//! dispatches over storage buffers that stay on the GPU (the plan of
//! [`crate::gpu::runner`]). The host waits on the device once per step of the
//! adaptive model, for the threat analysis's fixed-size readback (counters and
//! tree sums); the barrier selection runs wholly on the GPU. The metric sums
//! are one more wait, or none: with the look-ahead ([`crate::gpu::ahead`]) they
//! come back in one map with the next step's readback. Agent state is read
//! back only when asked ([`GpuSim::read_agents`]: snapshots, frames, checkpoints).

use glam::Vec2;

use crate::cpu::dimension::Model;

use crate::analysis::ThreatAnalysis;
use crate::buffers::Buf;
use crate::cpu::build_grid::Grid;
use crate::cpu::reduce_threats::cluster::ClusterSums;
use crate::cpu::reduce_threats::{SpreadSums, ThreatSums};
use crate::error::Result;
use crate::gpu::bind::Bound;
pub(crate) use crate::gpu::buffers::Buffers;
use crate::gpu::buffers::{element_bytes, Counts, Dims};
use crate::gpu::context::{groups, GpuContext, Members};
use crate::gpu::runner::{Builder, Extents, Plan, PlanStage};
use crate::gpu::shader::Dim;
pub use crate::gpu::types::GpuMember;
use crate::gpu::types::{step_bytes, workgroup_size, GpuParams, GpuSelect, MemberLayout, TreePlan};
use crate::kernel::params::ObstacleLayout;
use crate::obstacle::ObstacleSet;
use crate::params::MAX_CLUSTERS;
use crate::scenario::Scenario;
use crate::state::{initial_agents_in, Agents, Leaders, MemberRange, AGENT_ARRAYS};
use crate::step::Conditions;

/// A simulation on the GPU backend, or an ensemble of independent ones in
/// one set of buffers: every pass is one dispatch over the agents of all
/// members, each agent reading its member's constants; each analysis stage
/// is one readback for all members. Generic over the space (`V`: `Vec2`, or
/// `Vec3A` in 3-D): the modules are composed and the buffers laid out in
/// `Dim::of::<V>()`.
pub struct GpuSim<V: Model = Vec2> {
    /// The members (one for a single simulation).
    pub members: Vec<GpuMember<V>>,
    /// Steps taken.
    pub step_index: u32,
    pub(crate) ctx: GpuContext,
    pub(crate) buf: Buffers,
    pub(crate) plan: Plan,
    ext: Extents,
    /// The frame renderer, once a frame was drawn (it binds this simulation's buffers).
    pub(crate) renderer: Option<crate::gpu::draw::GpuRenderer>,
    pub(crate) metrics: Option<crate::gpu::metrics::GpuMetrics>,
    n: usize,
    n_def: usize,
    table: usize,
    /// Index (in vectors) of member 0's final tree sum in `partials`.
    pub(crate) finals: u64,
    /// Index (in vectors) of member 0's lane 0 final sum of the clusters' trees.
    pub(crate) front_finals: u64,
    pub(crate) host: Agents<V>,
    host_step: Option<u32>,
    profiler: std::cell::RefCell<Option<Profiler>>,
    pub(crate) analyses: Vec<ThreatAnalysis<V>>,
    pub(crate) sums: Vec<crate::metrics::MetricSums>,
    /// The members' `Step` values as uploaded (`GpuStep` or `GpuStep3`, back to back).
    pub(crate) steps: Vec<u8>,
    /// The members' kernel parameters (as uploaded; the step's conditions read them).
    pub(crate) params: Vec<GpuParams>,
    /// How the members' constants reach the shaders.
    pub(crate) mode: Members,
    /// Whether the external force is set (its buffer is `external_force`).
    pub(crate) external: bool,
    /// Whether [`GpuSim::metric_sums`] runs the next step's first half with
    /// the metric passes ([`crate::gpu::ahead`]); off until asked.
    pub(crate) lookahead: bool,
    /// The next step's readback when the look-ahead read it (its first half
    /// has run on the GPU; undone by [`GpuSim::settle`] when the state is used).
    pub(crate) ahead: std::cell::RefCell<Option<Readback<V>>>,
    /// The agent arrays as they were before the look-ahead (one per
    /// [`AGENT_ARRAYS`] entry, made with the first look-ahead).
    pub(crate) backup: Vec<wgpu::Buffer>,
}

/// The host stage's readback, parsed: per member.
pub(crate) struct Readback<V: Model> {
    pub(crate) sums: Vec<ThreatSums<V>>,
    pub(crate) spread: Vec<SpreadSums>,
    pub(crate) clusters: Vec<ClusterSums<V>>,
    pub(crate) select: Vec<GpuSelect>,
}

fn bytes_of<T: bytemuck::Pod>(v: &[T]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// The largest storage buffer a simulation of `n` agents needs: (name, bytes),
/// by the buffer table's size rules (one member of `n` agents; the trees'
/// partial sums, a few per 256 agents, left out) and the metric reductions'
/// sort keys, laid out in `dim`.
fn largest_buffer(n: usize, dim: Dim) -> Option<(&'static str, u64)> {
    let c = Counts {
        n,
        def_end: n,
        table: Grid::table_size(n),
        coarse: Grid::coarse_size(n),
        partials: 0,
        members: 1,
        dim,
        obstacles: Default::default(),
    };
    let table = Buf::ALL.iter().map(|&b| (b.name(), crate::gpu::buffers::size(b).bytes(&c).0));
    table.chain([("sort keys", 8 * n as u64)]).max_by_key(|&(_, b)| b)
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

/// Where each member lies in the shared buffers (its grid and coarse tables
/// one after another), and the tables' total sizes.
fn member_layouts<V: Model>(
    members: &[GpuMember<V>],
    n: usize,
    obstacles: &[ObstacleLayout],
) -> (Vec<MemberLayout>, usize, usize) {
    let mut layouts = Vec::with_capacity(members.len());
    let (mut table, mut coarse) = (0usize, 0usize);
    for (m, &o) in members.iter().zip(obstacles) {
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
            obstacles: o,
        });
        table += t;
        coarse += c;
    }
    layouts.iter_mut().for_each(|l| l.table_all = table as u32);
    (layouts, table, coarse)
}

/// Writes the obstacle arrays (issue 22; left zero, one element each, without obstacles).
fn upload_obstacles(ctx: &GpuContext, buf: &Buffers, o: &ObstacleSet) {
    let write = |b: Buf, bytes: &[u8]| {
        if !bytes.is_empty() {
            ctx.queue.write_buffer(buf.get(b), 0, bytes);
        }
    };
    write(Buf::Obstacles, bytes_of(&o.obstacles));
    write(Buf::ObstacleVerts, bytes_of(&o.verts));
    write(Buf::ObstacleCells, bytes_of(&o.cells));
    write(Buf::ObstacleIds, bytes_of(&o.ids));
}

/// Checks every size against the adapter's limit before allocating anything,
/// and says how many agents would fit.
fn check_fits(ctx: &GpuContext, n: usize, dim: Dim) -> Result<()> {
    let limit = ctx.summary.max_storage_buffer_binding_size.min(ctx.summary.max_buffer_size);
    let Some((what, bytes)) = largest_buffer(n, dim).filter(|&(_, b)| b > limit) else { return Ok(()) };
    let (mut lo, mut hi) = (1usize, n);
    while lo + 1 < hi {
        let mid = lo + (hi - lo) / 2;
        if largest_buffer(mid, dim).is_some_and(|(_, b)| b <= limit) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Err(crate::Error::TooLarge { what: what.into(), n, bytes, limit, n_fit: lo, adapter: ctx.summary.name.clone() })
}

impl GpuSim {
    /// A planar GPU simulation at the scenario's initial state ([`GpuSim::new_in`]).
    pub fn new(sc: &Scenario) -> Result<Self> {
        Self::new_in(sc)
    }

    /// A planar ensemble ([`GpuSim::ensemble_in`]).
    pub fn ensemble(members: &[Scenario], ctx: GpuContext) -> Result<Self> {
        Self::ensemble_in(members, ctx)
    }
}

impl<V: Model> GpuSim<V> {
    /// A GPU simulation at the scenario's initial state, on the best adapter.
    pub fn new_in(sc: &Scenario) -> Result<Self> {
        Self::from_state(sc, initial_agents_in(sc), Leaders::initial_in(sc), GpuContext::new()?)
    }

    /// An ensemble at the members' initial states. The members may differ in
    /// every parameter, seed and agent count, but share the defense model and
    /// the renumbering period (the passes dispatched depend on them).
    pub fn ensemble_in(members: &[Scenario], ctx: GpuContext) -> Result<Self> {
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
        let parts: Vec<Agents<V>> = members.iter().map(initial_agents_in).collect();
        let (agents, ranges) = Agents::concat(&parts);
        let members = members
            .iter()
            .zip(ranges)
            .map(|(sc, range)| GpuMember {
                sc: sc.clone(),
                leaders: Leaders::initial_in(sc),
                range,
                reports: Default::default(),
            })
            .collect();
        Self::assemble(members, agents, ctx)
    }
}

impl<V: Model> GpuSim<V> {
    /// A GPU simulation from a given state on a given context.
    pub fn from_state(sc: &Scenario, agents: Agents<V>, leaders: Leaders<V>, ctx: GpuContext) -> Result<Self> {
        let range = MemberRange { start: 0, n_defense: agents.n_defense, len: agents.len() };
        Self::assemble(vec![GpuMember { sc: sc.clone(), leaders, range, reports: Default::default() }], agents, ctx)
    }

    /// The dimension the modules are composed and the buffers laid out in.
    pub const DIM: Dim = Dim::of::<V>();

    /// The scenario of the first member.
    pub fn scenario(&self) -> &Scenario {
        &self.members[0].sc
    }

    /// The leaders of the first member.
    pub fn leaders(&self) -> Leaders<V> {
        self.members[0].leaders
    }

    fn assemble(members: Vec<GpuMember<V>>, agents: Agents<V>, ctx: GpuContext) -> Result<Self> {
        if Self::DIM == Dim::Three {
            if let Some(m) = members.iter().find(|m| m.sc.response.analysis == crate::params::Analysis::Clustered) {
                return Err(crate::Error::BadOption {
                    option: "response.analysis",
                    message: format!(
                        "{}: the GPU backend runs the clustered threat analysis in 2-D only (its clusters on the \
                         sphere are the CPU's, cpu::reduce_threats::sphere); use analysis = \"single\" or the CPU backend",
                        m.sc.name
                    ),
                });
            }
        }
        let n = agents.len();
        let n_def = agents.n_defense;
        let k = members.len();
        // Every member's obstacles back to back, each member's range in its params.
        let sets: Vec<ObstacleSet> = members.iter().map(|m| ObstacleSet::new(&m.sc.obstacles, V::DIM)).collect();
        let (obstacles, obstacle_layouts) = ObstacleSet::concat(&sets);
        let (layouts, table, coarse) = member_layouts(&members, n, &obstacle_layouts);
        let plan =
            TreePlan::new(&members.iter().map(|m| (m.range.start as u32, m.range.len as u32)).collect::<Vec<_>>());
        check_fits(&ctx, n, Self::DIM)?;
        let params: Vec<GpuParams> = members.iter().zip(&layouts).map(|(m, l)| GpuParams::new(&m.sc, l)).collect();
        let member_of: Vec<u32> =
            members.iter().enumerate().flat_map(|(i, m)| std::iter::repeat_n(i as u32, m.range.len)).collect();
        let mode = if k == 1 { Members::One } else { Members::Many };
        let tree: Vec<wgpu::Buffer> =
            plan.levels.iter().map(|l| ctx.storage_init("tree blocks", bytes_of(l), n)).collect::<Result<_>>()?;
        // The clusters' trees: one per member and front lane (segment MAX_CLUSTERS m + lane),
        // stored after the members' trees in `partials`.
        let lanes: Vec<(u32, u32)> = members
            .iter()
            .flat_map(|m| std::iter::repeat_n((m.range.start as u32, m.range.len as u32), MAX_CLUSTERS))
            .collect();
        let front_plan = TreePlan::new(&lanes);
        let front_tree: Vec<wgpu::Buffer> = front_plan
            .shifted(plan.partials)
            .iter()
            .map(|l| ctx.storage_init("front tree blocks", bytes_of(l), n))
            .collect::<Result<_>>()?;
        let dims = Dims {
            c: Counts {
                n,
                // Per-defender buffers are indexed by agent: up to the last member's defense.
                def_end: members.iter().map(|m| m.range.start + m.range.n_defense).max().unwrap_or(0),
                table,
                coarse,
                partials: plan.partials + front_plan.partials,
                members: k,
                dim: Self::DIM,
                obstacles: obstacles.sizes(),
            },
            mode,
            params: bytes_of(&params),
            member_of: bytes_of(&member_of),
            defense_groups: {
                let nd = if mode == Members::One { n_def } else { n };
                let (x, y) = groups(nd, workgroup_size(), ctx.summary.max_compute_workgroups_per_dimension);
                [x, y]
            },
        };
        let buf = Buffers::new(&ctx, &dims, tree, front_tree)?;
        upload_obstacles(&ctx, &buf, &obstacles);
        // Defense passes: a single simulation's defense is 0..n_def; an
        // ensemble's lies in every member's range, so they run over all agents.
        let ext = Extents { n, nd: if mode == Members::One { n_def } else { n }, table, members: k };
        let plan_gpu = Builder { ctx: &ctx, buf: &buf, mode, ext, dim: Self::DIM }.plan()?;
        let mut sim = GpuSim {
            step_index: 0,
            ctx,
            buf,
            plan: plan_gpu,
            ext,
            n,
            n_def,
            table,
            finals: plan.finals as u64,
            front_finals: (plan.partials + front_plan.finals) as u64,
            host: agents,
            host_step: None,
            renderer: None,
            metrics: None,
            profiler: std::cell::RefCell::new(None),
            analyses: vec![ThreatAnalysis::default(); k],
            sums: vec![crate::metrics::MetricSums::default(); k],
            steps: vec![0; k * step_bytes(Self::DIM)],
            params,
            mode,
            members,
            external: false,
            lookahead: false,
            ahead: std::cell::RefCell::new(None),
            backup: Vec::new(),
        };
        sim.upload()?;
        Ok(sim)
    }

    /// The adapter's name.
    pub fn adapter_name(&self) -> &str {
        &self.ctx.summary.name
    }

    /// Bytes of the GPU buffers: the step's, and the metric reductions' once
    /// created (the renderer's frame target is not counted).
    pub fn buffer_bytes(&self) -> u64 {
        self.buf.all().map(|(_, b)| b.size()).sum::<u64>()
            + self.metrics.as_ref().map_or(0, |m| m.bytes())
            + self.backup.iter().map(wgpu::Buffer::size).sum::<u64>()
    }

    /// Replaces the state on the GPU (for `verify`: both backends from one state).
    pub fn set_state(&mut self, agents: &Agents<V>, leaders: Leaders<V>, step_index: u32) -> Result<()> {
        assert_eq!(agents.len(), self.n, "agent count is fixed per run");
        assert_eq!(self.members.len(), 1, "set_state is for single simulations");
        // Every agent array is replaced: a look-ahead is dropped, not undone.
        self.ahead.get_mut().take();
        self.host = agents.clone();
        self.members[0].leaders = leaders;
        self.step_index = step_index;
        self.upload()
    }

    /// Uploads the host copy of the agents.
    fn upload(&mut self) -> Result<()> {
        for &a in AGENT_ARRAYS {
            self.ctx.queue.write_buffer(self.buf.get(a.buf()), 0, self.host.bytes(a));
        }
        self.host_step = Some(self.step_index);
        self.ctx.check("uploading the agents")
    }

    /// `count` vectors of the space from `b`.
    pub(crate) fn read_vectors(&self, b: &wgpu::Buffer, count: usize) -> Result<Vec<V>> {
        self.settle()?;
        let raw = self.ctx.read(b, 0, (std::mem::size_of::<V>() * count) as u64)?;
        Ok(bytemuck::cast_slice(&raw).to_vec())
    }

    pub(crate) fn read_u32(&self, b: &wgpu::Buffer, count: usize) -> Result<Vec<u32>> {
        self.settle()?;
        Ok(bytemuck::cast_slice(&self.ctx.read(b, 0, 4 * count as u64)?).to_vec())
    }

    /// The agents after the last step (read back from the GPU once per step at
    /// most, every array in one wait).
    pub fn read_agents(&mut self) -> Result<&Agents<V>> {
        if self.host_step != Some(self.step_index) {
            self.settle()?;
            // Every array in one map: one wait.
            let parts: Vec<(&wgpu::Buffer, u64, u64)> = AGENT_ARRAYS
                .iter()
                .map(|&a| (self.buf.get(a.buf()), 0, (element_bytes(a.kind(), Self::DIM) * self.n) as u64))
                .collect();
            let raw = self.ctx.read_many(&parts)?;
            for (&a, raw) in AGENT_ARRAYS.iter().zip(&raw) {
                self.host.bytes_mut(a).copy_from_slice(raw);
            }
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
    pub(crate) fn rebuild_grid(&self) -> Result<()> {
        self.settle()?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let cond = Conditions::default();
        for stage in &self.plan.stages {
            if let PlanStage::Pass(p, ops) = stage {
                if p.name == "build_grid" {
                    self.exec(&mut enc, ops, &cond, &mut None)?;
                }
            }
        }
        self.ctx.queue.submit([enc.finish()]);
        Ok(())
    }

    /// Whether pass timing is on.
    pub(crate) fn profiler_on(&self) -> bool {
        self.profiler.borrow().is_some()
    }

    /// Buckets of all members' grid tables.
    pub(crate) fn table_len(&self) -> usize {
        self.table
    }

    /// The domains' sizes of the plan.
    pub(crate) fn extents(&self) -> Extents {
        self.ext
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
        self.dispatch_with(enc, b, None);
    }

    /// Dispatches `b`, over its workgroups or, with `indirect`, over the
    /// workgroup counts the GPU wrote there (none when the x count is 0).
    pub(crate) fn dispatch_with(&self, enc: &mut wgpu::CommandEncoder, b: &Bound, indirect: Option<&wgpu::Buffer>) {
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
        match indirect {
            Some(args) => cp.dispatch_workgroups_indirect(args, 0),
            None => cp.dispatch_workgroups(x, y, 1),
        }
    }

    pub(crate) fn submit(&self, enc: wgpu::CommandEncoder) -> wgpu::CommandEncoder {
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.device.create_command_encoder(&Default::default())
    }

    /// Advances one step.
    pub fn step(&mut self) -> Result<&[ThreatAnalysis<V>]> {
        self.step_traced(None)
    }

    /// Waits until the GPU has finished all submitted work.
    pub fn finish(&self) -> Result<()> {
        self.ctx.wait()?;
        self.ctx.check("running a step")
    }
}
