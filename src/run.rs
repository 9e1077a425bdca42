//! Running a scenario: the step loop, the metrics time series, snapshots, the
//! manifest and the summary. Output files appear complete or not at all; an
//! interrupted run keeps complete files for the steps already done and says so
//! in `run.json`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::analysis::ThreatAnalysis;
use crate::cpu::CpuSim;
use crate::error::{Error, Result};
use crate::gpu::{GpuContext, GpuSim};
use crate::metrics::{mean_radius_by_class, MetricsTracker, StepMetrics};
use crate::output::{rfc3339, snapshot_csv, snapshot_path, write_atomic, MetricsWriter};
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;
use crate::state::{Agents, Leaders};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    /// Still running (what `run.json` says while the run is in progress).
    Running,
    /// Every step was simulated.
    Completed,
    /// Stopped by Ctrl-C; the files hold the steps completed.
    Interrupted,
    /// Stopped by an error.
    Failed,
}

/// Which backend runs a simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum BackendChoice {
    /// The CPU backend (all cores, bit-for-bit deterministic).
    Cpu,
    /// The GPU backend on the best wgpu adapter (a real GPU or lavapipe).
    Gpu,
    /// The GPU if an adapter exists, else the CPU.
    #[default]
    Auto,
}

/// A simulation on either backend.
pub enum Engine {
    /// CPU backend.
    Cpu(Box<CpuSim>),
    /// GPU backend.
    Gpu(Box<GpuSim>),
}

impl Engine {
    /// Starts a simulation of `sc` at its initial state on the chosen backend;
    /// also returns a note when `auto` fell back to the CPU.
    pub fn new(sc: &Scenario, choice: BackendChoice) -> Result<(Engine, Option<String>)> {
        match choice {
            BackendChoice::Cpu => Ok((Engine::Cpu(Box::new(CpuSim::new(sc))), None)),
            BackendChoice::Gpu => Ok((Engine::Gpu(Box::new(GpuSim::new(sc)?)), None)),
            BackendChoice::Auto => match GpuContext::new() {
                Ok(ctx) => {
                    let sim = GpuSim::from_state(sc, crate::state::initial_agents(sc), Leaders::initial(sc), ctx)?;
                    Ok((Engine::Gpu(Box::new(sim)), None))
                }
                Err(e) => Ok((
                    Engine::Cpu(Box::new(CpuSim::new(sc))),
                    Some(format!("no usable GPU adapter ({e}); running on the CPU backend")),
                )),
            },
        }
    }

    /// Advances one step.
    pub fn step(&mut self) -> Result<ThreatAnalysis> {
        match self {
            Engine::Cpu(s) => Ok(s.step()),
            Engine::Gpu(s) => s.step(),
        }
    }

    /// The agents after the last step (a readback on the GPU backend).
    pub fn agents(&mut self) -> Result<&Agents> {
        match self {
            Engine::Cpu(s) => Ok(&s.agents),
            Engine::Gpu(s) => s.read_agents(),
        }
    }

    /// The leaders after the last step.
    pub fn leaders(&self) -> Leaders {
        match self {
            Engine::Cpu(s) => s.leaders,
            Engine::Gpu(s) => s.leaders,
        }
    }

    /// Steps taken.
    pub fn step_index(&self) -> u32 {
        match self {
            Engine::Cpu(s) => s.step_index,
            Engine::Gpu(s) => s.step_index,
        }
    }

    /// `"cpu"` or `"gpu"`.
    pub fn backend(&self) -> &'static str {
        match self {
            Engine::Cpu(_) => "cpu",
            Engine::Gpu(_) => "gpu",
        }
    }

    /// The GPU adapter's name, if on the GPU.
    pub fn adapter(&self) -> Option<String> {
        match self {
            Engine::Cpu(_) => None,
            Engine::Gpu(s) => Some(s.adapter_name().to_string()),
        }
    }
}

