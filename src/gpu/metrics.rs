//! The metric sums on the GPU (`shaders/metrics.wgsl`): two fixed-size
//! readbacks per step (counters and four tree sums) instead of the agent state.
//! The angular gaps sort the defense azimuths by (member, class) with the
//! radix sort of [`crate::gpu::sort`].

use crate::error::Result;
use crate::gpu::bind::Bound;
use crate::gpu::bind::{bind_entry, reflected_module_in, Extent};
use crate::gpu::buffers::Buffers;
use crate::gpu::context::{GpuContext, Members};
use crate::gpu::reflect::Reflection;
use crate::gpu::shader::Dim;
use crate::gpu::sort::GpuRadixSort;
use crate::gpu::types::GpuMember;
use crate::gpu::types::{GpuBlock, TreePlan};
pub use crate::gpu::types::{GpuMetricCounters, GpuMetricView};
use crate::params::NUM_CLASSES;
use crate::space::Vector;

/// Bytes of one member's `MetricCounters` ([`GpuMetricCounters`]).
pub(crate) const COUNTER_BYTES: u64 = std::mem::size_of::<GpuMetricCounters>() as u64;

/// Sort segments per member: `metrics_keys` keys a defender by `4 m + class`
/// (a lane of a vec4 per class).
pub const SEGMENTS_PER_MEMBER: usize = 4;
const _: () = assert!(NUM_CLASSES <= SEGMENTS_PER_MEMBER);

/// Psi_angular's regions in 3-D: each member's classes' partitions of the
/// sphere as `metrics_regions` reads them, and their counts.
pub(crate) struct Regions {
    /// Per member and class slot ([`SEGMENTS_PER_MEMBER`] each): [first band,
    /// bands, first count, regions].
    pub(crate) class: Vec<[u32; 4]>,
    /// Regions of all members and classes.
    pub(crate) n: usize,
    /// The counts (atomics).
    pub(crate) count: wgpu::Buffer,
    /// `metrics_regions`, over the agents.
    pub(crate) pass: Bound,
    /// Bytes of the tables and counts.
    bytes: u64,
    /// The tables (bound by `pass`).
    _tables: [wgpu::Buffer; 3],
}

/// The partitions' tables of the members, as `metrics_regions` reads them.
struct RegionTables {
    /// Per member and class slot: [first band, bands, first count, regions].
    class: Vec<[u32; 4]>,
    /// Per band: [first region, sectors, first edge, `z_lo` bits].
    band: Vec<[u32; 4]>,
    /// The sectors' first edges.
    edge: Vec<[f32; 2]>,
    /// Regions in all.
    n: usize,
}

/// The bands of the Leopardi partition of the sphere into `m` regions, north
/// to south, as (first region, lower boundary `z_lo`, sectors' first edges):
/// [`Sphere::bands`] for `m >= 3`; for `m = 2` the two caps split at `z = 0`
/// (the north one holding the equator, by `Sphere::bin`'s band test); for
/// `m = 1` the whole sphere.
pub fn partition_bands(m: usize) -> Vec<(usize, f32, Vec<glam::Vec2>)> {
    match m {
        0 | 1 => vec![(0, -1.0, vec![glam::Vec2::X])],
        2 => vec![(0, 0.0, vec![glam::Vec2::X]), (1, -1.0, vec![glam::Vec2::X])],
        _ => crate::cpu::reduce_threats::sphere::Sphere::new(m).bands().map(|(f, z, e)| (f, z, e.to_vec())).collect(),
    }
}

/// The partitions' tables of `members`.
fn region_tables<V: Vector>(members: &[GpuMember<V>]) -> RegionTables {
    let (mut class, mut band, mut edge, mut n) = (Vec::new(), Vec::new(), Vec::new(), 0usize);
    for m in members {
        for c in 0..SEGMENTS_PER_MEMBER {
            let n_k = if c < NUM_CLASSES { m.sc.defense.counts[c] as usize } else { 0 };
            let regions = crate::metrics::angular_regions(n_k);
            let bands = partition_bands(regions);
            class.push([band.len() as u32, bands.len() as u32, n as u32, regions as u32]);
            for (first, z_lo, edges) in bands {
                band.push([first as u32, edges.len() as u32, edge.len() as u32, z_lo.to_bits()]);
                edge.extend(edges.iter().map(|e| [e.x, e.y]));
            }
            n += regions;
        }
    }
    RegionTables { class, band, edge, n }
}

