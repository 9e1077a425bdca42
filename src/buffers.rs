//! The step's buffers, declared once: the table [`step_buffers!`] lists every
//! buffer of the step with its name, the WGSL names that bind it, its element
//! type, its extent and its flags. Everything that lists buffers is generated
//! from it:
//!
//! - the agent state [`crate::state::Agents`] (the `state` section: uploaded to
//!   the GPU, read back, renumbered by cell, and checkpointed where flagged);
//! - the CPU backend's per-member buffers ([`crate::cpu::passes::MemberBuffers`],
//!   the `member` section, which both backends allocate);
//! - the GPU backend's storage buffers (`gpu::buffers::Buffers`, every section,
//!   the `gpu` section with its own size rules);
//! - the typed ids [`Buf`] (every buffer) and [`AgentArray`] (the agent state),
//!   the WGSL names' lookup [`Buf::from_wgsl`], and what `verify` may trace
//!   ([`Buf::traced`]);
//! - the memory estimate (`crate::preflight` sums the table's sizes).
//!
//! A row is `Variant name ["wgsl alias", ..]: type ...;` with its doc comment:
//! a `state` row gives its initial value by agent index (`|i| ..`), a `member`
//! row its extent (`[Agents]` or `[Defense]`) and initial value. Element types
//! of the `state` and `member` sections are [`Element`]s;
//! the `gpu` section gives a size rule (`gpu::buffers::Size`) instead, resolved
//! where the GPU buffers are made. Flags: `checkpoint` (state only: stored in
//! a checkpoint, else restarted from its initial value on resume), `traced`
//! (a pass may name it in its `traces`; state and member only, so that both
//! backends hold it).

use crate::codec::{Reader, Truncated, Writer};

use crate::space::Vector;

/// The table's vector token `V` where a consumer is not generic over the
/// dimension: the kinds, names and flags of the rows do not depend on it (a
/// vector row is [`ElemKind::Vector`] in every dimension), so the ids' generator
/// reads them at this representative. Sizes are per dimension
/// ([`ElemKind::bytes`]).
type V = glam::Vec2;

/// How many elements a per-agent buffer holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Extent {
    /// One per agent.
    Agents,
    /// One per defense agent (on the GPU, per agent up to the last member's defense).
    Defense,
}

/// The sections of the buffer table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// The agent state: uploaded, read back, renumbered, checkpointed where flagged.
    State,
    /// The per-step buffers both backends hold (per agent or per defense agent).
    Member,
    /// The GPU backend's own buffers.
    Gpu,
}

/// The element types a state or member buffer may hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ElemKind {
    /// Integers and flags (`u32`).
    U32,
    /// Vectors of the dimension ([`Vector`], `f32` components).
    Vector,
}

impl ElemKind {
    /// Bytes of one element in the space of vector `W` (a `Vec2` is 8 bytes,
    /// a `Vec3A` 16: the stride of WGSL's `vec3<f32>` in a storage array).
    pub const fn bytes<W: Vector>(self) -> usize {
        match self {
            ElemKind::U32 => std::mem::size_of::<u32>(),
            ElemKind::Vector => std::mem::size_of::<W>(),
        }
    }
}