/// Options of [`run_to_dir`].
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Scenario file (recorded in the manifest).
    pub scenario_file: PathBuf,
    /// Output directory.
    pub out_dir: PathBuf,
    /// Overwrite a non-empty output directory.
    pub force: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Set to stop the run after the current step.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Backend.
    pub backend: BackendChoice,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Steps simulated.
    pub steps_completed: u32,
    /// Metrics of the last step.
    #[serde(rename = "final")]
    pub last: StepMetrics,
    /// Convergence time: first step with LQI above the threshold, null if never.
    pub ct: Option<u32>,
    /// Mean distance to `q_d` per defense class at the last step.
    pub mean_radius_by_class: [f32; NUM_CLASSES],
    /// Largest rho_perception of the run.
    pub max_rho_perception: f32,
    /// Wall time of the step loop (seconds).
    pub wall_time_s: f64,
}

/// `run.json`: everything needed to reproduce and audit the run.
#[derive(Clone, Debug, Serialize)]
struct Manifest<'a> {
    status: RunStatus,
    scenario_file: String,
    seed: u64,
    steps_requested: u32,
    steps_completed: u32,
    crate_version: &'static str,
    git_commit: &'static str,
    backend: &'static str,
    adapter: Option<String>,
    threads: usize,
    start_time: String,
    end_time: Option<String>,
    error: Option<String>,
    snapshots_written: Vec<u32>,
    scenario: &'a Scenario,
}

/// Simulates a scenario in memory on `engine`, calling `observe` with each
/// step's metrics, agents and leaders (stop by returning false). Returns the summary.
pub fn simulate(
    sc: &Scenario,
    engine: &mut Engine,
    mut observe: impl FnMut(&StepMetrics, &Agents, &Leaders) -> bool,
) -> Result<Summary> {
    let start = Instant::now();
    let mut tracker = MetricsTracker::default();
    let mut last = StepMetrics::default();
    for _ in 0..sc.steps {
        let an = engine.step()?;
        let step = engine.step_index();
        let leaders = engine.leaders();
        let agents = engine.agents()?;
        last = tracker.observe(step, agents, &leaders, &an, sc);
        if !observe(&last, agents, &leaders) {
            break;
        }
    }
    let leaders = engine.leaders();
    Ok(Summary {
        steps_completed: engine.step_index(),
        last,
        ct: tracker.ct,
        mean_radius_by_class: mean_radius_by_class(engine.agents()?, leaders.q_d, sc),
        max_rho_perception: tracker.max_rho_perception,
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// Simulates a scenario on the CPU backend (tests and sweeps).
pub fn simulate_cpu(sc: &Scenario, observe: impl FnMut(&StepMetrics, &Agents, &Leaders) -> bool) -> Summary {
    let mut engine = Engine::Cpu(Box::new(CpuSim::new(sc)));
    simulate(sc, &mut engine, observe).expect("the CPU backend does not fail")
}

/// Makes sure `dir` exists and holds nothing (or, with `force`, removes the
/// files an earlier run wrote there).
pub fn prepare_out_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "listing", e))?;
        if entries.next().is_some() {
            if !force {
                return Err(Error::OutputNotEmpty(dir.to_path_buf()));
            }
            for name in ["metrics.csv", "summary.json", "run.json"] {
                let p = dir.join(name);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| Error::io(&p, "removing", e))?;
                }
            }
            let snaps = dir.join("snapshots");
            if snaps.is_dir() {
                std::fs::remove_dir_all(&snaps).map_err(|e| Error::io(&snaps, "removing", e))?;
            }
        }
    }
    std::fs::create_dir_all(dir.join("snapshots")).map_err(|e| Error::io(dir, "creating", e))
}

fn now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// Runs a scenario and writes `metrics.csv`, `summary.json`, `run.json` and
/// the snapshots of `sc.output.snapshots` into `opts.out_dir`.
pub fn run_to_dir(sc: &Scenario, opts: &RunOptions) -> Result<(RunStatus, Summary)> {
    let (engine, note) = Engine::new(sc, opts.backend)?;
    run_engine_to_dir(sc, opts, engine, note)
}

