//! `skinswarm bench`: throughput of each backend on the scaled barrier
//! scenario at several N, after a warm-up: steps per second, agent-steps per
//! second (both groups counted), bytes per agent (host resident memory and GPU
//! buffers), host round trips per step (GPU), milliseconds per step by pass
//! (CPU timers, GPU timestamp queries; `passes.csv`); and the sweep's
//! throughput in simulations per second.

use std::path::Path;
use std::time::Instant;

use crate::error::Result;
use crate::interrupt::Interrupt;
use crate::run::{by_backend, BackendChoice, Engine};
use crate::scenario::Scenario;

/// One measurement.
#[derive(Clone, Debug)]
pub struct BenchRow {
    /// `cpu` or `gpu`.
    pub backend: &'static str,
    /// Adapter name (or the CPU's thread count).
    pub adapter: String,
    /// Agents (both groups) measured: the scaled scenario's count.
    pub n: usize,
    /// Agents asked for (`--sizes`); `n` differs where each group's count was rounded.
    pub n_requested: usize,
    /// Steps timed.
    pub steps: u32,
    /// Steps per second.
    pub steps_per_s: f64,
    /// Agent-steps per second.
    pub agent_steps_per_s: f64,
    /// Host resident memory added by the simulation, per agent.
    pub host_bytes_per_agent: f64,
    /// GPU buffer bytes per agent (0 on the CPU).
    pub gpu_bytes_per_agent: f64,
    /// Milliseconds per step by pass (CPU timers; GPU timestamp queries where supported).
    pub pass_ms: Vec<(String, f64)>,
    /// Repetitions measured (the row is the median one).
    pub reps: usize,
    /// Host round trips per step (waits on the device: readbacks and
    /// blocking polls), counted over the warm-up steps after the first (the
    /// steady state: the first has no look-ahead before it), where the
    /// profiler reads no timestamps back; 0 on the CPU, None with fewer than
    /// two warm-up steps.
    pub round_trips_per_step: Option<f64>,
    /// The scenario's dimension (2 or 3).
    pub dim: u32,
    /// The CPU's neighbour lists over the timed steps (None: no lists, or the GPU).
    pub lists: Option<ListRow>,
}

/// The CPU neighbour lists' figures of a measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ListRow {
    /// The skin (`grid.skin`).
    pub skin: f32,
    /// Rebuilds per 100 timed steps, defense and threat lists.
    pub rebuilds_per_100: [f64; 2],
    /// Bytes the lists hold at the end, per agent.
    pub bytes_per_agent: f64,
    /// List entries per agent at the end.
    pub entries_per_agent: f64,
}

/// The lists' counters of a CPU engine (None: the GPU, or no lists).
fn list_stats(engine: &Engine) -> Option<crate::cpu::build_grid::ListStats> {
    match engine {
        Engine::Cpu(s) if s.members[0].sc.grid.skin > 0.0 => Some(s.members[0].grid().list_stats()),
        Engine::Cpu3(s) if s.members[0].sc.grid.skin > 0.0 => Some(s.members[0].grid().list_stats()),
        _ => None,
    }
}

/// Resident set size of this process in bytes (Linux; 0 elsewhere).
pub fn rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1).and_then(|x| x.parse::<u64>().ok()))
        .map_or(0, |pages| pages * 4096)
}

/// Header of `bench.csv`.
pub const HEADER: &str = "backend,adapter,n,n_requested,steps,steps_per_s,agent_steps_per_s,bytes_per_agent,host_bytes_per_agent,gpu_bytes_per_agent,ms_per_step,reps,round_trips_per_step,skin,list_rebuilds_per_100_defense,list_rebuilds_per_100_threat,list_bytes_per_agent,list_entries_per_agent,dim";

/// Header of `passes.csv`: milliseconds per step of each pass, one row per
/// (measurement, pass), in the order the passes ran.
pub const PASSES_HEADER: &str = "backend,n,pass,ms_per_step";

