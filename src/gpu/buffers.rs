//! The GPU step's storage buffers, declared once: each with its name (the
//! name the WGSL gives it, bar the aliases of [`buffer_name`]) and its size
//! rule. The runner binds them by name; the per-agent state arrays among them
//! are those of [`crate::state::AGENT_ARRAYS`].

use crate::cpu::reduce_threats::cluster::{CLUSTER_BINS, MAX_CLUSTERS};
use crate::cpu::reduce_threats::REDUCE_WG;
use crate::cpu::select_barrier::RADIX_BINS;
use crate::error::Result;
use crate::gpu::context::{GpuContext, Members};
use crate::gpu::types::{GpuCounters, GpuSelect, GpuStep};

/// The sizes the buffers are made from.
pub(crate) struct Dims<'a> {
    /// Agents of all members.
    pub n: usize,
    /// End of the last member's defense (per-defender buffers are indexed by agent).
    pub def_end: usize,
    /// Buckets of all members' grid tables.
    pub table: usize,
    /// Buckets of all members' coarse tables.
    pub coarse: usize,
    /// Partial sums of the summation trees.
    pub partials: usize,
    /// Members.
    pub members: usize,
    /// How the members' constants are bound.
    pub mode: Members,
    /// The members' `GpuParams`, as bytes.
    pub params: &'a [u8],
    /// The member of every agent, as bytes.
    pub member_of: &'a [u8],
    /// Workgroups (x, y) of a defense pass: the indirect dispatches' full size.
    pub defense_groups: [u32; 2],
}

/// How big a buffer is.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Size {
    /// Bytes per agent.
    Agents(usize),
    /// Bytes per agent up to the last member's defense.
    Defense(usize),
    /// Bytes per grid bucket.
    Cells(usize),
    /// One `u32` per bucket, and one more (the end of the last).
    CellsPlus1,
    /// One `u32` per workgroup of the bucket scan.
    ScanBlocks,
    /// One `u32` per coarse bucket.
    Coarse,
    /// One `u32` per grid bucket, then one per coarse bucket.
    CellsAndCoarse,
    /// One `vec2<f32>` per partial sum of the trees.
    Partials,
    /// Bytes per member.
    Members(usize),
    /// The members' constants (`P`: a uniform for one member).
    Params,
    /// The members' step values (`S`: a uniform for one member).
    Step,
    /// The member of every agent.
    MemberOf,
    /// Indirect dispatch arguments (x, y, z workgroups), written by the GPU.
    Indirect,
    /// The workgroups (x, y) of a full defense pass.
    DefenseGroups,
}

impl Dims<'_> {
    /// Creates buffer `name` of size `size`.
    fn make(&self, ctx: &GpuContext, name: &str, size: Size) -> Result<wgpu::Buffer> {
        let n = self.n;
        let st = |bytes: usize, per: usize| ctx.storage(name, bytes as u64, n, per as u64);
        match size {
            Size::Agents(b) => st(b * n, b),
            Size::Defense(b) => st(b * self.def_end, b),
            Size::Cells(b) => st(b * self.table, 16),
            Size::CellsPlus1 => st(4 * (self.table + 1), 16),
            Size::ScanBlocks => st(4 * self.table.div_ceil(REDUCE_WG), 1),
            Size::Coarse => st(4 * self.coarse, 4),
            Size::CellsAndCoarse => st(4 * (self.table + self.coarse), 16),
            Size::Partials => st(8 * self.partials, 1),
            Size::Members(b) => st(b * self.members, 1),
            Size::Params => match self.mode {
                Members::One => Ok(ctx.uniform(name, self.params)),
                Members::Many => ctx.storage_init(name, self.params, n),
            },
            Size::Step => match self.mode {
                Members::One => Ok(ctx.uniform(name, bytemuck::bytes_of(&GpuStep::default()))),
                Members::Many => st(std::mem::size_of::<GpuStep>() * self.members, 0),
            },
            Size::MemberOf => ctx.storage_init(name, self.member_of, n),
            Size::Indirect => ctx.indirect_args(name),
            Size::DefenseGroups => ctx.storage_init(name, bytemuck::cast_slice(&self.defense_groups), n),
        }
    }
}

