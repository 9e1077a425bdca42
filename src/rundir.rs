//! A run's output directory: `metrics.csv`, `summary.json`, `run.json`, the
//! snapshots, frames, plots and checkpoints. Every file appears complete or
//! not at all; however a run ends (completed, interrupted, a failed step, a
//! write error such as a full disk, a panic) `run.json` says how, with the
//! first error, and no `.partial` file stays behind. A run can be continued
//! from its checkpoint ([`resume_engine_to_dir`]).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::checkpoint::Checkpoint;
use crate::error::{Error, Result};
use crate::metrics::MetricSpace;
use crate::metrics::{MetricsTracker, StepMetrics};
use crate::run::{simulate_members_from, BackendChoice, Engine, RunStatus, Summary};
use crate::scenario::Scenario;

mod files;
mod frames;
mod resume;
pub mod session;

use files::RunFiles;
pub use frames::{FrameOptions, SharedBounds};

/// Options of [`run_to_dir`].
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Scenario file (recorded in the manifest).
    pub scenario_file: PathBuf,
    /// Overlays merged over the scenario file (recorded in the manifest).
    pub overlays: Vec<PathBuf>,
    /// Output directory.
    pub out_dir: PathBuf,
    /// Overwrite a non-empty output directory (removing only the files a run writes).
    pub force: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Stops the run after the current step once set (SIGINT, SIGTERM).
    pub interrupt: Option<crate::interrupt::Interrupt>,
    /// Backend.
    pub backend: BackendChoice,
    /// Frames to render, if any.
    pub frames: Option<FrameOptions>,
    /// Write the metric plots (figures 6-8) next to `metrics.csv`.
    pub plots: bool,
    /// Write `checkpoint.bin` every this many steps (0: only when interrupted).
    pub checkpoint_every: u32,
}

/// `run.json`: everything needed to reproduce and audit the run.
#[derive(Clone, Debug, Serialize)]
struct Manifest<'a> {
    status: RunStatus,
    scenario_file: String,
    overlays: Vec<String>,
    seed: u64,
    steps_requested: u32,
    steps_completed: u32,
    crate_version: &'static str,
    git_commit: &'static str,
    backend: &'static str,
    /// Which backend runs and why, in one line.
    backend_reason: Option<String>,
    adapter: Option<String>,
    threads: usize,
    start_time: String,
    end_time: Option<String>,
    error: Option<String>,
    snapshots_written: Vec<u32>,
    frames_written: usize,
    plots: Vec<String>,
    /// Step of the last checkpoint written (`checkpoint.bin`), if any.
    checkpoint: Option<u32>,
    checkpoint_every: u32,
    /// The step this run continued from (`run --resume`), if it did.
    resumed_from: Option<u32>,
    /// The files this run wrote here, with their digests ([`crate::ledger`]); while
    /// `running`, also the ones it is about to write (digest null): what `--force` may remove.
    files: crate::ledger::Ledger,
    scenario: &'a Scenario,
}

fn now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

/// The name of a snapshot's file relative to the run's directory.
pub fn snapshot_name(step: u32) -> String {
    format!("snapshots/step_{step:06}.csv")
}

/// The name of a frame's file relative to the run's directory.
pub fn frame_name(step: u32) -> String {
    format!("frames/frame_{step:06}.png")
}

/// Every file a run of `sc` with `opts` may write besides `run.json`: the
/// metrics, summary and checkpoint, the snapshots and frames of its steps,
/// the GIF and the plots when asked.
pub fn run_outputs(sc: &Scenario, opts: &RunOptions) -> Vec<String> {
    let mut v: Vec<String> = ["metrics.csv", "summary.json", crate::checkpoint::FILE].map(String::from).to_vec();
    let mut snaps: Vec<u32> = sc.output.snapshots.iter().copied().filter(|&s| s <= sc.steps).collect();
    snaps.sort_unstable();
    snaps.dedup();
    v.extend(snaps.into_iter().map(snapshot_name));
    if let Some(f) = &opts.frames {
        v.extend((0..=sc.steps).filter(|&s| f.schedule.contains(s)).map(frame_name));
        if f.gif {
            v.push("frames.gif".into());
        }
    }
    if opts.plots {
        v.extend(["fig6_defense.png", "fig7_analysis.png", "fig8_symmetry.png"].map(String::from));
    }
    v
}

/// The plan of a run into its directory: [`run_outputs`] and `run.json`, the
/// scenario file and overlays as its inputs.
pub fn run_plan(sc: &Scenario, opts: &RunOptions) -> crate::outdir::Plan {
    let mut inputs = vec![opts.scenario_file.clone()];
    inputs.extend(opts.overlays.iter().cloned());
    crate::outdir::Plan::new("run.json", run_outputs(sc, opts), &inputs)
}

/// Makes sure `dir` exists and holds nothing (or, with `force`, removes the
/// files an earlier run's `run.json` lists as its own and refuses what else
/// `plan` would overwrite; see [`crate::outdir::prepare`]).
pub fn prepare_out_dir(dir: &Path, force: bool, plan: &crate::outdir::Plan) -> Result<crate::outdir::DirLock> {
    crate::outdir::prepare(dir, force, plan)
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
    engine: Engine,
    note: Option<String>,
) -> Result<(RunStatus, Summary)> {
    if let Some(n) = &note {
        crate::progress::note_once("backend", n);
    }
    let dir = crate::outdir::normalize(&opts.out_dir)?;
    let _lock = prepare_out_dir(&dir, opts.force, &run_plan(sc, opts))?;
    match sc.dim {
        3 => run_in_dir::<glam::Vec3A>(sc, opts, &dir, engine, note, None),
        _ => run_in_dir::<glam::Vec2>(sc, opts, &dir, engine, note, None),
    }
}