/// Buffers and passes of the metric reductions.
pub struct GpuMetrics {
    pub(crate) views: wgpu::Buffer,
    pub(crate) partials: wgpu::Buffer,
    pub(crate) counters: wgpu::Buffer,
    /// The values read back: trees 0-2 and 3 (K vec4 each), then K counter sets.
    pub(crate) out: wgpu::Buffer,
    pub(crate) base: Vec<GpuMetricView>,
    pub(crate) agents: Bound,
    pub(crate) levels_n: Vec<Bound>,
    /// `metrics_centre`: each member's DRUR centre from tree 2, on the GPU.
    pub(crate) centre: Bound,
    pub(crate) keys: Bound,
    pub(crate) sort: GpuRadixSort,
    pub(crate) gaps: Bound,
    pub(crate) levels_d: Vec<Bound>,
    /// Index of member 0's final sum of tree 0 and of tree 3.
    pub(crate) final_n: u64,
    pub(crate) final_d: u64,
    pub(crate) stride: u64,
    pub(crate) n_def_all: usize,
    pub(crate) extra_bytes: u64,
    /// Psi_angular's regions (3-D only).
    pub(crate) regions: Option<Regions>,
}

impl GpuMetrics {
    /// Bytes of the metric buffers.
    pub fn bytes(&self) -> u64 {
        self.partials.size()
            + self.counters.size()
            + self.out.size()
            + self.views.size()
            + self.sort.bytes()
            + self.extra_bytes
            + self.regions.as_ref().map_or(0, |r| r.bytes)
    }
}

/// Where each member's agents and defense agents lie in the trees and the sort.
struct Layout {
    /// Trees 0-2 over each member's agents.
    plan_n: TreePlan,
    /// Tree 3 over each member's sorted defense keys.
    plan_d: TreePlan,
    /// Distance between the four trees in the partials buffer.
    stride: usize,
    /// Each member's first sort slot.
    def_start: Vec<u32>,
    /// Defense agents of all members.
    n_def_all: usize,
}

impl Layout {
    fn of<V: Vector>(members: &[GpuMember<V>]) -> Self {
        let ranges: Vec<_> = members.iter().map(|m| m.range).collect();
        let mut def_start = Vec::with_capacity(ranges.len());
        let mut acc = 0u32;
        for r in &ranges {
            def_start.push(acc);
            acc += r.n_defense as u32;
        }
        let plan_n = TreePlan::new(&ranges.iter().map(|r| (r.start as u32, r.len as u32)).collect::<Vec<_>>());
        let plan_d =
            TreePlan::new(&ranges.iter().zip(&def_start).map(|(r, &d)| (d, r.n_defense as u32)).collect::<Vec<_>>());
        let stride = plan_n.partials.max(plan_d.partials);
        Layout { plan_n, plan_d, stride, def_start, n_def_all: acc as usize }
    }
}

/// Each member's view before the DRUR centre is known.
fn member_views<V: Vector>(members: &[GpuMember<V>], lay: &Layout) -> Vec<GpuMetricView> {
    members
        .iter()
        .zip(&lay.def_start)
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
                centre: [0.0; 3],
                has_centre: 0,
                half_angle: sc.metrics.drur_half_angle_deg.to_radians(),
                cos_half: sc.metrics.drur_half_angle_deg.to_radians().cos(),
                class_start,
                class_count,
                w_skin: sc.skin.w_skin,
                core_radius: sc.metrics.core_radius,
                tree_stride: lay.stride as u32,
                def_start: d,
                n_def_all: lay.n_def_all as u32,
                n_threat: m.range.n_threat() as u32,
                tree_final: lay.plan_n.finals as u32,
                _pad: Default::default(),
            }
        })
        .collect()
}

