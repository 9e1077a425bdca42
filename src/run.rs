//! Running a scenario: the step loop, the metrics time series, snapshots, the
//! manifest and the summary. Output files appear complete or not at all; an
//! interrupted run keeps complete files for the steps already done and says so
//! in `run.json`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::cpu::CpuSim;
use crate::error::{Error, Result};
use crate::metrics::{mean_radius_by_class, MetricsTracker, StepMetrics};
use crate::output::{rfc3339, snapshot_csv, snapshot_path, write_atomic, MetricsWriter};
use crate::params::NUM_CLASSES;
use crate::scenario::Scenario;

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
    threads: usize,
    start_time: String,
    end_time: Option<String>,
    error: Option<String>,
    snapshots_written: Vec<u32>,
    scenario: &'a Scenario,
}

/// Simulates a scenario in memory, calling `observe` with each step's metrics
/// and the simulation after it. Returns the final summary.
pub fn simulate(sc: &Scenario, mut observe: impl FnMut(&StepMetrics, &CpuSim) -> bool) -> Summary {
    let start = Instant::now();
    let mut sim = CpuSim::new(sc);
    let mut tracker = MetricsTracker::default();
    let mut last = StepMetrics::default();
    for _ in 0..sc.steps {
        let an = sim.step();
        last = tracker.observe(sim.step_index, &sim.agents, &sim.leaders, &an, sc);
        if !observe(&last, &sim) {
            break;
        }
    }
    Summary {
        steps_completed: sim.step_index,
        last,
        ct: tracker.ct,
        mean_radius_by_class: mean_radius_by_class(&sim.agents, sim.leaders.q_d, sc),
        max_rho_perception: tracker.max_rho_perception,
        wall_time_s: start.elapsed().as_secs_f64(),
    }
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
        backend: "cpu",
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
    let write_snapshot = |step: u32, sim: &CpuSim, written: &mut Vec<u32>| -> Result<()> {
        if snaps.binary_search(&step).is_ok() {
            write_atomic(&snapshot_path(dir, step), snapshot_csv(&sim.agents).as_bytes())?;
            written.push(step);
        }
        Ok(())
    };
    write_snapshot(0, &CpuSim::new(sc), &mut snapshots_written)?;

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
    let summary = simulate(sc, |m, sim| {
        if let Err(e) = metrics.row(m).and_then(|_| write_snapshot(m.step, sim, &mut snapshots_written)) {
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
    let finished = metrics.finish();
    manifest.steps_completed = summary.steps_completed;
    manifest.snapshots_written = snapshots_written;
    manifest.end_time = Some(rfc3339(now_s()));
    let err = io_error.or(finished.err());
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
