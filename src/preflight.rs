//! The resource pre-flight: before a simulation allocates anything, its host
//! and GPU memory is estimated from the buffers it will allocate, and the run
//! is refused ([`Error::NotEnoughMemory`]) when that does not fit the memory
//! available now.
//!
//! The estimates add up the buffer table ([`crate::buffers::step_buffers!`]:
//! the agent state, the member buffers, the GPU's own) and what lies outside
//! it, per agent and per table: [`cpu_host_bytes`] the CPU backend's agent
//! arrays and member buffers from the table, its grid and its own scratch
//! (`src/cpu/passes.rs`, `src/cpu/build_grid.rs`), [`gpu_device_bytes`] every
//! buffer of the table by its size rule (`gpu::buffers::table_bytes`), the
//! summation trees' blocks and the metric reductions' buffers
//! (`src/gpu/metrics.rs`), [`gpu_host_bytes`] the GPU backend's host side
//! (the host copy of the agents, the readback staging buffer and its copies).
//! `tests/preflight.rs` checks them against `GpuSim::buffer_bytes` and the
//! resident memory of a CPU run.
//!
//! Available memory: on Linux, `MemAvailable` of `/proc/meminfo`, lowered to
//! the cgroup's `memory.max - memory.current` where one is set, and to
//! `SKINSWARM_MEMORY_LIMIT` (bytes) where that is set. A software
//! adapter (wgpu device type `Cpu`, such as lavapipe) keeps its buffers in
//! host memory, so its device bytes count against the host. wgpu does not
//! report a hardware GPU's free memory; there each buffer is checked against
//! the adapter's limits (`Error::TooLarge`) and an allocation failure is
//! reported as `Error::OutOfMemory`.
//!
//! `--no-memory-check` ([`set_enabled`]) turns the check off.

use std::sync::atomic::{AtomicBool, Ordering};

use glam::Vec2;

use crate::buffers::{Buf, Extent, Section};
use crate::cpu::barrier::BarrierOut;
use crate::cpu::build_grid::{Grid, GridEntry};
use crate::cpu::reduce_threats::tree_levels;
use crate::error::{Error, Result};
use crate::gpu::buffers::{table_bytes, Counts};
use crate::params::MAX_CLUSTERS;
use crate::scenario::Scenario;
use crate::state::AgentArray;

pub use crate::error::human_bytes;

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Turns the memory check on or off for this process (`--no-memory-check`).
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::SeqCst);
}

/// Whether the memory check is on.
pub fn enabled() -> bool {
    ENABLED.load(Ordering::SeqCst)
}

/// Bytes of the agent arrays per agent (the buffer table's state rows).
const AGENT_BYTES: u64 = AgentArray::bytes_per_agent::<Vec2>() as u64;

/// Bytes per agent of a snapshot while it is written: the CSV text (at most
/// about 64 bytes a row, the capacity `output::snapshot_csv` reserves) and
/// the row order (8).
const SNAPSHOT_BYTES: u64 = 64 + 8;

/// Cells per agent assumed for each dense table of the CPU grid: its box is
/// the swarm's bounding box in cells of the interaction range, about one cell
/// per agent in the shipped scenarios (the table is capped at 4 cells per
/// agent, and turned off beyond).
const DENSE_CELLS_PER_AGENT: u64 = 1;

/// Sizes of a member: (agents, defense agents).
fn sizes(sc: &Scenario) -> (u64, u64) {
    let d = sc.n_defense() as u64;
    (d + sc.n_threat() as u64, d)
}

/// Host bytes of the CPU backend for an ensemble of `members` (one for a run).
pub fn cpu_host_bytes(members: &[Scenario]) -> u64 {
    let mut total = 0u64;
    for sc in members {
        let (n, d) = sizes(sc);
        let t = Grid::table_size(n as usize) as u64;
        let c = Grid::coarse_size(n as usize) as u64;
        let agents = AGENT_BYTES * n;
        // Grid: agent_bucket, entries, agent_slot, sorted_id, sorted_pos,
        // gathered_vel, gathered_class; bucket_start + cursor; coarse; the two
        // dense tables' start and summed-area rows and the flag table.
        let grid = (4 + std::mem::size_of::<GridEntry>() as u64 + 4 + 4 + 8 + 8 + 4) * n
            + 4 * (2 * t + 1)
            + 4 * c
            + 4 * 3 * DENSE_CELLS_PER_AGENT * n;
        // The member buffers of the table (those flagged `clustered` for the
        // clustered analysis only); the CPU's own: new_state (a position and a
        // velocity) and the reorder scratch (the widest agent array) per
        // agent, barrier_out and the metric scratch (radius, azimuth, two sort
        // buffers of f32) per defender.
        let table = member_bytes(sc, n, d);
        let own = (2 * size_of::<Vec2>() + AgentArray::widest::<Vec2>()) as u64 * n
            + (size_of::<BarrierOut>() as u64 + 4 * 4) * d;
        let step = table + own;
        let snapshots = if sc.output.snapshots.is_empty() { 0 } else { SNAPSHOT_BYTES * n };
        total += agents + grid + step + snapshots;
    }
    if members.len() > 1 {
        // The members' initial states are concatenated into one set of arrays.
        total += members.iter().map(|sc| AGENT_BYTES * sizes(sc).0).sum::<u64>();
    }
    total
}