/// What the metric passes bind of the simulation.
struct Sim<'a> {
    ctx: &'a GpuContext,
    buf: &'a Buffers,
    /// Agents of all members.
    n: usize,
}

/// The metric buffers every pass shares.
struct Shared<'a> {
    sim: &'a Sim<'a>,
    m: (&'a wgpu::ShaderModule, &'a Reflection),
    partials: &'a wgpu::Buffer,
    counters: &'a wgpu::Buffer,
    views: &'a wgpu::Buffer,
}

impl Shared<'_> {
    /// Entry point `entry` of `shaders/metrics.wgsl` over `extent`, its
    /// variables bound by name: `sort_keys` and `blocks` to the given
    /// buffers, the metric buffers, then the simulation's (`pos`, `P`, ...).
    fn bind(&self, entry: &str, sort_keys: &wgpu::Buffer, blocks: &wgpu::Buffer, extent: Extent) -> Result<Bound> {
        self.bind_with(entry, sort_keys, blocks, extent, &[])
    }

    /// [`Shared::bind`] with further buffers by name (`with`, looked up first).
    fn bind_with(
        &self,
        entry: &str,
        sort_keys: &wgpu::Buffer,
        blocks: &wgpu::Buffer,
        extent: Extent,
        with: &[(&str, &wgpu::Buffer)],
    ) -> Result<Bound> {
        let lookup = |var: &str| match var {
            "mpartials" => Some(self.partials),
            "mcounters" => Some(self.counters),
            "views" => Some(self.views),
            "sort_keys" => Some(sort_keys),
            "blocks" => Some(blocks),
            v => with.iter().find(|w| w.0 == v).map(|w| w.1).or_else(|| self.sim.buf.by_wgsl(v)),
        };
        bind_entry(self.sim.ctx, self.m, entry, "the metrics or the simulation", lookup, extent)
    }

    /// Level passes of a tree whose levels after the first are `levels`.
    fn levels(&self, levels: &[Vec<GpuBlock>], keys: &wgpu::Buffer) -> Result<(Vec<Bound>, u64)> {
        let mut out = Vec::new();
        let mut bytes = 0;
        for l in levels {
            let blocks = self.sim.ctx.storage_init("metric tree blocks", bytemuck::cast_slice(l), self.sim.n)?;
            bytes += blocks.size();
            out.push(self.bind("metrics_level", keys, &blocks, Extent::Workgroups(l.len()))?);
        }
        Ok((out, bytes))
    }
}

/// The passes over agents: `metrics_agents` (level 0 of trees 0-2) and
/// `metrics_keys` (into `keys`); and the bytes of their block buffer.
fn agent_passes(sh: &Shared, lay: &Layout, keys: &wgpu::Buffer) -> Result<(Bound, Bound, u64)> {
    let n = sh.sim.n;
    let level0 = &lay.plan_n.levels[0];
    let blocks_n = sh.sim.ctx.storage_init("metric tree blocks", bytemuck::cast_slice(level0), n)?;
    let agents = sh.bind("metrics_agents", keys, &blocks_n, Extent::Workgroups(level0.len()))?;
    let keys = sh.bind("metrics_keys", keys, &blocks_n, Extent::Invocations(n))?;
    Ok((agents, keys, blocks_n.size()))
}

/// Tree 3: `metrics_gaps` over the sorted keys and its level passes; and the
/// bytes of their block buffers.
fn gap_passes(sh: &Shared, lay: &Layout, sorted: &wgpu::Buffer) -> Result<(Bound, Vec<Bound>, u64)> {
    let shifted_d = lay.plan_d.shifted(3 * lay.stride);
    let blocks_d = sh.sim.ctx.storage_init("metric tree blocks", bytemuck::cast_slice(&shifted_d[0]), sh.sim.n)?;
    let gaps = sh.bind("metrics_gaps", sorted, &blocks_d, Extent::Workgroups(shifted_d[0].len()))?;
    let (levels, bytes) = sh.levels(&shifted_d[1..], sorted)?;
    Ok((gaps, levels, bytes + blocks_d.size()))
}

