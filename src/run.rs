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

pub mod session;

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
            BackendChoice::Auto => {
                // Any GPU failure (no adapter, buffers above its limits, no memory,
                // a driver that rejects a shader) falls back to the CPU, saying why.
                let gpu = GpuContext::new().and_then(|ctx| {
                    GpuSim::from_state(sc, crate::state::initial_agents(sc), Leaders::initial(sc), ctx)
                });
                match gpu {
                    Ok(sim) => Ok((Engine::Gpu(Box::new(sim)), None)),
                    Err(e) => Ok((
                        Engine::Cpu(Box::new(CpuSim::new(sc))),
                        Some(format!("no usable GPU ({e}); running on the CPU backend")),
                    )),
                }
            }
        }
    }

    /// Starts an ensemble: one member per scenario, in one set of buffers, on
    /// the chosen backend (`auto` falls back to the CPU, with a note).
    pub fn ensemble(members: &[Scenario], choice: BackendChoice) -> Result<(Engine, Option<String>)> {
        let cpu = || Engine::Cpu(Box::new(CpuSim::ensemble(members)));
        match choice {
            BackendChoice::Cpu => Ok((cpu(), None)),
            BackendChoice::Gpu => Ok((Engine::Gpu(Box::new(GpuSim::ensemble(members, GpuContext::new()?)?)), None)),
            BackendChoice::Auto => match GpuContext::new().and_then(|ctx| GpuSim::ensemble(members, ctx)) {
                Ok(sim) => Ok((Engine::Gpu(Box::new(sim)), None)),
                Err(e) => Ok((cpu(), Some(format!("no usable GPU ({e}); running on the CPU backend")))),
            },
        }
    }

    /// Advances one step; returns each member's threat analysis (one for a single simulation).
    pub fn step(&mut self) -> Result<&[ThreatAnalysis]> {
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
            Engine::Cpu(s) => s.leaders(),
            Engine::Gpu(s) => s.leaders(),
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

    /// The metric sums of the current state, per member (no agent readback on the GPU).
    pub fn metric_sums(&mut self) -> Result<&[crate::metrics::MetricSums]> {
        match self {
            Engine::Cpu(s) => Ok(s.metric_sums()),
            Engine::Gpu(s) => s.metric_sums(),
        }
    }

    /// Renders the current state as a frame with its step label and legend.
    pub fn render(&mut self, sc: &Scenario, width: u32, height: u32) -> Result<crate::render::Frame> {
        let step = self.step_index();
        let mut frame = match self {
            Engine::Cpu(s) => crate::render::cpu::render_cpu(sc, &s.agents, &s.leaders(), width, height),
            Engine::Gpu(s) => s.render(width, height)?,
        };
        crate::render::overlay(&mut frame, step, sc);
        Ok(frame)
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
    /// Frames to render, if any.
    pub frames: Option<FrameOptions>,
    /// Write the metric plots (figures 6-8) next to `metrics.csv`.
    pub plots: bool,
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
    frames_written: usize,
    plots: Vec<String>,
    scenario: &'a Scenario,
}

/// Simulates a scenario in memory on `engine`, calling `observe` with each
/// step's metrics, agents and leaders (stop by returning false). Returns the summary.
pub fn simulate(
    sc: &Scenario,
    engine: &mut Engine,
    mut observe: impl FnMut(&StepMetrics, &Agents, &Leaders) -> bool,
) -> Result<Summary> {
    let mut failed = None;
    let summary = simulate_with(sc, engine, |m, e| {
        let leaders = e.leaders();
        match e.agents() {
            Ok(a) => observe(m, a, &leaders),
            Err(err) => {
                failed = Some(err);
                false
            }
        }
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// [`simulate`] with the engine itself passed to `observe` (to render frames).
pub fn simulate_with(
    sc: &Scenario,
    engine: &mut Engine,
    mut observe: impl FnMut(&StepMetrics, &mut Engine) -> bool,
) -> Result<Summary> {
    let mut s = simulate_members(std::slice::from_ref(sc), engine, |m, e| observe(&m[0], e))?;
    Ok(s.pop().expect("one member"))
}

/// Simulates every member of `engine` (the scenarios it was made from, in
/// order, all with the same `steps`) for those steps, calling `observe` with each
/// step's metrics of every member (stop by returning false). Returns a summary per member.
pub fn simulate_members(
    members: &[Scenario],
    engine: &mut Engine,
    mut observe: impl FnMut(&[StepMetrics], &mut Engine) -> bool,
) -> Result<Vec<Summary>> {
    let start = Instant::now();
    let k = members.len();
    if let Some((m, sc)) = members.iter().enumerate().find(|(_, sc)| sc.steps != members[0].steps) {
        return Err(Error::BadOption {
            option: "ensemble",
            message: format!(
                "member {m} ({}) has {} steps and member 0 has {}: an ensemble's members run the same number of steps",
                sc.name, sc.steps, members[0].steps
            ),
        });
    }
    let mut trackers = vec![MetricsTracker::default(); k];
    let mut last = vec![StepMetrics::default(); k];
    let mut radii = vec![[0.0f32; NUM_CLASSES]; k];
    let record_radii = |sums: &[crate::metrics::MetricSums], radii: &mut [[f32; NUM_CLASSES]]| {
        for ((r, s), sc) in radii.iter_mut().zip(sums).zip(members) {
            *r = mean_radius_by_class(s, sc);
        }
    };
    record_radii(engine.metric_sums()?, &mut radii);
    let mut analyses = vec![ThreatAnalysis::default(); k];
    for _ in 0..members[0].steps {
        analyses.copy_from_slice(engine.step()?);
        let step = engine.step_index();
        let sums = engine.metric_sums()?;
        for (m, sc) in members.iter().enumerate() {
            last[m] = trackers[m].observe(step, &sums[m], &analyses[m], sc);
        }
        record_radii(sums, &mut radii);
        if !observe(&last, engine) {
            break;
        }
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    Ok((0..k)
        .map(|m| Summary {
            steps_completed: engine.step_index(),
            last: last[m],
            ct: trackers[m].ct,
            mean_radius_by_class: radii[m],
            max_rho_perception: trackers[m].max_rho_perception,
            wall_time_s,
        })
        .collect())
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

    /// Renders and writes a frame if the schedule asks for this step.
    fn maybe(&mut self, engine: &mut Engine, sc: &Scenario) -> Result<()> {
        let Some(o) = &self.opts else { return Ok(()) };
        let step = engine.step_index();
        if !o.schedule.contains(step) {
            return Ok(());
        }
        let frame = engine.render(sc, o.width, o.height)?;
        frame.write_png(&self.dir.join("frames").join(format!("frame_{step:06}.png")))?;
        if let Some((tmp, enc)) = &mut self.gif {
            let img = image::RgbaImage::from_raw(frame.width, frame.height, frame.rgba).expect("frame size");
            let f = image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(100, 1));
            enc.encode_frame(f).map_err(|e| gif_err(tmp, e))?;
        }
        self.written += 1;
        Ok(())
    }

    /// Completes `frames.gif` and reports how many frames were written.
    fn finish(self, written: &mut usize) -> Result<()> {
        *written = self.written;
        if let Some((tmp, enc)) = self.gif {
            drop(enc);
            let path = self.dir.join("frames.gif");
            std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, "renaming into place", e))?;
        }
        Ok(())
    }
}

fn gif_err(path: &Path, e: image::ImageError) -> Error {
    Error::Io { path: path.to_path_buf(), action: "encoding GIF", source: std::io::Error::other(e) }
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
            for name in [
                "metrics.csv",
                "summary.json",
                "run.json",
                "frames.gif",
                "fig6_defense.png",
                "fig7_analysis.png",
                "fig8_symmetry.png",
            ] {
                let p = dir.join(name);
                if p.exists() {
                    std::fs::remove_file(&p).map_err(|e| Error::io(&p, "removing", e))?;
                }
            }
            for sub in ["snapshots", "frames"] {
                let d = dir.join(sub);
                if d.is_dir() {
                    std::fs::remove_dir_all(&d).map_err(|e| Error::io(&d, "removing", e))?;
                }
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "creating", e))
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
    if !sc.output.snapshots.is_empty() {
        let s = dir.join("snapshots");
        std::fs::create_dir_all(&s).map_err(|e| Error::io(&s, "creating", e))?;
    }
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
        frames_written: 0,
        plots: Vec::new(),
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
    if snaps.first() == Some(&0) {
        write_snapshot(0, engine.agents()?, &mut snapshots_written)?;
    }
    let mut frames = FrameWriter::new(dir, opts.frames.clone())?;
    frames.maybe(&mut engine, sc)?;
    let mut rows: Vec<StepMetrics> = Vec::new();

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
    let result = simulate_with(sc, &mut engine, |m, engine| {
        let snap = |engine: &mut Engine, written: &mut Vec<u32>| -> Result<()> {
            if snaps.binary_search(&m.step).is_ok() {
                write_snapshot(m.step, engine.agents()?, written)?;
            }
            Ok(())
        };
        if let Err(e) =
            metrics.row(m).and_then(|_| snap(engine, &mut snapshots_written)).and_then(|_| frames.maybe(engine, sc))
        {
            io_error = Some(e);
            return false;
        }
        if opts.plots {
            rows.push(*m);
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
    let finished = metrics.finish().and(frames.finish(&mut manifest.frames_written));
    if opts.plots && !rows.is_empty() {
        match crate::plots::write_all(&rows, dir, (1000, 700)) {
            Ok(paths) => {
                manifest.plots =
                    paths.iter().map(|p| p.file_name().unwrap_or_default().to_string_lossy().into_owned()).collect()
            }
            Err(e) => io_error = io_error.or(Some(e)),
        }
    }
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