/// Declares the step's buffers: the struct, its construction and lookup by name.
macro_rules! step_buffers {
    ($($(#[$doc:meta])* $name:ident: $size:expr,)*) => {
        /// The step's buffers (structure of arrays), sized once per run.
        pub(crate) struct Buffers {
            $($(#[$doc])* pub(crate) $name: wgpu::Buffer,)*
            /// The summation trees' block lists, one buffer per level (binding `blocks`).
            pub(crate) tree: Vec<wgpu::Buffer>,
            /// The clusters' trees (one per member and front lane), one buffer per level.
            pub(crate) front_tree: Vec<wgpu::Buffer>,
            /// The external force (`external_force`), once one is set.
            pub(crate) external_force: Option<wgpu::Buffer>,
        }

        impl Buffers {
            /// Creates every buffer (the trees' block lists are given).
            pub(crate) fn new(
                ctx: &GpuContext,
                d: &Dims<'_>,
                tree: Vec<wgpu::Buffer>,
                front_tree: Vec<wgpu::Buffer>,
            ) -> Result<Self> {
                Ok(Buffers {
                    $($name: d.make(ctx, stringify!($name), $size)?,)*
                    tree,
                    front_tree,
                    external_force: None,
                })
            }

            /// The buffer called `name` (a WGSL variable's name after [`buffer_name`]).
            pub(crate) fn get(&self, name: &str) -> Option<&wgpu::Buffer> {
                match name {
                    $(stringify!($name) => Some(&self.$name),)*
                    "external_force" => self.external_force.as_ref(),
                    _ => None,
                }
            }

            /// Every buffer, with its name.
            pub(crate) fn all(&self) -> impl Iterator<Item = (&'static str, &wgpu::Buffer)> {
                [$((stringify!($name), &self.$name),)*]
                    .into_iter()
                    .chain(self.tree.iter().chain(&self.front_tree).map(|b| ("blocks", b)))
                    .chain(self.external_force.iter().map(|b| ("external_force", b)))
            }
        }
    };
}

step_buffers! {
    /// `P`: the members' constants.
    params: Size::Params,
    /// `S`: the members' step values, written by the host stages.
    step: Size::Step,
    /// The member of every agent (ensembles).
    member_of: Size::MemberOf,
    /// Positions.
    pos: Size::Agents(8),
    /// Velocities.
    vel: Size::Agents(8),
    /// Classes.
    class: Size::Agents(4),
    /// Alert bits.
    alert: Size::Agents(4),
    /// Barrier-unit bits.
    barrier: Size::Agents(4),
    /// The ids at the start of the run.
    orig_id: Size::Agents(4),
    /// Detection flags of the step.
    sensed: Size::Agents(4),
    /// Total force of the step.
    force: Size::Agents(8),
    /// The bucket of every agent.
    agent_bucket: Size::Agents(4),
    /// Agents per bucket.
    bucket_count: Size::Cells(4),
    /// First entry of every bucket.
    bucket_start: Size::CellsPlus1,
    /// The bucket scan's per-workgroup totals.
    block_sums: Size::ScanBlocks,
    /// The scatter's cursors.
    cursor: Size::Cells(4),
    /// Agent ids in bucket order.
    sorted_ids: Size::Agents(4),
    /// The coarse occupancy table of detection and contact.
    coarse: Size::Coarse,
    /// Sensed defenders per grid bucket, then per coarse bucket (propagate's early exits).
    flagged: Size::CellsAndCoarse,
    /// Gather target of the renumbering.
    scratch: Size::Agents(8),
    /// The grid's entries in bucket order.
    entries: Size::Agents(24),
    /// The barrier selection's keys.
    keys: Size::Defense(4),
    /// The barrier selection's front lane of every defense agent.
    sector: Size::Defense(4),
    /// The clustered analysis: each agent's azimuth bin, then cluster.
    front_of: Size::Agents(4),
    /// Each barrier unit's target.
    target: Size::Defense(4),
    /// Each barrier unit's push.
    push: Size::Defense(8),
    /// The summation trees' partial sums.
    partials: Size::Partials,
    /// The threat reduction's counters.
    counters: Size::Members(std::mem::size_of::<GpuCounters>()),
    /// The radix select's histograms (per member and front lane).
    hist: Size::Members(4 * RADIX_BINS * MAX_CLUSTERS),
    /// The radix select's state (per member and front lane).
    select_state: Size::Members(std::mem::size_of::<GpuSelect>() * MAX_CLUSTERS),
    /// The front lanes' candidates (per member and lane).
    lane_count: Size::Members(4 * MAX_CLUSTERS),
    /// The centre of the perceived threats.
    centroid: Size::Members(8),
    /// The clustered analysis: the histogram of azimuth bins, then each bin's cluster.
    azimuths: Size::Members(4 * 2 * CLUSTER_BINS),
    /// The clustered analysis: each cluster's centre (per member and lane).
    front_centre: Size::Members(8 * MAX_CLUSTERS),
    /// The next selection round's histogram dispatch (0 workgroups once every member is done).
    select_args: Size::Indirect,
    /// A full histogram dispatch's workgroups, which `select_args` is set to while needed.
    select_grid: Size::DefenseGroups,
    /// What the host stage reads: the slots of [`crate::step::Slot`].
    readback: Size::Members(READBACK_PER_MEMBER),
}

/// Bytes of the host stage's readback per member: sum of positions (8), spread
/// sums (8), the clusters' sums of positions and spreads (8 per lane each),
/// counters (64), the lanes' selection states (32 per lane).
pub const READBACK_PER_MEMBER: usize =
    8 + 8 + 2 * 8 * MAX_CLUSTERS + std::mem::size_of::<GpuCounters>() + std::mem::size_of::<GpuSelect>() * MAX_CLUSTERS;

/// The buffer a WGSL variable names: the same, except where WGSL cannot use
/// the name (`class` is reserved; `barrier` and `target` are also entry points
/// or builtins of their modules) and for the members' constants.
pub(crate) fn buffer_name(var: &str) -> &str {
    match var {
        "agent_class" => "class",
        "barrier_bits" => "barrier",
        "target_id" => "target",
        "P" | "member_params" => "params",
        "S" | "member_steps" => "step",
        v => v,
    }
}
