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
    /// Scenario file (TOML).
    scenario: PathBuf,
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
    /// Backend: `auto` takes a GPU adapter if one exists, else the CPU.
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
    /// Write plots of the metrics (figures 6-8) next to metrics.csv.
    #[arg(long)]
    plots: bool,
    /// Write the whole state to DIR/checkpoint.bin every K steps (an interrupted run always writes one).
    #[arg(long, value_name = "K", default_value_t = 0)]
    checkpoint_every: u32,
    /// Continue the run in DIR from its checkpoint.bin, with the same scenario, --set and --seed
    /// (--steps may go further). The files there are completed as if the run had never stopped.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["force", "out"])]
    resume: Option<PathBuf>,
}

/// Runs `run`: exit 0 when the run completes, the signal's code when one stops it.
pub fn exec(a: RunArgs) -> anyhow::Result<ExitCode> {
    let overrides = skinswarm::scenario::Overrides {
        overlays: a.overlay.clone(),
        set: a.set.clone(),
        seed: a.seed,
        steps: a.steps,
        snapshots: a.snapshots.clone(),
        scale: a.scale,
    };
    let sc = load(&a.scenario, &overrides)?;
    warn_stability(&sc);
    if let Some(t) = a.threads {
        check_threads(t)?;
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("starting the thread pool")?;
    }
    let out_dir = skinswarm::outdir::normalize(
        &a.resume.clone().or(a.out.clone()).unwrap_or_else(|| PathBuf::from("output").join(&sc.name)),
    )?;
    let frames = frame_options(&a, &sc)?;
    let stop = Interrupt::install()?;
    let opts = RunOptions {
        scenario_file: a.scenario.clone(),
        overlays: a.overlay.clone(),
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
        eprintln!(
            "  interrupted by {sig}: the files hold the {} steps completed (see run.json); continue with \
             `skinswarm run {} --resume {}` (and the same --set/--seed)",
            summary.steps_completed,
            a.scenario.display(),
            out_dir.display()
        );
        return Ok(exit_for(sig));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--frames`, `--size` and `--gif` as the run's frame options (`--gif` needs `--frames`).
fn frame_options(a: &RunArgs, sc: &Scenario) -> Result<Option<FrameOptions>, Error> {
    let (width, height) = skinswarm::render::parse_size(&a.size)?;
    match &a.frames {
        Some(f) => Ok(Some(FrameOptions {
            schedule: skinswarm::render::FrameSchedule::parse(f, sc.steps)?,
            width,
            height,
            gif: a.gif,
            camera: None,
        })),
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
    // Locked first, so that no other command changes the directory between the checks and the run.
    let dir = skinswarm::outdir::normalize(&opts.out_dir)?;
    let lock = if dir.is_dir() { Some(skinswarm::outdir::lock(&dir)?) } else { None };
    let ck = Checkpoint::read(&opts.out_dir)?;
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
