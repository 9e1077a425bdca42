//! The GPU step's storage buffers: one per row of the buffer table
//! ([`crate::buffers::step_buffers!`]), each made by its size rule ([`Size`]:
//! the state and member rows' from their element type and extent, the `gpu`
//! rows' own) and looked up by its typed id ([`Buf`]) or by the WGSL variable
//! that binds it ([`Buffers::by_wgsl`]). Outside the table: the summation
//! trees' block lists (one buffer per level) and the external force (made
//! when one is set).

use crate::buffers::{step_buffers, AgentArray, Buf};

/// The buffer table's vector token: the GPU backend builds the planar step.
type V = glam::Vec2;
use crate::cpu::build_grid::GridEntry;
use crate::cpu::reduce_threats::cluster::{CLUSTER_BINS, MAX_CLUSTERS};
use crate::cpu::reduce_threats::REDUCE_WG;
use crate::cpu::select_barrier::RADIX_BINS;
use crate::error::Result;
use crate::gpu::context::{GpuContext, Members};
use crate::gpu::types::{GpuCounters, GpuParams, GpuSelect, GpuStep};
use crate::step::slot::Slot;

/// The counts the buffers' sizes follow (all members together).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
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
}

/// What the buffers are made from.
pub(crate) struct Dims<'a> {
    /// The counts.
    pub c: Counts,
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Size {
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

impl Size {
    /// The size rule of a state or member row: its element bytes over its extent.
    const fn of(extent: crate::buffers::Extent, bytes: usize) -> Size {
        match extent {
            crate::buffers::Extent::Agents => Size::Agents(bytes),
            crate::buffers::Extent::Defense => Size::Defense(bytes),
        }
    }

    /// (Bytes, bytes per agent) of a buffer of this size for `c` (the bytes
    /// before the allocation's rounding; per agent: what the refusal of a too
    /// large buffer divides by).
    pub fn bytes(self, c: &Counts) -> (u64, u64) {
        let member = |b: usize| ((b * c.members) as u64, 1);
        let (bytes, per) = match self {
            Size::Agents(b) => (b * c.n, b),
            Size::Defense(b) => (b * c.def_end, b),
            Size::Cells(b) => (b * c.table, 16),
            Size::CellsPlus1 => (4 * (c.table + 1), 16),
            Size::ScanBlocks => (4 * c.table.div_ceil(REDUCE_WG), 1),
            Size::Coarse => (4 * c.coarse, 4),
            Size::CellsAndCoarse => (4 * (c.table + c.coarse), 16),
            Size::Partials => (std::mem::size_of::<V>() * c.partials, 1),
            Size::Members(b) => return member(b),
            Size::Params => return member(std::mem::size_of::<GpuParams>()),
            Size::Step => return member(std::mem::size_of::<GpuStep>()),
            Size::MemberOf => (4 * c.n, 1),
            Size::Indirect => (16, 1),
            Size::DefenseGroups => (8, 1),
        };
        (bytes as u64, per as u64)
    }
}

impl Dims<'_> {
    /// Creates buffer `b` of size `size`.
    fn make(&self, ctx: &GpuContext, b: Buf, size: Size) -> Result<wgpu::Buffer> {
        let (name, n) = (b.name(), self.c.n);
        let (bytes, per) = size.bytes(&self.c);
        match size {
            Size::Params => match self.mode {
                Members::One => Ok(ctx.uniform(name, self.params)),
                Members::Many => ctx.storage_init(name, self.params, n),
            },
            Size::Step => match self.mode {
                Members::One => Ok(ctx.uniform(name, bytemuck::bytes_of(&GpuStep::default()))),
                Members::Many => ctx.storage(name, bytes, n, 0),
            },
            Size::MemberOf => ctx.storage_init(name, self.member_of, n),
            Size::Indirect => ctx.indirect_args(name),
            Size::DefenseGroups => ctx.storage_init(name, bytemuck::cast_slice(&self.defense_groups), n),
            _ => ctx.storage(name, bytes, n, per),
        }
    }
}

/// The GPU buffers from the buffer table: the struct, its construction, the
/// size rule and the lookups.
macro_rules! gpu_buffers {
    (
        state { $( $(#[$d1:meta])* $v1:ident $n1:ident $([$($a1:literal),+])? : $t1:ty = $i1:expr $(, $f1:ident)* ; )* }
        member { $( $(#[$d2:meta])* $v2:ident $n2:ident $([$($a2:literal),+])? : $t2:ty [$e2:ident] = $i2:expr $(, $f2:ident)* ; )* }
        gpu { $( $(#[$d3:meta])* $v3:ident $n3:ident $([$($a3:literal),+])? : $s3:expr ; )* }
    ) => {
        /// The size rule of buffer `b`.
        pub fn size(b: Buf) -> Size {
            match b {
                $(Buf::$v1 => Size::Agents(std::mem::size_of::<$t1>()),)*
                $(Buf::$v2 => Size::of(crate::buffers::Extent::$e2, std::mem::size_of::<$t2>()),)*
                $(Buf::$v3 => $s3,)*
            }
        }

        /// The step's buffers (structure of arrays), sized once per run.
        pub(crate) struct Buffers {
            $($(#[$d1])* pub(crate) $n1: wgpu::Buffer,)*
            $($(#[$d2])* pub(crate) $n2: wgpu::Buffer,)*
            $($(#[$d3])* pub(crate) $n3: wgpu::Buffer,)*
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
                    $($n1: d.make(ctx, Buf::$v1, size(Buf::$v1))?,)*
                    $($n2: d.make(ctx, Buf::$v2, size(Buf::$v2))?,)*
                    $($n3: d.make(ctx, Buf::$v3, size(Buf::$v3))?,)*
                    tree,
                    front_tree,
                    external_force: None,
                })
            }

            /// The buffer `b`.
            pub(crate) fn get(&self, b: Buf) -> &wgpu::Buffer {
                match b {
                    $(Buf::$v1 => &self.$n1,)*
                    $(Buf::$v2 => &self.$n2,)*
                    $(Buf::$v3 => &self.$n3,)*
                }
            }
        }
    };
}

step_buffers!(gpu_buffers);

impl Buffers {
    /// The buffer a WGSL variable binds (its name or an alias in the table;
    /// `external_force` once set). `blocks` is bound by the passes themselves.
    pub(crate) fn by_wgsl(&self, var: &str) -> Option<&wgpu::Buffer> {
        match var {
            "external_force" => self.external_force.as_ref(),
            v => Buf::from_wgsl(v).map(|b| self.get(b)),
        }
    }

    /// Every buffer, with its name.
    pub(crate) fn all(&self) -> impl Iterator<Item = (&'static str, &wgpu::Buffer)> {
        Buf::ALL
            .iter()
            .map(|&b| (b.name(), self.get(b)))
            .chain(self.tree.iter().chain(&self.front_tree).map(|b| ("blocks", b)))
            .chain(self.external_force.iter().map(|b| ("external_force", b)))
    }
}

/// The device bytes of the table's buffers for `c`, as allocated (a storage
/// buffer at least 16 bytes, a multiple of 16; the memory estimate sums this).
pub fn table_bytes(c: &Counts) -> u64 {
    Buf::ALL.iter().map(|&b| size(b).bytes(c).0.max(16).next_multiple_of(16)).sum()
}