/// Host bytes of the table's member buffers of one member (`n` agents, `d`
/// defenders), as the CPU backend allocates them.
fn member_bytes(sc: &Scenario, n: u64, d: u64) -> u64 {
    let rows = Buf::ALL.iter().filter(|b| b.section() == Section::Member && (!b.clustered_only() || sc.clustered()));
    rows.filter_map(|b| Some((b.kind()?, b.extent()?)))
        .map(|(kind, extent)| kind.bytes::<Vec2>() as u64 * if extent == Extent::Defense { d } else { n })
        .sum()
}

/// A storage buffer's allocated size (`GpuContext::storage`: at least 16, a multiple of 16).
fn buf(bytes: u64) -> u64 {
    bytes.max(16).next_multiple_of(16)
}

/// Blocks of level 0 and partial sums of the summation trees over `segments`
/// (lengths), as `TreePlan::new` lays them out.
fn trees(segments: &[u64]) -> (u64, u64) {
    let (mut first, mut partials) = (0u64, 0u64);
    for &s in segments {
        let lv = tree_levels(s as usize);
        first += lv[0] as u64;
        partials += lv[..lv.len() - 1].iter().map(|&b| b as u64).sum::<u64>() + 1;
    }
    (first, partials)
}

/// Device bytes of the GPU backend for an ensemble of `members`: the step's
/// storage buffers and those of the metric reductions (what
/// `GpuSim::buffer_bytes` reports once the metrics have run).
pub fn gpu_device_bytes(members: &[Scenario]) -> u64 {
    let k = members.len() as u64;
    let lens: Vec<u64> = members.iter().map(|sc| sizes(sc).0).collect();
    let defs: Vec<u64> = members.iter().map(|sc| sizes(sc).1).collect();
    let n: u64 = lens.iter().sum();
    let n_def: u64 = defs.iter().sum();
    let table: u64 = lens.iter().map(|&l| Grid::table_size(l as usize) as u64).sum();
    let coarse: u64 = lens.iter().map(|&l| Grid::coarse_size(l as usize) as u64).sum();
    let def_end = n - lens.last().copied().unwrap_or(0) + defs.last().copied().unwrap_or(0);
    let (t0, member_partials) = trees(&lens);
    // The clusters' trees: one per member and front lane, after the members' in `partials`.
    let lanes: Vec<u64> = lens.iter().flat_map(|&l| std::iter::repeat_n(l, MAX_CLUSTERS)).collect();
    let partials = member_partials + trees(&lanes).1;
    // Every buffer of the table, by its size rule.
    let counts = Counts {
        n: n as usize,
        def_end: def_end as usize,
        table: table as usize,
        coarse: coarse as usize,
        partials: partials as usize,
        members: k as usize,
        dim: crate::kernel::dim::Dim::Two,
        // The obstacles and their index (issue 22): every member's, back to back.
        obstacles: members.iter().fold(Default::default(), |s: crate::obstacle::ObstacleSizes, sc| {
            s.plus(crate::obstacle::ObstacleSizes::of(&sc.obstacles, sc.dim as usize))
        }),
    };
    let mut b = table_bytes(&counts);
    // The sim's tree blocks: one buffer per level, members' and clusters'.
    b += tree_level_buffers(&lens) + tree_level_buffers(&lanes);
    // Metrics: partials (four vec4 trees), counters, results, sort keys, views, tree blocks.
    let (d0, p_d) = trees(&defs);
    let stride = partials.max(p_d);
    // Metric counters (one MetricCounters per member), results (four vec4 sums
    // and the counters per member), views.
    let mc = crate::gpu::metrics::COUNTER_BYTES;
    b += buf(64 * stride) + buf(mc * k) + buf((64 + mc) * k) + buf(80 * k);
    b += crate::gpu::sort::buffer_bytes(n_def, crate::gpu::metrics::SEGMENTS_PER_MEMBER * k as usize);
    b += buf(16 * t0) + buf(16 * d0);
    b += 3 * tree_level_buffers_after_first(&lens) + tree_level_buffers_after_first(&defs);
    b
}

/// Bytes of one buffer per tree level (all levels) over `segments`.
fn tree_level_buffers(segments: &[u64]) -> u64 {
    level_counts(segments).iter().map(|&c| buf(16 * c)).sum()
}

/// [`tree_level_buffers`] without level 0.
fn tree_level_buffers_after_first(segments: &[u64]) -> u64 {
    level_counts(segments).iter().skip(1).map(|&c| buf(16 * c)).sum()
}

