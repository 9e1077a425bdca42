//! `skinswarm run`: one scenario into its output directory, fresh or resumed.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use skinswarm::checkpoint::{binary_identity, Checkpoint};
use skinswarm::interrupt::{Interrupt, Signal};
use skinswarm::run::{BackendChoice, Engine, RunStatus, Summary};
use skinswarm::rundir::{run_engine_to_dir, FrameOptions, RunOptions};
use skinswarm::{Error, Scenario};

use super::common::{check_threads, exit_for, load, warn_stability};

/// The arguments of `run`.
#[derive(Args)]
pub struct RunArgs {
    /// Scenario file (TOML), or a shipped scenario by name (`barrier`): a file path wins.
    /// With `--resume DIR` it may be left out: the run continues the scenario that DIR/run.json records.
    #[arg(required_unless_present = "resume")]
    scenario: Option<PathBuf>,
    /// Output directory [default: output/<scenario name>/].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scenario's step count.
    #[arg(long)]
    steps: Option<u32>,
    /// Scale the scenario to N agents at constant density (`scale.agents`).
    #[arg(long, value_name = "N")]
    scale: Option<u64>,
    /// Partial scenario merged over the scenario before `--set` (repeatable; later ones win).
    #[arg(long = "overlay", value_name = "FILE")]
    overlay: Vec<PathBuf>,
    /// Override any scenario key: `--set defense.v_max=8`, `--set skin.r_target[2]=36`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Steps at which to write agent snapshots, comma separated (0 is the initial state).
    #[arg(long, value_delimiter = ',')]
    snapshots: Option<Vec<u32>>,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    force: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Backend: `auto` (the default of every command): a hardware GPU if wgpu finds one, else the CPU; `cpu` is bit-for-bit reproducible on any machine; or `gpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Render frames: `every=N` or `at=100,120,150` (PNG files in DIR/frames/).
    #[arg(long, value_name = "every=N|at=LIST")]
    frames: Option<String>,
    /// Frame size in pixels.
    #[arg(long, default_value = "800x600", value_name = "WxH")]
    size: String,
    /// Also write the frames as an animated GIF (DIR/frames.gif).
    #[arg(long)]
    gif: bool,
    /// The frames' camera: `run` (one camera for every frame, fitted to the whole run by a run
    /// without outputs first, so the scale bar stays put) or `frame` (each frame fits its own state).
    /// A scenario's `render.camera_center` fixes the camera either way.
    #[arg(long, value_enum, default_value_t = CameraMode::Run)]
    camera: CameraMode,
    /// Write plots of the metrics (figures 6-8) next to metrics.csv.
    #[arg(long)]
    plots: bool,
    /// Write the whole state to DIR/checkpoint.bin every K steps (an interrupted run always writes one).
    #[arg(long, value_name = "K", default_value_t = 0)]
    checkpoint_every: u32,
    /// Continue the run in DIR from its checkpoint.bin (--steps may go further). Alone, it takes the
    /// resolved scenario that DIR/run.json records; with a scenario (and --set, --seed, ...) they must
    /// resolve to the checkpoint's. The files there are completed as if the run had never stopped.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["force", "out"])]
    resume: Option<PathBuf>,
}

/// Runs `run`: exit 0 when the run completes, the signal's code when one stops it.
pub fn exec(a: RunArgs) -> anyhow::Result<ExitCode> {
    let (sc, source, overlays) = match (&a.scenario, &a.resume) {
        (Some(path), _) => {
            let overrides = skinswarm::scenario::Overrides {
                overlays: a.overlay.clone(),
                set: a.set.clone(),
                seed: a.seed,
                steps: a.steps,
                snapshots: a.snapshots.clone(),
                scale: a.scale,
            };
            let (sc, source) = load(path, &overrides)?;
            (sc, source, a.overlay.clone())
        }
        (None, Some(dir)) => recorded_scenario(&a, dir)?,
        (None, None) => unreachable!("clap requires the scenario without --resume"),
    };
    warn_stability(&sc);
    if let Some(t) = a.threads {
        check_threads(t)?;
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("starting the thread pool")?;
    }
    let out_dir = skinswarm::outdir::normalize(
        &a.resume.clone().or(a.out.clone()).unwrap_or_else(|| PathBuf::from("output").join(&sc.name)),
    )?;
    let stop = Interrupt::install()?;
    let frames = frame_options(&a, &sc, &stop)?;
    let opts = RunOptions {
        scenario_file: source,
        overlays,
        out_dir: out_dir.clone(),
        force: a.force,
        progress: !a.quiet,
        interrupt: Some(stop.clone()),
        backend: a.backend,
        frames,
        plots: a.plots,
        checkpoint_every: a.checkpoint_every,
    };
    let (engine, note) = Engine::new(&sc, a.backend)?;
    let on = match engine.adapter() {
        Some(a) => format!("the gpu backend ({a})"),
        None => "the cpu backend".to_string(),
    };
    let (status, summary) = match a.resume {
        None => run_engine_to_dir(&sc, &opts, engine, note)?,
        Some(_) => resume(&sc, &opts, engine, note)?,
    };
    print_summary(&sc, &summary, &on, &opts);
    if status == RunStatus::Interrupted {
        let sig = stop.signal().unwrap_or(Signal::Int);
        // run.json records the resolved scenario (--set, --seed, --scale, overlays applied): the
        // directory alone continues it.
        eprintln!(
            "  interrupted by {sig}: the files hold the {} steps completed (see run.json); continue with \
             `skinswarm run --resume {}`",
            summary.steps_completed,
            out_dir.display()
        );
        return Ok(exit_for(sig));
    }
    Ok(ExitCode::SUCCESS)
}

/// `run --resume DIR` without a scenario: the resolved scenario, its source and
/// overlays as DIR/run.json records them (`--steps` may go further; the
/// checkpoint is matched against it as against a scenario given again).
fn recorded_scenario(a: &RunArgs, dir: &std::path::Path) -> anyhow::Result<(Scenario, PathBuf, Vec<PathBuf>)> {
    let given: Vec<&str> = [
        ("--set", !a.set.is_empty()),
        ("--seed", a.seed.is_some()),
        ("--scale", a.scale.is_some()),
        ("--overlay", !a.overlay.is_empty()),
        ("--snapshots", a.snapshots.is_some()),
    ]
    .into_iter()
    .filter_map(|(f, on)| on.then_some(f))
    .collect();
    if !given.is_empty() {
        return Err(Error::BadOption {
            option: "--resume",
            message: format!(
                "{} change the scenario, which `--resume DIR` alone takes from DIR/run.json: give the scenario \
                 too (`skinswarm run SCENARIO {} --resume DIR`, checked against the checkpoint), or leave them out",
                given.join(", "),
                given.join(" ... ")
            ),
        }
        .into());
    }
    let path = dir.join("run.json");
    let text = skinswarm::infile::read_text(&path, 64 << 20)?;
    let bad = |message: String| Error::Parse { path: path.clone(), message };
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let mut recorded: Scenario = serde_json::from_value(v["scenario"].clone())
        .map_err(|e| bad(format!("`scenario` is not a resolved scenario: {e}")))?;
    let source = PathBuf::from(v["scenario_file"].as_str().unwrap_or("(run.json)"));
    // Validated again (with --steps); it is scaled already, so not scaled twice.
    let agents = std::mem::take(&mut recorded.scale.agents);
    let text = toml::to_string(&recorded).map_err(|e| bad(format!("`scenario`: {e}")))?;
    let flags = skinswarm::scenario::Overrides { steps: a.steps, ..Default::default() };
    let (mut sc, notes) = Scenario::from_toml_overlaid(&text, &path, &flags)?;
    for n in notes {
        eprintln!("note: {n}");
    }
    sc.scale.agents = agents;
    let overlays = v["overlays"]
        .as_array()
        .map(|o| o.iter().filter_map(|p| p.as_str()).map(PathBuf::from).collect())
        .unwrap_or_default();
    eprintln!("note: the scenario of {} ({}, {} steps)", path.display(), source.display(), sc.steps);
    Ok((sc, source, overlays))
}

/// How the frames of a run are framed (`--camera`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum CameraMode {
    /// One camera for the whole run: the box of every frame's agents, leaders and rings.
    Run,
    /// Each frame fits its own state.
    Frame,
}

/// `--frames`, `--size`, `--gif` and `--camera` as the run's frame options (`--gif` needs `--frames`).
fn frame_options(a: &RunArgs, sc: &Scenario, stop: &Interrupt) -> Result<Option<FrameOptions>, Error> {
    let (width, height) = skinswarm::render::parse_size(&a.size)?;
    match &a.frames {
        Some(f) => {
            let schedule = skinswarm::render::FrameSchedule::parse(f, sc.steps)?;
            let camera = match a.camera {
                CameraMode::Run if sc.render.camera_center.is_none() => {
                    let steps: Vec<u32> = (0..=sc.steps).filter(|&s| schedule.contains(s)).collect();
                    // A run that fails (a blow-up, a GPU error) fails again in earnest, with
                    // its files and manifest: the camera then fits each frame.
                    skinswarm::figures::run_bounds(sc, &steps, a.backend, Some(stop)).unwrap_or(None)
                }
                _ => None,
            };
            Ok(Some(FrameOptions { schedule, width, height, gif: a.gif, camera }))
        }
        None if a.gif => Err(Error::BadOption { option: "--gif", message: "needs --frames every=N or at=LIST".into() }),
        None => Ok(None),
    }
}

/// `--resume DIR`: reads and matches the checkpoint, says what differs from a straight run, continues.
fn resume(
    sc: &Scenario,
    opts: &RunOptions,
    engine: Engine,
    note: Option<String>,
) -> skinswarm::Result<(RunStatus, Summary)> {
    match sc.dim {
        3 => resume_in::<glam::Vec3A>(sc, opts, engine, note),
        _ => resume_in::<glam::Vec2>(sc, opts, engine, note),
    }
}

/// [`resume`] of a run in the space of `V` (the scenario's `dim`).
fn resume_in<V: skinswarm::metrics::MetricSpace>(
    sc: &Scenario,
    opts: &RunOptions,
    engine: Engine,
    note: Option<String>,
) -> skinswarm::Result<(RunStatus, Summary)> {
    // Locked first, so that no other command changes the directory between the checks and the run.
    let dir = skinswarm::outdir::normalize(&opts.out_dir)?;
    let lock = if dir.is_dir() { Some(skinswarm::outdir::lock(&dir)?) } else { None };
    let ck = Checkpoint::<V>::read(&opts.out_dir)?;
    ck.check_matches(sc, &opts.out_dir.join(skinswarm::checkpoint::FILE))?;
    if ck.binary != binary_identity() {
        eprintln!(
            "warning: the checkpoint was written by skinswarm {}, this is {}: the continued run may \
             differ from a straight run of either",
            ck.binary,
            binary_identity()
        );
    }
    if ck.backend != engine.backend() {
        eprintln!(
            "note: the checkpoint's steps ran on the {} backend, the rest runs on {}: the result \
             agrees with a straight run within the `verify` tolerances, not bit for bit",
            ck.backend,
            engine.backend()
        );
    }
    eprintln!("resuming {} from step {} of {}", sc.name, ck.step, sc.steps);
    match &lock {
        Some(l) => skinswarm::rundir::resume_locked(sc, opts, engine, note, ck, l),
        None => skinswarm::rundir::resume_engine_to_dir(sc, opts, engine, note, ck),
    }
}

/// The two lines a finished (or stopped) run prints.
fn print_summary(sc: &Scenario, summary: &Summary, on: &str, opts: &RunOptions) {
    let m = &summary.last;
    eprintln!(
        "{}: {} steps on {on} in {:.2} s -> {}",
        sc.name,
        summary.steps_completed,
        summary.wall_time_s,
        opts.out_dir.display()
    );
    eprintln!(
        "  lqi {:.3}  ct {}  dsr {:.3}  caip {:.3}  max rho_perception {:.3}  psi_radial {:.3}  psi_angular {:.3}",
        m.lqi,
        summary.ct.map_or("never".to_string(), |c| c.to_string()),
        m.dsr,
        m.caip,
        summary.max_rho_perception,
        m.psi_radial,
        m.psi_angular
    );
}
