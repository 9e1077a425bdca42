//! The GPU step's storage buffers: one per row of the buffer table
//! ([`crate::buffers::step_buffers!`]), each made by its size rule ([`Size`]:
//! the state and member rows' from their element type and extent, the `gpu`
//! rows' own) and looked up by its typed id ([`Buf`]) or by the WGSL variable
//! that binds it ([`Buffers::by_wgsl`]). Outside the table: the summation
//! trees' block lists (one buffer per level) and the external force (made
//! when one is set).
//!
//! The size rules follow the dimension the buffers are laid out in
//! ([`Counts::dim`]): a vector storage buffer (`array<vecN>`) holds 8 bytes
//! per vector in 2-D (`vec2<f32>`) and 16 in 3-D (`vec3<f32>`'s array stride,
//! the layout of `glam::Vec3A`), a grid entry 24 or 32 bytes
//! ([`element_bytes`], [`Dim`]). A GPU simulation lays them out in its
//! space's dimension (`Dim::of::<V>()`).

use crate::buffers::{step_buffers, AgentArray, Buf, ElemKind, Element, Extent};

/// The buffer table's vector token, where the rows' kinds are read (a vector
/// row is [`ElemKind::Vector`] in every dimension; the sizes follow [`Dim`]).
type V = glam::Vec2;
use crate::cpu::build_grid::GridEntry;
use crate::cpu::reduce_threats::cluster::{CLUSTER_BINS, MAX_CLUSTERS};
use crate::cpu::reduce_threats::REDUCE_WG;
use crate::cpu::select_barrier::RADIX_BINS;
use crate::error::Result;
use crate::gpu::context::{GpuContext, Members};
use crate::gpu::types::{step_bytes, GpuCounters, GpuParams, GpuSelect};
pub use crate::kernel::dim::Dim;
use crate::obstacle::{GpuObstacle, ObstacleSizes};
use crate::step::slot::Slot;

/// Bytes of one element of kind `kind` in a storage buffer laid out in `dim`
/// (a `u32`: 4; a vector: [`Dim::vector_bytes`], 8 in 2-D, 16 in 3-D). In 2-D
/// this is [`ElemKind::bytes`], the Rust state's element size.
pub const fn element_bytes(kind: ElemKind, dim: Dim) -> usize {
    match kind {
        ElemKind::U32 => std::mem::size_of::<u32>(),
        ElemKind::Vector => dim.vector_bytes(),
    }
}

// The 2-D layout is the Rust state's and the CPU grid's.
const _: () = assert!(element_bytes(ElemKind::Vector, Dim::Two) == ElemKind::Vector.bytes::<glam::Vec2>());
const _: () = assert!(element_bytes(ElemKind::Vector, Dim::Three) == ElemKind::Vector.bytes::<glam::Vec3A>());
// The grid entries: the header's struct is the CPU grid's, in both dimensions.
const _: () = assert!(Dim::Two.grid_entry_bytes() == std::mem::size_of::<crate::space::GridEntry>());
const _: () = assert!(Dim::Three.grid_entry_bytes() == std::mem::size_of::<crate::space::GridEntry3>());
const _: () = assert!(matches!(Dim::of::<glam::Vec3A>(), Dim::Three) && matches!(Dim::of::<glam::Vec2>(), Dim::Two));
const _: () = assert!(Dim::Two.grid_entry_bytes() == std::mem::size_of::<GridEntry>());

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
    /// The dimension the buffers are laid out in (vectors and grid entries).
    pub dim: Dim,
    /// The lengths of the members' obstacle arrays together (issue 22).
    pub obstacles: ObstacleSizes,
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
    /// One vector per agent (or per agent up to the last member's defense).
    Vectors(Extent),
    /// One grid entry per agent.
    GridEntries,
    /// Per agent, the bytes of the widest agent array (the renumbering's gather target).
    WidestAgent,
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
    /// One vector per partial sum of the trees.
    Partials,
    /// Bytes per member.
    Members(usize),
    /// Vectors per member.
    MemberVectors(usize),
    /// The members' constants (`P`: a uniform for one member).
    Params,
    /// The members' step values (`S`: a uniform for one member).
    Step,
    /// The host stage's readback ([`Slot`]s, per member, in the dimension).
    Readback,
    /// The member of every agent.
    MemberOf,
    /// Indirect dispatch arguments (x, y, z workgroups), written by the GPU.
    Indirect,
    /// The workgroups (x, y) of a full defense pass.
    DefenseGroups,
    /// The obstacles (at least one element: a binding holds one).
    Obstacles,
    /// The polygons' vertices (`vec4<f32>`, at least one).
    ObstacleVerts,
    /// The obstacle index's cell starts (`u32`).
    ObstacleCells,
    /// The obstacle index's entries (`u32`, at least one).
    ObstacleIds,
}

impl Size {
    /// The size rule of a state or member row: its elements over its extent.
    const fn of(extent: Extent, kind: ElemKind) -> Size {
        match (kind, extent) {
            (ElemKind::Vector, _) => Size::Vectors(extent),
            (ElemKind::U32, Extent::Agents) => Size::Agents(kind.bytes::<V>()),
            (ElemKind::U32, Extent::Defense) => Size::Defense(kind.bytes::<V>()),
        }
    }