/// Blocks per level, all segments together.
fn level_counts(segments: &[u64]) -> Vec<u64> {
    let mut out: Vec<u64> = Vec::new();
    for &s in segments {
        for (l, &b) in tree_levels(s as usize).iter().enumerate() {
            if out.len() <= l {
                out.push(0);
            }
            out[l] += b as u64;
        }
    }
    out
}

/// Host bytes of the GPU backend (besides the driver): the initial state and
/// the host copy of the agents, the readback staging buffer (a power of two
/// at least the largest read, 8 bytes per agent) and a readback's two copies.
pub fn gpu_host_bytes(members: &[Scenario]) -> u64 {
    let n: u64 = members.iter().map(|sc| sizes(sc).0).sum();
    let snapshots = members.iter().any(|sc| !sc.output.snapshots.is_empty());
    AGENT_BYTES * n + (8 * n).next_power_of_two() + 16 * n + if snapshots { SNAPSHOT_BYTES * n } else { 0 }
}

/// Memory available now to this process: `MemAvailable` of `/proc/meminfo`,
/// lowered to the cgroup v2 limit's headroom and to `SKINSWARM_MEMORY_LIMIT`
/// (bytes) where set; with where the number comes from. `None` where none of
/// them can be read (then nothing is checked).
pub fn available_host_bytes() -> Result<Option<(u64, String)>> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let cg = |f: &str| std::fs::read_to_string(format!("/sys/fs/cgroup/{f}")).ok()?.trim().parse::<u64>().ok();
    let cgroup = cg("memory.max").map(|max| max.saturating_sub(cg("memory.current").unwrap_or(0)));
    let limit = match std::env::var("SKINSWARM_MEMORY_LIMIT") {
        Ok(v) => Some(v.trim().parse::<u64>().map_err(|_| Error::BadOption {
            option: "SKINSWARM_MEMORY_LIMIT",
            message: format!("`{v}` is not a number of bytes (an integer, e.g. 8000000000 for 8 GB)"),
        })?),
        Err(_) => None,
    };
    let candidates = [
        (meminfo, "MemAvailable in /proc/meminfo"),
        (cgroup, "the cgroup's memory.max - memory.current"),
        (limit, "SKINSWARM_MEMORY_LIMIT"),
    ];
    Ok(candidates.into_iter().filter_map(|(v, from)| v.map(|v| (v, from.to_string()))).min_by_key(|(v, _)| *v))
}

/// Total agents of `members`.
fn agents(members: &[Scenario]) -> usize {
    members.iter().map(|sc| sc.n_defense() + sc.n_threat()).sum()
}

/// Fails when `needed` bytes for `members` exceed `available`.
fn fits(what: &str, memory: &'static str, members: &[Scenario], needed: u64, available: (u64, String)) -> Result<()> {
    if needed <= available.0 {
        return Ok(());
    }
    let n = agents(members).max(1);
    let per = needed.div_ceil(n as u64).max(1);
    Err(Error::NotEnoughMemory {
        what: what.to_string(),
        memory,
        n,
        needed,
        available: available.0,
        source_of_limit: available.1,
        bytes_per_agent: per,
        n_fit: (available.0 / per) as usize,
    })
}

/// The check before a CPU simulation of `members` (skipped when off).
pub fn check_cpu(what: &str, members: &[Scenario]) -> Result<()> {
    if !enabled() {
        return Ok(());
    }
    match available_host_bytes()? {
        Some(avail) => fits(what, "host", members, cpu_host_bytes(members), avail),
        None => Ok(()),
    }
}

/// The check before a GPU simulation of `members` on an adapter of wgpu
/// device type `device_type` (`"Cpu"` for a software adapter, whose buffers
/// are host memory). Skipped when off.
pub fn check_gpu(what: &str, members: &[Scenario], device_type: &str) -> Result<()> {
    if !enabled() {
        return Ok(());
    }
    let Some(avail) = available_host_bytes()? else { return Ok(()) };
    let mut host = gpu_host_bytes(members);
    if device_type == "Cpu" {
        host += gpu_device_bytes(members);
    }
    fits(what, "host", members, host, avail)
}

/// One line for `validate`: the estimated memory of a run on each backend
/// and whether it fits now (with how many agents would).
pub fn describe(sc: &Scenario) -> String {
    let one = std::slice::from_ref(sc);
    let n = agents(one).max(1) as u64;
    let cpu = cpu_host_bytes(one);
    let gpu = gpu_device_bytes(one) + gpu_host_bytes(one);
    let mut s = format!(
        "memory estimate: {} on the CPU backend ({} B/agent), {} on the GPU backend (device and host, {} B/agent)",
        human_bytes(cpu),
        cpu / n,
        human_bytes(gpu),
        gpu / n
    );
    if let Ok(Some((avail, from))) = available_host_bytes() {
        if cpu > avail {
            s.push_str(&format!(
                "; this will NOT fit here: {} available ({from}), at most {} agents fit on the CPU backend",
                human_bytes(avail),
                avail / (cpu / n).max(1)
            ));
        } else {
            s.push_str(&format!("; {} available ({from})", human_bytes(avail)));
        }
    }
    s
}