/// Continues the run in `opts.out_dir` from its `checkpoint.bin` (already
/// read and matched against `sc` by the caller, see [`Checkpoint::check_matches`])
/// up to `sc.steps`: the engine is set to the checkpoint's state, `metrics.csv`
/// is rewritten with the checkpoint's rows followed by the new ones, and the
/// snapshots and frames already written stay, once checked against the
/// digests the checkpoint records (one of the checkpoint's step missing or
/// changed is written again; one of an earlier step refuses the resume). On the
/// CPU backend the files are byte-identical to those of the run never interrupted.
pub fn resume_engine_to_dir<V: MetricSpace>(
    sc: &Scenario,
    opts: &RunOptions,
    engine: Engine,
    note: Option<String>,
    ckpt: Checkpoint<V>,
) -> Result<(RunStatus, Summary)> {
    let lock = crate::outdir::lock(&crate::outdir::normalize(&opts.out_dir)?)?;
    resume_locked(sc, opts, engine, note, ckpt, &lock)
}

/// [`resume_engine_to_dir`] in a directory whose lock the caller took (before
/// reading its checkpoint, so that no other command changes it meanwhile).
pub fn resume_locked<V: MetricSpace>(
    sc: &Scenario,
    opts: &RunOptions,
    mut engine: Engine,
    note: Option<String>,
    mut ckpt: Checkpoint<V>,
    _lock: &crate::outdir::DirLock,
) -> Result<(RunStatus, Summary)> {
    if let Some(n) = &note {
        crate::progress::note_once("backend", n);
    }
    let dir = crate::outdir::normalize(&opts.out_dir)?;
    engine.restore(ckpt.agents.clone(), ckpt.leaders, ckpt.step)?;
    if !ckpt.reports.is_empty() {
        engine.set_report_rings(&ckpt.reports, &dir.join(crate::checkpoint::FILE))?;
    }
    // The files written so far, before run.json says `running` again.
    for rel in resume::check_outputs(sc, opts, &dir, &mut engine, &mut ckpt)? {
        let line = format!("{rel} was missing or changed; written again from the checkpoint (step {})", ckpt.step);
        crate::progress::note_once("note", &line);
    }
    run_in_dir(sc, opts, &dir, engine, note, Some(ckpt))
}

/// The message of a caught panic.
fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

fn progress_bar(sc: &Scenario, from: u32, on: bool) -> crate::progress::Progress {
    let b = crate::progress::Progress::maybe(on, sc.steps as u64, "steps", &sc.name);
    b.set(from as u64);
    b
}

/// The loop of a run in the prepared `dir`, fresh or from a checkpoint.
fn run_in_dir<V: MetricSpace>(
    sc: &Scenario,
    opts: &RunOptions,
    dir: &Path,
    mut engine: Engine,
    backend_reason: Option<String>,
    ck: Option<Checkpoint<V>>,
) -> Result<(RunStatus, Summary)> {
    let mut files = RunFiles::open(sc, opts, dir, &engine, backend_reason, ck.as_ref())?;
    let trackers: Vec<MetricsTracker<V>> = ck.map(|c| vec![c.tracker]).unwrap_or_default();
    let mut first: Option<Error> = None;
    if engine.step_index() == 0 {
        if let Err(e) = files.snapshot_and_frame(&mut engine) {
            return files.close(RunStatus::Failed, empty_summary(0, None), Some(e));
        }
    }
    let bar = progress_bar(sc, engine.step_index(), opts.progress);
    let mut interrupted = false;
    let mut last_tracker = trackers.first().cloned().unwrap_or_default();
    let every = opts.checkpoint_every;
    let members = std::slice::from_ref(sc);
    let run = catch_unwind(AssertUnwindSafe(|| {
        simulate_members_from(members, &mut engine, trackers, |m, engine, t| {
            last_tracker = t[0].clone();
            if let Err(e) = files.on_step(&m[0], engine, &t[0], every) {
                first = Some(e);
                return false;
            }
            bar.inc(1);
            if opts.interrupt.as_ref().is_some_and(|i| i.is_set()) {
                interrupted = true;
                return false;
            }
            true
        })
    }));
    drop(bar);
    let summary = match run {
        Ok(Ok(mut out)) => {
            if let Some(e) = out.error.take() {
                first.get_or_insert(e);
            }
            out.summaries.pop().expect("one member")
        }
        Ok(Err(e)) => {
            first.get_or_insert(e);
            empty_summary(engine.step_index(), files.rows.last().copied())
        }
        Err(p) => {
            first.get_or_insert(Error::Internal { message: panic_message(&*p) });
            interrupted = false;
            let last = files.rows.last().copied();
            empty_summary(last.map_or(0, |r| r.step), last)
        }
    };
    // An interrupted run can be continued: its last complete step as a checkpoint.
    if interrupted && first.is_none() {
        if let Err(e) = files.checkpoint(&mut engine, &last_tracker) {
            first = Some(e);
        }
    }
    let status = if interrupted { RunStatus::Interrupted } else { RunStatus::Completed };
    files.close(status, summary, first)
}

/// The summary of a run that ended before its loop could give one.
fn empty_summary(steps_completed: u32, last: Option<StepMetrics>) -> Summary {
    Summary {
        steps_completed,
        last: last.unwrap_or_default(),
        ct: None,
        mean_radius_by_class: Default::default(),
        max_rho_perception: 0.0,
        alert_latency: None,
        wall_time_s: 0.0,
    }
}
