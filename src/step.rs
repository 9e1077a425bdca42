//! The simulation step, written once, as data: the list [`STEP`] of the
//! model's passes in the model's order (MODEL.md sections 3-5), with the host
//! stages between them. Both backends execute this list and nothing else
//! spells out the pass order:
//!
//! - the CPU runner ([`crate::cpu::CpuSim::step`]) calls each pass's CPU twin
//!   (the function of the pass's name in the generated registry
//!   [`crate::cpu::twins`]) over the member's buffers;
//! - the GPU runner ([`crate::gpu::GpuSim::step`]) turns each pass's
//!   [`Pass::gpu`] dispatches into pipelines, binding buffers by the names the
//!   WGSL declares (reflected with naga), and dispatches them;
//! - both walk it with the one loop [`run::run_step`], which also runs the
//!   host stages (written once, [`run`]) and decides each entry's [`When`];
//! - tracing (`verify`) records each pass's [`Pass::traces`] after it runs, and
//!   its trace points ([`Gpu::Point`]) between its dispatches; profiling
//!   (`bench`) times each pass by its [`Pass::name`].
//!
//! The list names no function of either backend: a pass names its WGSL module
//! and, by its name, its CPU twin; build.rs generates both registries
//! ([`crate::gpu::sources`], [`crate::cpu::twins`]) from `shaders/` and
//! `src/cpu/`. A new pass is a shader `shaders/<pass>.wgsl`, its CPU twin
//! `pub fn <pass>(s: &mut CpuStep)` (in `src/cpu/passes.rs` or its own file
//! `src/cpu/<pass>.rs`), one entry of [`STEP`] and its parameters
//! (docs/developing.md walks through it).

pub mod run;
pub mod slot;
pub mod when;
pub use crate::buffers::Buf;
pub use slot::Slot;
pub use when::{param, Conditions, Param, When};

/// What a dispatch runs over (its number of invocations).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Domain {
    /// Every agent (of every member).
    Agents,
    /// The defense agents (in an ensemble, every agent: each member's defense
    /// lies in its own range, and a kernel returns for the others).
    Defense,
    /// The grid's buckets (of every member's table).
    Cells,
    /// One workgroup per block of the bucket scan (`REDUCE_WG * SCAN_PER`
    /// buckets, [`crate::gpu::context::scan_invocations`]).
    ScanBlocks,
    /// A single invocation.
    One,
    /// One invocation per member.
    Members,
    /// One workgroup per member (the workgroup size is the entry point's).
    MemberGroups,
    /// One workgroup per member and front lane (`MAX_CLUSTERS` per member).
    LaneGroups,
}