impl BenchRow {
    /// The row as CSV; `bytes_per_agent` is host plus GPU bytes; the round
    /// trips are empty where they were not counted, the lists' columns where
    /// there are none (the GPU, a skin of 0).
    pub fn csv(&self) -> String {
        format!(
            "{},\"{}\",{},{},{},{:.3},{:.4e},{:.1},{:.1},{:.1},{:.3},{},{},{},{}",
            self.backend,
            self.adapter,
            self.n,
            self.n_requested,
            self.steps,
            self.steps_per_s,
            self.agent_steps_per_s,
            self.host_bytes_per_agent + self.gpu_bytes_per_agent,
            self.host_bytes_per_agent,
            self.gpu_bytes_per_agent,
            1e3 / self.steps_per_s,
            self.reps,
            self.round_trips_per_step.map_or(String::new(), |t| format!("{t:.2}")),
            self.lists.map_or(",,,,".to_string(), |l| format!(
                "{},{:.2},{:.2},{:.1},{:.2}",
                l.skin, l.rebuilds_per_100[0], l.rebuilds_per_100[1], l.bytes_per_agent, l.entries_per_agent
            )),
            self.dim
        )
    }

    /// The rows of `passes.csv` for this measurement (none where passes were
    /// not timed: an adapter without timestamp queries).
    pub fn pass_rows(&self) -> String {
        self.pass_ms.iter().map(|(pass, ms)| format!("{},{},{pass},{ms:.4}\n", self.backend, self.n)).collect()
    }
}

/// Host round trips so far on the engine's device (0 on the CPU).
fn round_trips(engine: &Engine) -> u64 {
    by_backend!(engine, cpu _s => 0, gpu g => g.ctx.round_trips())
}

/// Seconds of timed steps a measurement gathers at least, over repetitions:
/// short windows are at the mercy of the machine's noise (on the 2-core
/// development VM, single 0.2 s windows varied by 30 %).
pub const MIN_TIMED_S: f64 = 3.0;

/// Repetitions at most.
pub const MAX_REPS: usize = 7;

/// Measures one backend at `n` agents: [`measure_once`] repeated from the same
/// initial state (so every repetition times the same phase of the run) until
/// [`MIN_TIMED_S`] of timed steps (at most [`MAX_REPS`]); the repetition with
/// the median speed (the slower middle one of an even count) is returned (its host memory is the first repetition's:
/// later ones reuse memory the process already holds). When `stop` is set (a
/// signal), it stops within a step: the repetitions finished so far make the row
/// (`reps` says how many), None when not one had.
pub fn measure(
    base: &Scenario,
    n: usize,
    backend: BackendChoice,
    warmup: u32,
    steps: u32,
    stop: Option<&Interrupt>,
) -> Result<Option<BenchRow>> {
    let mut rows = Vec::new();
    let mut timed = 0.0;
    while rows.is_empty() || (timed < MIN_TIMED_S && rows.len() < MAX_REPS) {
        let Some(r) = measure_once(base, n, backend, warmup, steps, stop)? else { break };
        timed += steps as f64 / r.steps_per_s;
        rows.push(r);
    }
    if rows.is_empty() {
        return Ok(None);
    }
    let reps = rows.len();
    let host = rows[0].host_bytes_per_agent;
    rows.sort_by(|a, b| a.steps_per_s.total_cmp(&b.steps_per_s));
    let mut row = rows.swap_remove((reps - 1) / 2);
    row.host_bytes_per_agent = host;
    row.reps = reps;
    Ok(Some(row))
}

/// Agents of `base` scaled to `n` (each group's count rounds, so it may differ from `n`).
pub fn scaled_count(base: &Scenario, n: usize) -> usize {
    let mut sc = base.clone();
    sc.scale_to(n);
    sc.n_defense() + sc.n_threat()
}