/// [`run_to_dir`] with an engine already started (and the note of its choice).
pub fn run_engine_to_dir(
    sc: &Scenario,
    opts: &RunOptions,
    mut engine: Engine,
    note: Option<String>,
) -> Result<(RunStatus, Summary)> {
    if let Some(n) = &note {
        eprintln!("note: {n}");
    }
    prepare_out_dir(&opts.out_dir, opts.force)?;
    let dir = &opts.out_dir;
    let mut manifest = Manifest {
        status: RunStatus::Running,
        scenario_file: opts.scenario_file.display().to_string(),
        seed: sc.seed,
        steps_requested: sc.steps,
        steps_completed: 0,
        crate_version: env!("CARGO_PKG_VERSION"),
        git_commit: env!("SKINSWARM_GIT_COMMIT"),
        backend: engine.backend(),
        adapter: engine.adapter(),
        threads: rayon::current_num_threads(),
        start_time: rfc3339(now_s()),
        end_time: None,
        error: None,
        snapshots_written: Vec::new(),
        scenario: sc,
    };
    let write_manifest = |m: &Manifest| -> Result<()> {
        let json = serde_json::to_string_pretty(m).expect("manifest serializes");
        write_atomic(&dir.join("run.json"), json.as_bytes())
    };
    write_manifest(&manifest)?;

    let mut snaps: Vec<u32> = sc.output.snapshots.clone();
    snaps.sort_unstable();
    snaps.dedup();
    let mut metrics = MetricsWriter::create(&dir.join("metrics.csv"))?;
    let mut io_error: Option<Error> = None;
    let mut snapshots_written = Vec::new();
    let write_snapshot = |step: u32, agents: &Agents, written: &mut Vec<u32>| -> Result<()> {
        if snaps.binary_search(&step).is_ok() {
            write_atomic(&snapshot_path(dir, step), snapshot_csv(agents).as_bytes())?;
            written.push(step);
        }
        Ok(())
    };
    write_snapshot(0, engine.agents()?, &mut snapshots_written)?;

    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(sc.steps as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} steps ({per_sec}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(sc.name.clone());
        Some(b)
    } else {
        None
    };
    let mut interrupted = false;
    let result = simulate(sc, &mut engine, |m, agents, _| {
        if let Err(e) = metrics.row(m).and_then(|_| write_snapshot(m.step, agents, &mut snapshots_written)) {
            io_error = Some(e);
            return false;
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
        if let Some(flag) = &opts.interrupt {
            if flag.load(Ordering::SeqCst) {
                interrupted = true;
                return false;
            }
        }
        true
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let (summary, sim_error) = match result {
        Ok(s) => (s, None),
        Err(e) => (
            Summary {
                steps_completed: engine.step_index(),
                last: StepMetrics::default(),
                ct: None,
                mean_radius_by_class: [0.0; NUM_CLASSES],
                max_rho_perception: 0.0,
                wall_time_s: 0.0,
            },
            Some(e),
        ),
    };
    let finished = metrics.finish();
    manifest.steps_completed = summary.steps_completed;
    manifest.snapshots_written = snapshots_written;
    manifest.end_time = Some(rfc3339(now_s()));
    let err = sim_error.or(io_error).or(finished.err());
    manifest.status = match (&err, interrupted) {
        (Some(_), _) => RunStatus::Failed,
        (None, true) => RunStatus::Interrupted,
        (None, false) => RunStatus::Completed,
    };
    manifest.error = err.as_ref().map(|e| e.to_string());
    let summary_json = serde_json::to_string_pretty(&summary).expect("summary serializes");
    write_atomic(&dir.join("summary.json"), summary_json.as_bytes())?;
    write_manifest(&manifest)?;
    match err {
        Some(e) => Err(e),
        None => Ok((manifest.status, summary)),
    }
}