/// What the GPU does for a pass: dispatches and the buffer operations between them.
#[derive(Clone, Copy, Debug)]
pub enum Gpu {
    /// Zeroes the buffers.
    Clear(&'static [Buf]),
    /// Dispatches the pass module's entry point over the domain.
    Run(&'static str, Domain),
    /// Dispatches the entry point over the workgroup counts an earlier
    /// dispatch wrote into the buffer (a GPU-side early exit: none
    /// when there is nothing left to do); at most the domain's.
    RunIndirect(&'static str, Domain, Buf),
    /// A summation tree: the entry point over the level-0 blocks of every
    /// member's agents (binding `blocks`), then `reduce_level` up to one sum
    /// per member (see [`crate::gpu::types::TreePlan`]).
    Tree(&'static str),
    /// The summation trees of the clusters: one per member and front lane
    /// (`MAX_CLUSTERS` per member, the block's `member` its segment
    /// `MAX_CLUSTERS m + lane`), over every agent of the member like [`Gpu::Tree`].
    FrontTree(&'static str),
    /// Copies the members' values into the host stage's readback.
    Save(Slot),
    /// Gathers every per-agent array ([`crate::state::AGENT_ARRAYS`]) into
    /// the grid's order, then renumbers the grid's ids.
    Renumber,
    /// The dispatches when the condition holds.
    If(When, &'static [Gpu]),
    /// The dispatches repeated a fixed number of times (a bound, not a loop
    /// on the host: a round whose work is done returns at once).
    Rounds(u32, &'static [Gpu]),
    /// A trace point between the pass's dispatches: what `verify` records
    /// there (when tracing; nothing otherwise), under the point's name
    /// (`<pass>:<point>`), so that a difference inside a pass of many
    /// dispatches is localised. The CPU twin records the same point with
    /// [`crate::cpu::passes::CpuStep::point`], its own values of the same buffers.
    Point(&'static str, &'static [Out]),
}

/// How many elements of a buffer a trace records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Extent {
    /// One per agent.
    Agents,
    /// One per defense agent.
    Defense,
    /// One per bucket of the grid's table.
    Cells,
    /// One per member.
    Members,
}

/// What `verify` records after a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Out {
    /// A buffer of the step over the extent (one flagged `traced` in
    /// [`crate::buffers::step_buffers!`]): integers compared exactly, vectors
    /// with a tolerance.
    Buf(Buf, Extent),
    /// A buffer of the GPU's own (no element type in the table) read as `u32`s:
    /// for the trace points between a pass's dispatches.
    Words(Buf, Extent),
    /// A buffer of the GPU's own read as vectors (see [`Out::Words`]).
    Vectors(Buf, Extent),
    /// The grid: bucket starts and the entries' ids, cells and positions.
    Grid,
    /// The threat reduction's results.
    Sums,
    /// The threat analysis.
    Analysis,
}

/// One pass of the step.
pub struct Pass {
    /// Its name: its traces and profiles, and its CPU twin, the function
    /// `pub fn <name>(s: &mut CpuStep)` of `src/cpu/passes.rs` or
    /// `src/cpu/<name>.rs` (found by build.rs, [`crate::cpu::twins`]).
    pub name: &'static str,
    /// The WGSL module: `shaders/<shader>.wgsl`.
    pub shader: &'static str,
    /// Whether the module reads the grid (`shaders/grid.wgsl` composed in).
    pub grid: bool,
    /// When it runs.
    pub when: When,
    /// Its GPU dispatches.
    pub gpu: &'static [Gpu],
    /// What `verify` records after it.
    pub traces: &'static [Out],
}

impl Pass {
    /// The (point, buffer) pairs its trace points record in a step under
    /// `cond`, in order (the points inside an `If` whose condition fails are
    /// not reached; a point inside `Rounds` is not allowed: a test checks).
    pub fn points(&self, cond: &Conditions) -> Vec<(&'static str, &'static str)> {
        fn walk(gpu: &[Gpu], cond: &Conditions, out: &mut Vec<(&'static str, &'static str)>) {
            for g in gpu {
                match *g {
                    Gpu::Point(point, outs) => out.extend(outs.iter().map(|o| (point, o.buffer()))),
                    Gpu::If(w, inner) if w.holds(cond) => walk(inner, cond, out),
                    Gpu::Rounds(_, inner) => walk(inner, cond, out),
                    _ => {}
                }
            }
        }
        let mut out = Vec::new();
        walk(self.gpu, cond, &mut out);
        out
    }
}

impl Out {
    /// The element type of a buffer it records (none for the grid, sums and analysis).
    pub const fn kind(&self) -> Option<crate::buffers::ElemKind> {
        match *self {
            Out::Buf(b, _) => b.kind(),
            Out::Words(..) => Some(crate::buffers::ElemKind::U32),
            Out::Vectors(..) => Some(crate::buffers::ElemKind::Vector),
            Out::Grid | Out::Sums | Out::Analysis => None,
        }
    }

    /// The name it is recorded under.
    pub fn buffer(&self) -> &'static str {
        match *self {
            Out::Buf(b, _) | Out::Words(b, _) | Out::Vectors(b, _) => b.name(),
            Out::Grid => "grid",
            Out::Sums => "sums",
            Out::Analysis => "analysis",
        }
    }
}

/// A stage that runs on the host for both backends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Host {
    /// The threat analysis (MODEL.md 3.2-3.3) from the reduction's fixed-size
    /// results: on the GPU backend the step's one wait for the device.
    AnalyseThreats,
    /// The virtual leaders move (MODEL.md 2.3, 4.1).
    AdvanceLeaders,
}

impl Host {
    /// When it runs.
    pub const fn when(self) -> When {
        match self {
            Host::AnalyseThreats => When::Adaptive,
            Host::AdvanceLeaders => When::Always,
        }
    }
}

/// An entry of the step.
pub enum Stage {
    /// A pass on the backend.
    Pass(Pass),
    /// A host stage.
    Host(Host),
}

impl Stage {
    /// When it runs.
    pub const fn when(&self) -> When {
        match self {
            Stage::Pass(p) => p.when,
            Stage::Host(h) => h.when(),
        }
    }
}

use Domain::{Agents, Cells, Defense, LaneGroups, Members, One, ScanBlocks};
use Extent::{Agents as AllAgents, Cells as Buckets, Defense as Def, Members as PerMember};
use Gpu::{Clear, FrontTree, If, Point, Renumber, Rounds, Run, RunIndirect, Save, Tree};

/// Upper bound of the barrier selection's radix rounds: a candidate's value
/// has 64 bits, 8 per round.
pub const SELECT_ROUNDS: u32 = 8;

/// The step, in the model's order.
pub const STEP: &[Stage] = &[
    // Sensing (MODEL.md 3.1): the neighbour grid, detection, alert propagation.
    Stage::Pass(Pass {
        name: "build_grid",
        shader: "build_grid",
        grid: false,
        when: When::Always,
        gpu: &[
            Clear(&[Buf::BucketCount, Buf::Coarse]),
            Run("grid_count", Agents),
            Point(
                "build_grid:count",
                &[Out::Words(Buf::AgentBucket, AllAgents), Out::Words(Buf::BucketCount, Buckets)],
            ),
            Run("grid_scan_local", ScanBlocks),
            Run("grid_scan_blocks", One),
            Run("grid_scan_add", Cells),
            Point("build_grid:scan", &[Out::Words(Buf::BucketStart, Buckets)]),
            Run("grid_scatter", Agents),
            Run("grid_sort", Cells),
            Point("build_grid:sort", &[Out::Words(Buf::SortedIds, AllAgents)]),
            Run("grid_fill", Agents),
            Run("grid_coarse", Agents),
            If(When::Renumber, &[Renumber]),
        ],
        traces: &[Out::Grid],
    }),
    Stage::Pass(Pass {
        name: "detect",
        shader: "detect",
        grid: true,
        when: When::Adaptive,
        gpu: &[Run("detect", Agents)],
        traces: &[Out::Buf(Buf::Sensed, AllAgents), Out::Buf(Buf::PerceivedPos, AllAgents)],
    }),
    Stage::Pass(Pass {
        name: "propagate",
        shader: "propagate",
        grid: true,
        when: When::Adaptive,
        gpu: &[Clear(&[Buf::Flagged]), Run("propagate_index", Defense), Run("propagate", Defense)],
        traces: &[Out::Buf(Buf::Alert, Def)],
    }),
    // The constrained network (issue 22): alerts with a delay, a loss and a
    // bandwidth, for the members whose `[network]` is not ideal (propagate
    // returns at once for them; this pass returns at once for the others).
    Stage::Pass(Pass {
        name: "network",
        shader: "network",
        grid: true,
        when: When::NonZero(param!(network_on)),
        gpu: &[
            Run("network_cut", Defense),
            Point(
                "network:cut",
                &[Out::Buf(Buf::SensedSince, Def), Out::Buf(Buf::RelayCut, Def), Out::Buf(Buf::RelayCutId, Def)],
            ),
            Run("network", Defense),
        ],
        traces: &[Out::Buf(Buf::Alert, Def), Out::Buf(Buf::SensedSince, Def)],
    }),
    // Threat analysis (MODEL.md 3.2-3.3): fixed-size reductions, then the host.
    Stage::Pass(Pass {
        name: "reduce_threats",
        shader: "reduce_threats",
        grid: false,
        when: When::Adaptive,
        gpu: &[
            Save(Slot::Select),
            Clear(&[Buf::Counters, Buf::Azimuths]),
            Tree("reduce_threats"),
            Save(Slot::SumPos),
            Run("threat_centroid", Members),
            Point("reduce_threats:centroid", &[Out::Vectors(Buf::Centroid, PerMember)]),
            Tree("reduce_spread"),
            Save(Slot::Spread),
            // The clustered analysis: the clusters, then a tree per cluster.
            If(
                When::Clustered,
                &[
                    Run("cluster_label", Members),
                    Run("cluster_assign", Agents),
                    Point("reduce_threats:assign", &[Out::Buf(Buf::FrontOf, AllAgents)]),
                    FrontTree("cluster_sum"),
                    Save(Slot::FrontSums),
                    Run("cluster_centre", Members),
                    FrontTree("cluster_spread"),
                    Save(Slot::FrontSpread),
                ],
            ),
            Save(Slot::Counters),
        ],
        traces: &[Out::Sums],
    }),
    Stage::Host(Host::AnalyseThreats),
    // Response (MODEL.md 3.3): the barrier units, then the forces on the defense.
    Stage::Pass(Pass {
        name: "select_barrier",
        shader: "select_barrier",
        grid: false,
        when: When::Adaptive,
        gpu: &[
            Clear(&[Buf::LaneCount]),
            Run("barrier_keys", Defense),
            Clear(&[Buf::SelectArgs]),
            Run("barrier_init", LaneGroups),
            Rounds(
                SELECT_ROUNDS,
                &[
                    RunIndirect("barrier_histogram", Defense, Buf::SelectArgs),
                    Clear(&[Buf::SelectArgs]),
                    Run("barrier_select", LaneGroups),
                ],
            ),
            Run("barrier_mark", Defense),
        ],
        traces: &[Out::Buf(Buf::Barrier, Def)],
    }),
    Stage::Pass(Pass {
        name: "alpha",
        shader: "alpha",
        grid: true,
        when: When::Adaptive,
        gpu: &[Run("alpha", Defense)],
        traces: &[Out::Buf(Buf::Force, Def)],
    }),
    Stage::Pass(Pass {
        name: "skin",
        shader: "skin",
        grid: false,
        when: When::Skin,
        gpu: &[Run("skin", Defense)],
        traces: &[Out::Buf(Buf::Force, Def)],
    }),
    Stage::Pass(Pass {
        name: "barrier",
        shader: "barrier",
        grid: true,
        when: When::Adaptive,
        gpu: &[Run("barrier", Defense)],
        traces: &[Out::Buf(Buf::Force, Def), Out::Buf(Buf::Target, Def), Out::Buf(Buf::Push, Def)],
    }),
    // The threat swarm (MODEL.md 4), and the traditional defense's own law (5).
    Stage::Pass(Pass {
        name: "olfati_saber",
        shader: "olfati_saber",
        grid: true,
        when: When::Always,
        gpu: &[Run("olfati_saber", Agents)],
        traces: &[Out::Buf(Buf::Force, AllAgents)],
    }),
    Stage::Pass(Pass {
        name: "barrier_reaction",
        shader: "barrier",
        grid: true,
        when: When::Reaction,
        gpu: &[Run("barrier_reaction", Agents)],
        traces: &[Out::Buf(Buf::Force, AllAgents)],
    }),
    Stage::Pass(Pass {
        name: "contact",
        shader: "contact",
        grid: true,
        when: When::Always,
        gpu: &[Run("contact", Agents)],
        traces: &[Out::Buf(Buf::Force, AllAgents)],
    }),
    // Obstacles (issue 22): the beta-agents' force on both groups.
    Stage::Pass(Pass {
        name: "obstacle",
        shader: "beta",
        grid: false,
        when: When::Obstacles,
        gpu: &[Run("obstacle", Agents)],
        traces: &[Out::Buf(Buf::Force, AllAgents)],
    }),
    // Integration (MODEL.md 2.2).
    Stage::Pass(Pass {
        name: "integrate",
        shader: "integrate",
        grid: false,
        when: When::Always,
        gpu: &[
            If(When::NoExternal, &[Run("integrate", Agents)]),
            If(When::External, &[Run("integrate_external", Agents)]),
        ],
        traces: &[Out::Buf(Buf::Pos, AllAgents), Out::Buf(Buf::Vel, AllAgents)],
    }),
    // No agent ends the step inside an obstacle (issue 22).
    Stage::Pass(Pass {
        name: "obstacle_clamp",
        shader: "beta",
        grid: false,
        when: When::Obstacles,
        gpu: &[Run("obstacle_clamp", Agents)],
        traces: &[Out::Buf(Buf::Pos, AllAgents), Out::Buf(Buf::Vel, AllAgents)],
    }),
    Stage::Host(Host::AdvanceLeaders),
];

/// Every buffer a pass traces is flagged `traced` in the table (so both
/// backends hold it): checked when compiling.
const _: () = {
    let mut i = 0;
    while i < STEP.len() {
        if let Stage::Pass(p) = &STEP[i] {
            let mut j = 0;
            while j < p.traces.len() {
                if let Out::Buf(b, _) = p.traces[j] {
                    assert!(b.traced(), "a pass traces a buffer that is not flagged `traced` in the buffer table");
                }
                j += 1;
            }
        }
        i += 1;
    }
};

/// The passes of the step, in order.
pub fn passes() -> impl Iterator<Item = &'static Pass> {
    STEP.iter().filter_map(|s| match s {
        Stage::Pass(p) => Some(p),
        Stage::Host(_) => None,
    })
}

/// The step as text, one line per entry (docs/developing.md shows it; a test
/// keeps the two equal).
pub fn describe() -> String {
    let mut s = String::new();
    for stage in STEP {
        match stage {
            Stage::Pass(p) => {
                let when = if p.when == When::Always { String::new() } else { format!("  [{:?}]", p.when) };
                s.push_str(&format!("{:<17} shaders/{}.wgsl{when}\n", p.name, p.shader));
            }
            Stage::Host(h) => s.push_str(&format!("{:<17} (host)\n", format!("{h:?}"))),
        }
    }
    s
}