/// One measurement: `warmup` steps, then `steps` timed steps (each a
/// simulation step and its metric sums, as in a run); None when `stop` was set
/// before its last step.
pub fn measure_once(
    base: &Scenario,
    n: usize,
    backend: BackendChoice,
    warmup: u32,
    steps: u32,
    stop: Option<&Interrupt>,
) -> Result<Option<BenchRow>> {
    let stopped = || stop.is_some_and(Interrupt::is_set);
    let mut sc = base.clone();
    sc.scale_to(n);
    sc.steps = warmup + steps;
    if backend == BackendChoice::Cpu {
        // The memory first: a size far too large is refused for that, not for its counts.
        crate::preflight::check_cpu(&format!("bench at N = {n}"), std::slice::from_ref(&sc))?;
    }
    // A size too small for the scenario (no defense agent left) is an error, not a panic.
    sc.validate(Path::new("--sizes"), &[])?;
    let rss0 = rss_bytes();
    let (mut engine, _) = Engine::new(&sc, backend)?;
    by_backend!(&mut engine, cpu s => s.profile = true, gpu _g => {});
    // As in a run: each step's metric sums run the next step's first half (the GPU's look-ahead).
    engine.set_lookahead(true)?;
    // Host waits per step in the steady state: over the warm-up steps after
    // the first (which has no look-ahead before it), before pass timing
    // (whose timestamps are one more readback per step).
    let mut trips0 = 0;
    for i in 0..warmup {
        if stopped() {
            return Ok(None);
        }
        engine.step()?;
        engine.metric_sums()?;
        if i == 0 {
            trips0 = round_trips(&engine);
        }
    }
    let round_trips_per_step = (warmup > 1).then(|| (round_trips(&engine) - trips0) as f64 / (warmup - 1) as f64);
    by_backend!(&mut engine, cpu s => s.pass_seconds.iter_mut().for_each(|p| p.1 = 0.0), gpu _g => {});
    let lists0 = list_stats(&engine);
    let profiling = by_backend!(&engine, cpu _s => false, gpu g => g.enable_profiling());
    let t0 = Instant::now();
    for _ in 0..steps {
        if stopped() {
            return Ok(None);
        }
        engine.step()?;
        engine.metric_sums()?;
    }
    by_backend!(&engine, cpu _s => {}, gpu g => g.finish()?);
    let secs = t0.elapsed().as_secs_f64();
    let rss1 = rss_bytes();
    let n_real = sc.n_defense() + sc.n_threat();
    let lists = list_stats(&engine).zip(lists0).map(|(l1, l0)| ListRow {
        skin: sc.grid.skin,
        rebuilds_per_100: std::array::from_fn(|g| 100.0 * (l1.rebuilds[g] - l0.rebuilds[g]) as f64 / steps as f64),
        bytes_per_agent: l1.bytes as f64 / n_real as f64,
        entries_per_agent: l1.entries as f64 / n_real as f64,
    });
    let cpu_row = |pass_seconds: &[(&'static str, f64)]| {
        (
            format!("{} threads", rayon::current_num_threads()),
            0.0,
            pass_seconds.iter().map(|(name, t)| (name.to_string(), 1e3 * t / steps as f64)).collect(),
        )
    };
    let (adapter, gpu_bytes, pass_ms) = by_backend!(&engine, cpu s => cpu_row(&s.pass_seconds), gpu g => (
        format!("{} (wg {})", g.adapter_name(), crate::gpu::types::workgroup_size()),
        g.buffer_bytes() as f64 / n_real as f64,
        if profiling {
            g.pass_milliseconds()?.into_iter().map(|(name, ms)| (name, ms / steps as f64)).collect()
        } else {
            Vec::new()
        },
    ));
    Ok(Some(BenchRow {
        backend: engine.backend(),
        adapter,
        n: n_real,
        n_requested: n,
        steps,
        steps_per_s: steps as f64 / secs,
        agent_steps_per_s: n_real as f64 * steps as f64 / secs,
        host_bytes_per_agent: rss1.saturating_sub(rss0) as f64 / n_real as f64,
        gpu_bytes_per_agent: gpu_bytes,
        pass_ms,
        reps: 1,
        round_trips_per_step,
        dim: sc.dim,
        lists,
    }))
}

/// Writes `bench.csv` and `passes.csv` (the per-pass times of the same rows).
pub fn write_csv(rows: &[BenchRow], dir: &Path) -> Result<()> {
    let mut s = String::from(HEADER);
    s.push('\n');
    let mut p = String::from(PASSES_HEADER);
    p.push('\n');
    for r in rows {
        s.push_str(&r.csv());
        s.push('\n');
        p.push_str(&r.pass_rows());
    }
    crate::output::write_atomic(&dir.join("bench.csv"), s.as_bytes())?;
    crate::output::write_atomic(&dir.join("passes.csv"), p.as_bytes())
}