/// An element type of the state and member buffers: its kind and its
/// checkpoint codec (a length, then the values' bits).
pub trait Element: bytemuck::Pod {
    /// The kind (what the trace and the renumbering dispatch on).
    const KIND: ElemKind;
    /// Writes `v` to a checkpoint.
    fn put(w: &mut Writer, v: &[Self]);
    /// Reads what [`Element::put`] wrote.
    fn get(r: &mut Reader<'_>) -> Result<Vec<Self>, Truncated>;
}

impl Element for u32 {
    const KIND: ElemKind = ElemKind::U32;
    fn put(w: &mut Writer, v: &[Self]) {
        w.u32s(v);
    }
    fn get(r: &mut Reader<'_>) -> Result<Vec<Self>, Truncated> {
        r.u32s()
    }
}

/// 2-D vectors: a length, then x, y bits.
impl Element for glam::Vec2 {
    const KIND: ElemKind = ElemKind::Vector;
    fn put(w: &mut Writer, v: &[Self]) {
        w.vec2s(v);
    }
    fn get(r: &mut Reader<'_>) -> Result<Vec<Self>, Truncated> {
        r.vec2s()
    }
}

/// 3-D vectors: a length, then x, y, z bits (not the padding lane).
impl Element for glam::Vec3A {
    const KIND: ElemKind = ElemKind::Vector;
    fn put(w: &mut Writer, v: &[Self]) {
        w.u64(v.len() as u64);
        for p in v {
            w.f32(p.x);
            w.f32(p.y);
            w.f32(p.z);
        }
    }
    fn get(r: &mut Reader<'_>) -> Result<Vec<Self>, Truncated> {
        let n = r.len(12)?;
        (0..n).map(|_| Ok(glam::Vec3A::new(r.f32()?, r.f32()?, r.f32()?))).collect()
    }
}

/// The table of the step's buffers: expands to `$consumer! { state { .. }
/// member { .. } gpu { .. } }`, which each consumer matches with the same
/// three section patterns (see [`Buf`]'s generator in this file). Adding a
/// buffer is one row here. The order of the `state` rows is the checkpoint's
/// order of the agent arrays (its format: `crate::checkpoint`).
macro_rules! step_buffers {
    ($consumer:ident) => {
        $consumer! {
            state {
                /// Positions.
                Pos pos: V = |_| V::ZERO, checkpoint, traced;
                /// Velocities.
                Vel vel: V = |_| V::ZERO, checkpoint, traced;
                /// Defense class 0..3, or `THREAT_CLASS` plus the threat group for
                /// threat agents (`class` is reserved in WGSL).
                Class class ["agent_class"]: u32 = |_| 0, checkpoint;
                /// Alert bit `I_i` (0 or 1; always 0 for threats). Sticky.
                Alert alert: u32 = |_| 0, checkpoint, traced;
                /// Barrier-unit bit `I_barrier` of the current step (`barrier` is
                /// also an entry point of its module).
                Barrier barrier ["barrier_bits"]: u32 = |_| 0, checkpoint, traced;
                /// The id each agent had at the start of the run (agents are
                /// renumbered when the state is reordered by cell; outputs use these ids).
                OrigId orig_id: u32 = |i| i as u32, checkpoint;
                /// The first step a defense agent was sensed at (`sensed`: it
                /// detected a threat, or it was alerted the step before;
                /// `NEVER`: not yet, and always for threats): the constrained
                /// network's neighbours hear its alert from this step plus
                /// `network.delay_steps` on (written by the `network` pass only).
                SensedSince sensed_since: u32 = |_| crate::kernel::consts::NEVER, checkpoint, traced;
            }
            member {
                /// Detection flags of the step.
                Sensed sensed: u32 [Agents] = 0, traced;
                /// A perceived threat's estimated position (the fusion of its noisy
                /// observations), written by `detect` where `sensing.noise_sigma > 0`
                /// and read by the threat analysis instead of `pos`.
                PerceivedPos perceived_pos: V [Agents] = V::ZERO, traced;
                /// Total force of the step.
                Force force: V [Agents] = V::ZERO, traced;
                /// The clustered analysis: each agent's azimuth bin, then cluster
                /// (the CPU backend allocates it for the clustered analysis only).
                FrontOf front_of: u32 [Agents] = 0, clustered;
                /// The barrier selection's alignment keys.
                Keys keys: u32 [Defense] = 0;
                /// The barrier selection's front lane of every defense agent.
                Sector sector: u32 [Defense] = 0;
                /// Each barrier unit's pushed threat (`target` is a builtin of its module).
                Target target ["target_id"]: u32 [Defense] = NO_TARGET, traced;
                /// Each barrier unit's push.
                Push push: V [Defense] = V::ZERO, traced;
                /// The constrained network's relay cut of every defender: the
                /// relay key of the last of its `network.bandwidth` recipients
                /// this step (`u32::MAX`: it reaches every linked neighbour).
                RelayCut relay_cut: u32 [Defense] = u32::MAX, traced;
                /// The original id that breaks a tie at the relay cut.
                RelayCutId relay_cut_id: u32 [Defense] = u32::MAX, traced;
            }
            gpu {
                /// `P`: the members' constants.
                Params params ["P", "member_params"]: Size::Params;
                /// `S`: the members' step values, written by the host stages.
                Step step ["S", "member_steps"]: Size::Step;
                /// The member of every agent (ensembles).
                MemberOf member_of: Size::MemberOf;
                /// The bucket of every agent.
                AgentBucket agent_bucket: Size::Agents(4);
                /// Agents per bucket.
                BucketCount bucket_count: Size::Cells(4);
                /// First entry of every bucket.
                BucketStart bucket_start: Size::CellsPlus1;
                /// The bucket scan's per-workgroup totals.
                BlockSums block_sums: Size::ScanBlocks;
                /// The scatter's cursors.
                Cursor cursor: Size::Cells(4);
                /// Agent ids in bucket order.
                SortedIds sorted_ids: Size::Agents(4);
                /// The coarse occupancy table of detection and contact.
                Coarse coarse: Size::Coarse;
                /// Sensed defenders per grid bucket, then per coarse bucket (propagate's early exits).
                Flagged flagged: Size::CellsAndCoarse;
                /// Gather target of the renumbering (the widest agent array).
                Scratch scratch: Size::WidestAgent;
                /// The grid's entries in bucket order.
                Entries entries: Size::GridEntries;
                /// The summation trees' partial sums.
                Partials partials: Size::Partials;
                /// The threat reduction's counters.
                Counters counters: Size::Members(std::mem::size_of::<GpuCounters>());
                /// The radix select's histograms (per member and front lane).
                Hist hist: Size::Members(4 * RADIX_BINS * MAX_CLUSTERS);
                /// The radix select's state (per member and front lane).
                SelectState select_state: Size::Members(std::mem::size_of::<GpuSelect>() * MAX_CLUSTERS);
                /// The front lanes' candidates (per member and lane).
                LaneCount lane_count: Size::Members(4 * MAX_CLUSTERS);
                /// The centre of the perceived threats.
                Centroid centroid: Size::MemberVectors(1);
                /// The clustered analysis: the histogram of azimuth bins, then each bin's cluster.
                Azimuths azimuths: Size::Members(4 * 2 * CLUSTER_BINS);
                /// The clustered analysis: each cluster's centre (per member and lane).
                FrontCentre front_centre: Size::MemberVectors(MAX_CLUSTERS);
                /// The next selection round's histogram dispatch (0 workgroups once every member is done).
                SelectArgs select_args: Size::Indirect;
                /// A full histogram dispatch's workgroups, which `select_args` is set to while needed.
                SelectGrid select_grid: Size::DefenseGroups;
                /// What the host stage reads: the slots of [`crate::step::Slot`].
                Readback readback: Size::Readback;
                /// Every member's obstacles back to back (`crate::obstacle::GpuObstacle`, WGSL `Obstacle`).
                Obstacles obstacles: Size::Obstacles;
                /// The polygons' vertices of every member (`[x, y, 0, 0]`, counter-clockwise).
                ObstacleVerts obstacle_verts: Size::ObstacleVerts;
                /// The obstacle index's cells of every member: each cell's first entry of `obstacle_ids`.
                ObstacleCells obstacle_cells: Size::ObstacleCells;
                /// The obstacle index's entries of every member: obstacle numbers, cell after cell.
                ObstacleIds obstacle_ids: Size::ObstacleIds;
            }
        }
    };
}
pub(crate) use step_buffers;

/// Whether a row's flags hold `$want`.
macro_rules! has_flag {
    ($want:ident []) => {
        false
    };
    (checkpoint [checkpoint $($rest:ident)*]) => {
        true
    };
    (traced [traced $($rest:ident)*]) => {
        true
    };
    (clustered [clustered $($rest:ident)*]) => {
        true
    };
    ($want:ident [$other:ident $($rest:ident)*]) => {
        $crate::buffers::has_flag!($want [$($rest)*])
    };
}
pub(crate) use has_flag;

/// Refuses a flag the section does not know (a typo would otherwise be ignored).
macro_rules! known_flag {
    (state checkpoint) => {};
    (state traced) => {};
    (member traced) => {};
    (member clustered) => {};
    ($section:ident $flag:ident) => {
        compile_error!(concat!("unknown flag `", stringify!($flag), "` in the ", stringify!($section), " section"));
    };
}

/// The ids' generator: [`Buf`] and [`AgentArray`].
macro_rules! buffer_ids {
    (
        state { $( $(#[$d1:meta])* $v1:ident $n1:ident $([$($a1:literal),+])? : $t1:ty = $i1:expr $(, $f1:ident)* ; )* }
        member { $( $(#[$d2:meta])* $v2:ident $n2:ident $([$($a2:literal),+])? : $t2:ty [$e2:ident] = $i2:expr $(, $f2:ident)* ; )* }
        gpu { $( $(#[$d3:meta])* $v3:ident $n3:ident $([$($a3:literal),+])? : $s3:expr ; )* }
    ) => {
        const _: () = {
            $($(known_flag!(state $f1);)*)*
            $($(known_flag!(member $f2);)*)*
        };

        /// A buffer of the step (a row of [`step_buffers!`]).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum Buf {
            $($(#[$d1])* $v1,)*
            $($(#[$d2])* $v2,)*
            $($(#[$d3])* $v3,)*
        }

        impl Buf {
            /// Every buffer, in the table's order.
            pub const ALL: &'static [Buf] = &[$(Buf::$v1,)* $(Buf::$v2,)* $(Buf::$v3,)*];

            /// Its name (the WGSL name unless aliased; traces and labels use it).
            pub const fn name(self) -> &'static str {
                match self {
                    $(Buf::$v1 => stringify!($n1),)*
                    $(Buf::$v2 => stringify!($n2),)*
                    $(Buf::$v3 => stringify!($n3),)*
                }
            }

            /// The buffer a WGSL variable names: its own name or one of its aliases.
            pub fn from_wgsl(var: &str) -> Option<Buf> {
                match var {
                    $(stringify!($n1) $($(| $a1)+)? => Some(Buf::$v1),)*
                    $(stringify!($n2) $($(| $a2)+)? => Some(Buf::$v2),)*
                    $(stringify!($n3) $($(| $a3)+)? => Some(Buf::$v3),)*
                    _ => None,
                }
            }

            /// Its section of the table.
            pub const fn section(self) -> Section {
                match self {
                    $(Buf::$v1 => Section::State,)*
                    $(Buf::$v2 => Section::Member,)*
                    $(Buf::$v3 => Section::Gpu,)*
                }
            }

            /// Whether a pass may trace it (flagged `traced`; both backends hold it).
            pub const fn traced(self) -> bool {
                match self {
                    $(Buf::$v1 => has_flag!(traced [$($f1)*]),)*
                    $(Buf::$v2 => has_flag!(traced [$($f2)*]),)*
                    $(Buf::$v3 => false,)*
                }
            }

            /// Its element type, for the state and member buffers (the `gpu`
            /// section's buffers have size rules instead).
            pub const fn kind(self) -> Option<ElemKind> {
                match self {
                    $(Buf::$v1 => Some(<$t1 as Element>::KIND),)*
                    $(Buf::$v2 => Some(<$t2 as Element>::KIND),)*
                    $(Buf::$v3 => None,)*
                }
            }

            /// Its extent, for the state (per agent) and member buffers.
            pub const fn extent(self) -> Option<Extent> {
                match self {
                    $(Buf::$v1 => Some(Extent::Agents),)*
                    $(Buf::$v2 => Some(Extent::$e2),)*
                    $(Buf::$v3 => None,)*
                }
            }

            /// Whether the CPU backend allocates it only for the clustered analysis.
            pub const fn clustered_only(self) -> bool {
                match self {
                    $(Buf::$v2 => has_flag!(clustered [$($f2)*]),)*
                    _ => false,
                }
            }
        }

        /// An array of the agent state (the `state` rows of [`step_buffers!`]).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum AgentArray {
            $($(#[$d1])* $v1,)*
        }

        impl AgentArray {
            /// Every agent array, in the table's (and the checkpoint's) order.
            pub const ALL: &'static [AgentArray] = &[$(AgentArray::$v1,)*];

            /// Bytes per agent of all the arrays together, in the space of `W`.
            pub const fn bytes_per_agent<W: Vector>() -> usize {
                0 $(+ <$t1 as Element>::KIND.bytes::<W>())*
            }

            /// Bytes per agent of the widest array, in the space of `W`.
            pub const fn widest<W: Vector>() -> usize {
                let mut w = 0;
                $(if <$t1 as Element>::KIND.bytes::<W>() > w { w = <$t1 as Element>::KIND.bytes::<W>(); })*
                w
            }

            /// The buffer it is.
            pub const fn buf(self) -> Buf {
                match self {
                    $(AgentArray::$v1 => Buf::$v1,)*
                }
            }

            /// Its name.
            pub const fn name(self) -> &'static str {
                self.buf().name()
            }

            /// Its element type.
            pub const fn kind(self) -> ElemKind {
                match self {
                    $(AgentArray::$v1 => <$t1 as Element>::KIND,)*
                }
            }

            /// Bytes per agent in the space of `W`.
            pub const fn bytes<W: Vector>(self) -> usize {
                self.kind().bytes::<W>()
            }

            /// Whether a checkpoint stores it.
            pub const fn checkpointed(self) -> bool {
                match self {
                    $(AgentArray::$v1 => has_flag!(checkpoint [$($f1)*]),)*
                }
            }
        }
    };
}

step_buffers!(buffer_ids);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_wgsl_names_are_one_to_one() {
        let mut names: Vec<&str> = Buf::ALL.iter().map(|b| b.name()).collect();
        names.sort_unstable();
        let len = names.len();
        names.dedup();
        assert_eq!(names.len(), len, "two buffers share a name");
        for &b in Buf::ALL {
            assert_eq!(Buf::from_wgsl(b.name()), Some(b));
        }
        // The aliases of the names WGSL cannot use.
        assert_eq!(Buf::from_wgsl("agent_class"), Some(Buf::Class));
        assert_eq!(Buf::from_wgsl("barrier_bits"), Some(Buf::Barrier));
        assert_eq!(Buf::from_wgsl("target_id"), Some(Buf::Target));
        assert_eq!(Buf::from_wgsl("P"), Some(Buf::Params));
        assert_eq!(Buf::from_wgsl("member_steps"), Some(Buf::Step));
        assert_eq!(Buf::from_wgsl("blocks"), None);
    }

    #[test]
    fn the_agent_state_is_the_state_section() {
        let names: Vec<&str> = AgentArray::ALL.iter().map(|a| a.name()).collect();
        assert_eq!(names, ["pos", "vel", "class", "alert", "barrier", "orig_id", "sensed_since"]);
        // Two vectors and five integers of 4 bytes: a 2-D vector is 8 bytes,
        // a 3-D one 16 (`Vec3A`, WGSL's `vec3<f32>` stride).
        assert_eq!(AgentArray::bytes_per_agent::<glam::Vec2>(), 2 * 8 + 5 * 4);
        assert_eq!(AgentArray::widest::<glam::Vec2>(), 8);
        assert_eq!(AgentArray::bytes_per_agent::<glam::Vec3A>(), 2 * 16 + 5 * 4);
        assert_eq!(AgentArray::widest::<glam::Vec3A>(), 16);
        assert!(AgentArray::ALL.iter().all(|a| a.buf().kind() == Some(a.kind())));
    }

    #[test]
    fn the_guide_shows_a_row_of_the_table() {
        // docs/developing.md, "Buffers, declared once", quotes this row.
        let row = "Force force: V [Agents] = V::ZERO, traced;";
        assert!(include_str!("buffers.rs").lines().any(|l| l.trim() == row));
        assert!(include_str!("../docs/developing.md").lines().any(|l| l.trim() == row), "update docs/developing.md");
    }

    #[test]
    fn traced_buffers_have_an_element_type() {
        for &b in Buf::ALL {
            assert!(!b.traced() || (b.kind().is_some() && b.extent().is_some()), "{b:?}");
        }
        assert!(Buf::Sensed.traced() && !Buf::Entries.traced() && !Buf::Class.traced());
    }
}