    /// (Bytes, bytes per agent) of a buffer of this size for `c` (the bytes
    /// before the allocation's rounding; per agent: what the refusal of a too
    /// large buffer divides by).
    pub fn bytes(self, c: &Counts) -> (u64, u64) {
        let member = |b: usize| ((b * c.members) as u64, 1);
        let vector = c.dim.vector_bytes();
        let (bytes, per) = match self {
            Size::Agents(b) => (b * c.n, b),
            Size::Defense(b) => (b * c.def_end, b),
            Size::Vectors(Extent::Agents) => (vector * c.n, vector),
            Size::Vectors(Extent::Defense) => (vector * c.def_end, vector),
            Size::GridEntries => (c.dim.grid_entry_bytes() * c.n, c.dim.grid_entry_bytes()),
            Size::WidestAgent => {
                let w = widest_agent_bytes(c.dim);
                (w * c.n, w)
            }
            Size::Cells(b) => (b * c.table, 16),
            Size::CellsPlus1 => (4 * (c.table + 1), 16),
            Size::ScanBlocks => (4 * c.table.div_ceil(REDUCE_WG), 1),
            Size::Coarse => (4 * c.coarse, 4),
            Size::CellsAndCoarse => (4 * (c.table + c.coarse), 16),
            Size::Partials => (vector * c.partials, 1),
            Size::Members(b) => return member(b),
            Size::MemberVectors(k) => return member(k * vector),
            Size::Params => return member(std::mem::size_of::<GpuParams>()),
            Size::Step => return member(step_bytes(c.dim)),
            Size::Readback => return member(Slot::per_member_in(c.dim)),
            Size::MemberOf => (4 * c.n, 1),
            Size::Indirect => (16, 1),
            Size::DefenseGroups => (8, 1),
            Size::Obstacles => (std::mem::size_of::<GpuObstacle>() * c.obstacles.obstacles.max(1), 1),
            Size::ObstacleVerts => (16 * c.obstacles.verts.max(1), 1),
            Size::ObstacleCells => (4 * c.obstacles.cells.max(1), 1),
            Size::ObstacleIds => (4 * c.obstacles.ids.max(1), 1),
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
                Members::One => Ok(ctx.uniform(name, &vec![0u8; step_bytes(self.c.dim)])),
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
                $(Buf::$v1 => Size::of(Extent::Agents, <$t1 as Element>::KIND),)*
                $(Buf::$v2 => Size::of(Extent::$e2, <$t2 as Element>::KIND),)*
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

/// Bytes per agent of the widest agent array laid out in `dim`.
pub const fn widest_agent_bytes(dim: Dim) -> usize {
    let mut w = 0;
    let mut k = 0;
    while k < AgentArray::ALL.len() {
        let b = element_bytes(AgentArray::ALL[k].kind(), dim);
        if b > w {
            w = b;
        }
        k += 1;
    }
    w
}

/// The device bytes of the table's buffers for `c`, as allocated (a storage
/// buffer at least 16 bytes, a multiple of 16; the memory estimate sums this).
pub fn table_bytes(c: &Counts) -> u64 {
    Buf::ALL.iter().map(|&b| size(b).bytes(c).0.max(16).next_multiple_of(16)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(dim: Dim) -> Counts {
        Counts { n: 1000, def_end: 600, table: 4096, coarse: 256, partials: 40, members: 3, dim, ..Default::default() }
    }

    #[test]
    fn vector_buffers_hold_8_bytes_per_vector_in_2d_and_16_in_3d() {
        let (c2, c3) = (counts(Dim::Two), counts(Dim::Three));
        for &b in Buf::ALL {
            let (two, three) = (size(b).bytes(&c2).0, size(b).bytes(&c3).0);
            match b.kind() {
                // The state and member rows: 2-D is the Rust element's size.
                Some(kind) => {
                    let per = match b.extent() {
                        Some(Extent::Defense) => c2.def_end,
                        _ => c2.n,
                    } as u64;
                    assert_eq!(two, per * kind.bytes::<glam::Vec2>() as u64, "{b:?}");
                    // 3-D: the Rust element's size too (`Vec3A`, 16 bytes).
                    assert_eq!(three, per * kind.bytes::<glam::Vec3A>() as u64, "{b:?}");
                }
                None => assert!(three >= two, "{b:?}"),
            }
        }
        assert_eq!(size(Buf::Pos).bytes(&c3), (16_000, 16));
        assert_eq!(size(Buf::Push).bytes(&c2), (4_800, 8));
        assert_eq!(size(Buf::Entries).bytes(&c2), (24_000, 24));
        assert_eq!(size(Buf::Entries).bytes(&c3), (32_000, 32));
        assert_eq!(size(Buf::Scratch).bytes(&c2).0, 1000 * AgentArray::widest::<glam::Vec2>() as u64);
        assert_eq!(size(Buf::Scratch).bytes(&c3).0, 16_000);
        assert_eq!(size(Buf::Partials).bytes(&c3).0, 16 * 40);
        assert_eq!(size(Buf::Centroid).bytes(&c2).0, 3 * 8);
        assert_eq!(size(Buf::FrontCentre).bytes(&c3).0, (3 * 16 * MAX_CLUSTERS) as u64);
        // Buffers of integers do not change with the dimension.
        assert_eq!(size(Buf::BucketStart).bytes(&c2), size(Buf::BucketStart).bytes(&c3));
    }
}
