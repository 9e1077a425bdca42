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

use crate::checkpoint::{binary_identity, scenario_identity, Checkpoint};
use crate::error::{Error, Result};
use crate::metrics::{MetricsTracker, StepMetrics};
use crate::output::{rfc3339, snapshot_csv, snapshot_path, write_atomic, MetricsWriter};
use crate::run::{simulate_members_from, BackendChoice, Engine, RunStatus, Summary};
use crate::scenario::Scenario;

pub mod session;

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

/// Which frames a run renders, and how.
#[derive(Clone, Debug)]
pub struct FrameOptions {
    /// The steps that get a frame.
    pub schedule: crate::render::FrameSchedule,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Also write `frames.gif`.
    pub gif: bool,
    /// The world box every frame's camera fits (a figure's panels share it);
    /// `None`: each frame fits its own state's agents.
    pub camera: Option<crate::render::Bounds>,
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
    scenario: &'a Scenario,
}

/// Writes the frames of a run: PNGs in `frames/`, and optionally `frames.gif`.
struct FrameWriter {
    dir: PathBuf,
    opts: Option<FrameOptions>,
    gif: Option<(PathBuf, image::codecs::gif::GifEncoder<std::io::BufWriter<std::fs::File>>)>,
    written: usize,
}

impl FrameWriter {
    fn new(dir: &Path, opts: Option<FrameOptions>) -> Result<Self> {
        let mut gif = None;
        if let Some(o) = &opts {
            let fdir = dir.join("frames");
            std::fs::create_dir_all(&fdir).map_err(|e| Error::io(&fdir, "creating", e))?;
            if o.gif {
                let tmp = dir.join("frames.gif.partial");
                let f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, "creating", e))?;
                let mut enc = image::codecs::gif::GifEncoder::new_with_speed(std::io::BufWriter::new(f), 20);
                enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(|e| gif_err(&tmp, e))?;
                gif = Some((tmp, enc));
            }
        }
        Ok(FrameWriter { dir: dir.to_path_buf(), opts, gif, written: 0 })
    }

    fn path(&self, step: u32) -> PathBuf {
        self.dir.join("frames").join(format!("frame_{step:06}.png"))
    }

    fn add_to_gif(&mut self, rgba: image::RgbaImage) -> Result<()> {
        if let Some((tmp, enc)) = &mut self.gif {
            let f = image::Frame::from_parts(rgba, 0, 0, image::Delay::from_numer_denom_ms(100, 1));
            enc.encode_frame(f).map_err(|e| gif_err(tmp, e))?;
        }
        Ok(())
    }

    /// Renders and writes a frame if the schedule asks for this step.
    fn maybe(&mut self, engine: &mut Engine, sc: &Scenario) -> Result<()> {
        let Some(o) = &self.opts else { return Ok(()) };
        let step = engine.step_index();
        if !o.schedule.contains(step) {
            return Ok(());
        }
        let frame = engine.render(sc, o.width, o.height, o.camera.as_ref())?;
        frame.write_png(&self.path(step))?;
        if self.gif.is_some() {
            let img = image::RgbaImage::from_raw(frame.width, frame.height, frame.rgba).expect("frame size");
            self.add_to_gif(img)?;
        }
        self.written += 1;
        Ok(())
    }

    /// A resumed run: the frames of steps `0..=step` are on disk already; the
    /// GIF gets them again, read back from their PNGs.
    fn replay(&mut self, step: u32, written: usize) -> Result<()> {
        self.written = written;
        let Some(o) = self.opts.clone() else { return Ok(()) };
        if self.gif.is_none() {
            return Ok(());
        }
        for s in (0..=step).filter(|&s| o.schedule.contains(s)) {
            let p = self.path(s);
            let img = image::open(&p).map_err(|e| Error::Io {
                path: p.clone(),
                action: "reading a frame back for frames.gif (resume without --gif, or with the frames in place)",
                source: std::io::Error::other(e),
            })?;
            self.add_to_gif(img.to_rgba8())?;
        }
        Ok(())
    }

    /// Completes `frames.gif` (or, after an error, removes its temporary file)
    /// and reports how many frames were written.
    fn finish(self, ok: bool, written: &mut usize) -> Result<()> {
        *written = self.written;
        if let Some((tmp, enc)) = self.gif {
            drop(enc);
            if !ok {
                let _ = std::fs::remove_file(&tmp);
                return Ok(());
            }
            let path = self.dir.join("frames.gif");
            if let Err(e) = std::fs::rename(&tmp, &path) {
                let _ = std::fs::remove_file(&tmp);
                return Err(Error::io(&path, "renaming into place", e));
            }
        }
        Ok(())
    }
}