impl GpuMetrics {
    /// The metric passes of the simulation of `members` whose buffers are
    /// `buf` (`n` agents, the members' constants bound as `mode`).
    pub(crate) fn new<V: Vector>(
        ctx: &GpuContext,
        buf: &Buffers,
        members: &[GpuMember<V>],
        mode: Members,
        n: usize,
        dim: Dim,
    ) -> Result<Self> {
        let sim = &Sim { ctx, buf, n };
        let k = members.len();
        let lay = Layout::of(members);
        let stride = lay.stride;
        let partials = ctx.storage("metric partials", (16 * 4 * stride) as u64, n, 16)?;
        let counters = ctx.storage("metric counters", COUNTER_BYTES * k as u64, n, 1)?;
        let RegionTables { class, band, edge, n: n_regions } = region_tables(members);
        let n_regions = if dim == Dim::Three { n_regions } else { 0 };
        let out =
            ctx.storage("metric results", 4 * 16 * k as u64 + COUNTER_BYTES * k as u64 + 4 * n_regions as u64, n, 1)?;
        let base = member_views(members, &lay);
        let views = ctx.storage_init("metric views", bytemuck::cast_slice(&base), n)?;
        let (m, refl) =
            reflected_module_in(ctx, dim, "metrics", include_str!("../../shaders/metrics.wgsl"), false, mode)?;
        let sort = GpuRadixSort::new(ctx, lay.n_def_all, SEGMENTS_PER_MEMBER * k)?;
        let sh = Shared { sim, m: (&m, &refl), partials: &partials, counters: &counters, views: &views };
        let (agents, keys, mut extra_bytes) = agent_passes(&sh, &lay, sort.keys())?;
        let (gaps, levels_d, bytes) = gap_passes(&sh, &lay, sort.sorted())?;
        extra_bytes += bytes;
        let mut levels_n = Vec::new();
        for t in 0..3 {
            let (l, bytes) = sh.levels(&lay.plan_n.shifted(t * stride)[1..], sort.keys())?;
            levels_n.extend(l);
            extra_bytes += bytes;
        }
        let centre = sh.bind("metrics_centre", sort.keys(), sort.keys(), Extent::Invocations(k))?;
        let regions = if dim == Dim::Three {
            let tables = [
                ("region_class", ctx.storage_init("metric region classes", bytemuck::cast_slice(&class), n)?),
                ("region_band", ctx.storage_init("metric region bands", bytemuck::cast_slice(&band), n)?),
                ("region_edge", ctx.storage_init("metric region edges", bytemuck::cast_slice(&edge), n)?),
            ];
            let count = ctx.storage("metric region counts", 4 * n_regions as u64, n, 1)?;
            let with: Vec<(&str, &wgpu::Buffer)> =
                tables.iter().map(|(v, b)| (*v, b)).chain([("region_count", &count)]).collect();
            let pass = sh.bind_with("metrics_regions", sort.keys(), sort.keys(), Extent::Invocations(n), &with)?;
            let bytes = tables.iter().map(|t| t.1.size()).sum::<u64>() + count.size();
            Some(Regions { class, n: n_regions, count, pass, bytes, _tables: tables.map(|t| t.1) })
        } else {
            None
        };
        ctx.check("creating the metric passes")?;
        Ok(GpuMetrics {
            views,
            partials,
            counters,
            out,
            base,
            agents,
            levels_n,
            centre,
            keys,
            sort,
            gaps,
            levels_d,
            final_n: lay.plan_n.finals as u64,
            final_d: (3 * stride + lay.plan_d.finals) as u64,
            stride: stride as u64,
            n_def_all: lay.n_def_all,
            extra_bytes,
            regions,
        })
    }
}