fn gif_err(path: &Path, e: image::ImageError) -> Error {
    Error::Io { path: path.to_path_buf(), action: "encoding GIF", source: std::io::Error::other(e) }
}

/// Makes sure `dir` exists and holds nothing (or, with `force`, removes the
/// files a run writes there and nothing else; see [`crate::outdir`]).
pub fn prepare_out_dir(dir: &Path, force: bool) -> Result<()> {
    crate::outdir::prepare(dir, force, crate::outdir::RUN_FILES)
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
    engine: Engine,
    note: Option<String>,
) -> Result<(RunStatus, Summary)> {
    if let Some(n) = &note {
        eprintln!("backend: {n}");
    }
    let dir = crate::outdir::normalize(&opts.out_dir)?;
    prepare_out_dir(&dir, opts.force)?;
    run_in_dir(sc, opts, &dir, engine, note, None)
}

/// Continues the run in `opts.out_dir` from its `checkpoint.bin` (already
/// read and matched against `sc` by the caller, see [`Checkpoint::check_matches`])
/// up to `sc.steps`: the engine is set to the checkpoint's state, `metrics.csv`
/// is rewritten with the checkpoint's rows followed by the new ones, and the
/// snapshots and frames already written stay. On the CPU backend the files
/// are byte-identical to those of the run never interrupted.
pub fn resume_engine_to_dir(
    sc: &Scenario,
    opts: &RunOptions,
    mut engine: Engine,
    note: Option<String>,
    ckpt: Checkpoint,
) -> Result<(RunStatus, Summary)> {
    if let Some(n) = &note {
        eprintln!("backend: {n}");
    }
    let dir = crate::outdir::normalize(&opts.out_dir)?;
    engine.restore(ckpt.agents.clone(), ckpt.leaders, ckpt.step)?;
    run_in_dir(sc, opts, &dir, engine, note, Some(ckpt))
}

/// The open files of a run and what was written so far.
struct RunFiles<'a> {
    sc: &'a Scenario,
    dir: PathBuf,
    manifest: Manifest<'a>,
    metrics: Option<MetricsWriter>,
    snaps: Vec<u32>,
    frames: Option<FrameWriter>,
    rows: Vec<StepMetrics>,
    wall_before: f64,
    wants_plots: bool,
    /// Test seam (`SKINSWARM_FAULT=panic@N`, see [`fault_step`]).
    fault: Option<u32>,
}

/// A test seam: `SKINSWARM_FAULT=panic@N` makes a run panic after step N, so
/// tests can check that a panic still leaves `run.json` saying `failed` and no
/// `.partial` file. Read once per run; unset, it costs nothing.
fn fault_step() -> Option<u32> {
    std::env::var("SKINSWARM_FAULT").ok()?.strip_prefix("panic@")?.parse().ok()
}

impl<'a> RunFiles<'a> {
    fn open(
        sc: &'a Scenario,
        opts: &RunOptions,
        dir: &Path,
        engine: &Engine,
        backend_reason: Option<String>,
        ck: Option<&Checkpoint>,
    ) -> Result<Self> {
        if !sc.output.snapshots.is_empty() {
            let s = dir.join("snapshots");
            std::fs::create_dir_all(&s).map_err(|e| Error::io(&s, "creating", e))?;
        }
        let manifest = Manifest {
            status: RunStatus::Running,
            scenario_file: opts.scenario_file.display().to_string(),
            overlays: opts.overlays.iter().map(|p| p.display().to_string()).collect(),
            seed: sc.seed,
            steps_requested: sc.steps,
            steps_completed: engine.step_index(),
            crate_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("SKINSWARM_GIT_COMMIT"),
            backend: engine.backend(),
            backend_reason,
            adapter: engine.adapter(),
            threads: rayon::current_num_threads(),
            start_time: rfc3339(now_s()),
            end_time: None,
            error: None,
            snapshots_written: ck.map(|c| c.snapshots_written.clone()).unwrap_or_default(),
            frames_written: 0,
            plots: Vec::new(),
            checkpoint: ck.map(|c| c.step),
            checkpoint_every: opts.checkpoint_every,
            resumed_from: ck.map(|c| c.step),
            scenario: sc,
        };
        let mut snaps: Vec<u32> = sc.output.snapshots.clone();
        snaps.sort_unstable();
        snaps.dedup();
        let mut f = RunFiles {
            sc,
            dir: dir.to_path_buf(),
            manifest,
            metrics: None,
            snaps,
            frames: None,
            rows: ck.map(|c| c.rows.clone()).unwrap_or_default(),
            wall_before: ck.map_or(0.0, |c| c.wall_time_s),
            wants_plots: opts.plots,
            fault: fault_step(),
        };
        f.write_manifest()?;
        let mut metrics = MetricsWriter::create(&dir.join("metrics.csv"))?;
        for r in &f.rows {
            metrics.row(r)?;
        }
        f.metrics = Some(metrics);
        let mut frames = FrameWriter::new(dir, opts.frames.clone())?;
        if let Some(c) = ck {
            frames.replay(c.step, c.frames_written)?;
        }
        f.frames = Some(frames);
        Ok(f)
    }

    fn write_manifest(&self) -> Result<()> {
        let json = serde_json::to_string_pretty(&self.manifest).expect("manifest serializes");
        let path = self.dir.join("run.json");
        write_atomic(&path, json.as_bytes()).or_else(|e| {
            // A full disk may refuse a new file but not the blocks run.json already has.
            std::fs::write(&path, json.as_bytes()).map_err(|_| e)
        })
    }

    /// The snapshot and frame of the engine's current step, as scheduled.
    fn snapshot_and_frame(&mut self, engine: &mut Engine) -> Result<()> {
        let step = engine.step_index();
        if self.snaps.binary_search(&step).is_ok() {
            write_atomic(&snapshot_path(&self.dir, step), snapshot_csv(engine.agents()?).as_bytes())?;
            self.manifest.snapshots_written.push(step);
        }
        self.frames.as_mut().expect("open").maybe(engine, self.sc)
    }

    /// Everything a step's row brings: the metrics row, snapshot, frame, checkpoint.
    fn on_step(&mut self, m: &StepMetrics, engine: &mut Engine, tracker: &MetricsTracker, every: u32) -> Result<()> {
        assert!(self.fault != Some(m.step), "SKINSWARM_FAULT: a panic injected after step {}", m.step);
        self.metrics.as_mut().expect("open").row(m)?;
        self.rows.push(*m);
        self.snapshot_and_frame(engine)?;
        // The last step too, so that a finished run can be taken further (`--resume DIR --steps N`).
        if every > 0 && (m.step % every == 0 || m.step == self.sc.steps) {
            self.checkpoint(engine, tracker)?;
        }
        Ok(())
    }

    fn checkpoint(&mut self, engine: &mut Engine, tracker: &MetricsTracker) -> Result<()> {
        let (scenario_toml, scenario_hash) = scenario_identity(self.sc);
        let step = engine.step_index();
        let ck = Checkpoint {
            step,
            scenario_hash,
            scenario_toml,
            binary: binary_identity(),
            backend: engine.backend().to_string(),
            agents: engine.agents()?.clone(),
            leaders: engine.leaders(),
            tracker: tracker.clone(),
            rows: self.rows.clone(),
            snapshots_written: self.manifest.snapshots_written.clone(),
            frames_written: self.frames.as_ref().map_or(0, |f| f.written),
            wall_time_s: self.wall_before,
        };
        ck.write(&self.dir)?;
        self.manifest.checkpoint = Some(step);
        Ok(())
    }

    /// Closes every file and writes the summary and the final manifest.
    /// Returns the first error of the run (`first`), else the first of closing.
    fn close(mut self, status: RunStatus, mut summary: Summary, first: Option<Error>) -> Result<(RunStatus, Summary)> {
        let mut err = first;
        let ok = err.is_none();
        let metrics = self.metrics.take().expect("open");
        // A run that could not write its rows keeps none (the file would be short).
        let metrics_broken = matches!(&err, Some(Error::Io { path, .. }) if path.ends_with("metrics.csv.partial"));
        if metrics_broken {
            metrics.abandon();
        } else if let Err(e) = metrics.finish() {
            err.get_or_insert(e);
        }
        let frames = self.frames.take().expect("open");
        if let Err(e) = frames.finish(ok, &mut self.manifest.frames_written) {
            err.get_or_insert(e);
        }
        if self.manifest.plots.is_empty() && self.wants_plots && !self.rows.is_empty() {
            match crate::plots::write_all(
                &self.rows,
                self.manifest.scenario.metrics.tdt_reading,
                &self.dir,
                (1000, 700),
            ) {
                Ok(paths) => {
                    self.manifest.plots =
                        paths.iter().map(|p| p.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect()
                }
                Err(e) => {
                    err.get_or_insert(e);
                }
            }
        }
        summary.wall_time_s += self.wall_before;
        // A resumed run that had no step left to take ends on the checkpoint's last row.
        if let Some(r) = self.rows.last() {
            if summary.last.step != r.step && summary.steps_completed == r.step {
                summary.last = *r;
            }
        }
        self.manifest.steps_completed = summary.steps_completed;
        self.manifest.end_time = Some(rfc3339(now_s()));
        self.manifest.status = if err.is_some() { RunStatus::Failed } else { status };
        self.manifest.error = err.as_ref().map(|e| e.to_string());
        let summary_json = serde_json::to_string_pretty(&summary).expect("summary serializes");
        if let Err(e) = write_atomic(&self.dir.join("summary.json"), summary_json.as_bytes()) {
            err.get_or_insert(e);
            self.manifest.status = RunStatus::Failed;
            self.manifest.error = err.as_ref().map(|e| e.to_string());
        }
        if let Err(e) = self.write_manifest() {
            err.get_or_insert(e);
        }
        match err {
            Some(e) => Err(e),
            None => Ok((self.manifest.status, summary)),
        }
    }
}

/// The message of a caught panic.
fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

fn progress_bar(sc: &Scenario, from: u32, on: bool) -> Option<indicatif::ProgressBar> {
    on.then(|| {
        let b = indicatif::ProgressBar::new(sc.steps as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:40}] {pos}/{len} steps ({per_sec}, eta {eta})",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(sc.name.clone());
        b.set_position(from as u64);
        b
    })
}

/// The loop of a run in the prepared `dir`, fresh or from a checkpoint.
fn run_in_dir(
    sc: &Scenario,
    opts: &RunOptions,
    dir: &Path,
    mut engine: Engine,
    backend_reason: Option<String>,
    ck: Option<Checkpoint>,
) -> Result<(RunStatus, Summary)> {
    let mut files = RunFiles::open(sc, opts, dir, &engine, backend_reason, ck.as_ref())?;
    let trackers: Vec<MetricsTracker> = ck.map(|c| vec![c.tracker]).unwrap_or_default();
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
            if let Some(b) = &bar {
                b.inc(1);
            }
            if opts.interrupt.as_ref().is_some_and(|i| i.is_set()) {
                interrupted = true;
                return false;
            }
            true
        })
    }));
    if let Some(b) = bar {
        b.finish_and_clear();
    }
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
        wall_time_s: 0.0,
    }
}
