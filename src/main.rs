//! The `skinswarm` command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use skinswarm::interrupt::{Interrupt, Signal};
use skinswarm::run::{run_engine_to_dir, BackendChoice, Engine, RunOptions, RunStatus};
use skinswarm::sweep::Sweep;
use skinswarm::{Error, Scenario};

/// Simulator of heterogeneous swarms that defend themselves (Ma et al., Symmetry 2025, 17(9), 1555).
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Skip the memory pre-flight (the estimate of host and GPU memory checked
    /// against what is available before allocating).
    #[arg(long, global = true)]
    no_memory_check: bool,
}

/// `--threads` above this multiple of the available parallelism is refused.
const MAX_THREADS_PER_CORE: usize = 4;

/// Checks `--threads` (at least 1, at most [`MAX_THREADS_PER_CORE`] x the cores).
fn check_threads(t: usize) -> Result<(), Error> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let max = MAX_THREADS_PER_CORE * cores;
    if t == 0 || t > max {
        return Err(Error::BadOption {
            option: "--threads",
            message: format!(
                "{t} is out of range: allowed 1 to {max} ({MAX_THREADS_PER_CORE} x the {cores} cores available); \
                 leave it out to use every core"
            ),
        });
    }
    Ok(())
}

/// Prints the stability bounds `sc` breaks as warnings.
fn warn_stability(sc: &Scenario) {
    for w in skinswarm::guard::stability_warnings(sc) {
        eprintln!("warning: {w}");
    }
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write metrics, summary, manifest and snapshots.
    Run {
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
    },
    /// Regenerate the paper's figures from the shipped scenarios.
    Figures {
        /// Output directory.
        #[arg(long, default_value = "output/figures")]
        out: PathBuf,
        /// Directory of the scenario files [default: the built-in copies of the shipped ones].
        #[arg(long)]
        scenarios: Option<PathBuf>,
        /// Backend.
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Frame size in pixels.
        #[arg(long, default_value = "560x420", value_name = "WxH")]
        size: String,
        /// Overwrite a non-empty output directory.
        #[arg(long)]
        force: bool,
    },
    /// List the GPU adapters wgpu sees, with their limits.
    Adapters,
    /// The robustness sweep (figure 3): d_k shifts x F_scale factors x seeds.
    Sweep {
        /// Sweep file (TOML), e.g. scenarios/sweep_robustness.toml.
        sweep: PathBuf,
        /// Partial scenario merged over the sweep's base scenario before its overrides (repeatable; later ones win).
        #[arg(long = "overlay", value_name = "FILE")]
        overlay: Vec<PathBuf>,
        /// Output directory [default: output/sweep/].
        #[arg(long, default_value = "output/sweep")]
        out: PathBuf,
        /// Run only shard I of N (every N-th run) and write its part file; merge with `sweep-merge`.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Overwrite a non-empty output directory (not needed for shards writing their parts).
        #[arg(long)]
        force: bool,
        /// Backend of the ensemble: cpu (bit-for-bit reproducible, the default), gpu, or auto.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
    },
    /// Throughput of each backend on the scaled barrier scenario; writes DIR/bench.csv.
    Bench {
        /// Output directory.
        #[arg(long, default_value = "output/bench")]
        out: PathBuf,
        /// Agent counts (both groups).
        #[arg(long, value_delimiter = ',', default_value = "1000,10000,100000,1000000")]
        sizes: Vec<usize>,
        /// Backends to measure.
        #[arg(long, value_delimiter = ',', default_value = "cpu,gpu")]
        backends: Vec<String>,
        /// Timed steps per size (warm-up: a third of it, at least 2).
        #[arg(long, default_value_t = 10)]
        steps: u32,
        /// Scenario to scale [default: the built-in scenarios/scaling.toml].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Sweep file whose throughput is measured too, empty to skip [default: the built-in
        /// scenarios/sweep_robustness.toml].
        #[arg(long)]
        sweep: Option<String>,
    },
    /// Merge the part files of a sharded sweep into sweep.csv, sweep_summary.csv and the plot.
    SweepMerge {
        /// Directory holding sweep.part-I-of-N.csv files.
        dir: PathBuf,
    },
    /// Run both backends from the same state and compare every pass's outputs.
    Verify {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Steps to compare (each from the CPU's state at that step).
        #[arg(long, default_value_t = 3)]
        steps: u32,
        /// Override any scenario key, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Fit scenario keys to targets (a fit file: parameters, experiments, targets, budget);
    /// writes fit.csv, best.toml (an overlay), fit_convergence.png and fit.json.
    Fit {
        /// Fit file (TOML), e.g. scenarios/fit_paper.toml.
        fit: PathBuf,
        /// Output directory [default: output/fit-<file stem>/].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Partial scenario merged over every experiment's scenario (repeatable).
        #[arg(long = "overlay", value_name = "FILE")]
        overlay: Vec<PathBuf>,
        /// Override the fit file's evaluation budget.
        #[arg(long, value_name = "N")]
        evaluations: Option<u32>,
        /// Backend of the ensembles: cpu (bit-for-bit reproducible, the default), gpu, or auto.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
        /// Overwrite a non-empty output directory.
        #[arg(long)]
        force: bool,
        /// No line per evaluation.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run every claim of the paper for the defaults and the fitted overlay; writes a report with figures.
    Reproduce {
        /// Directory of the figures.
        #[arg(long, default_value = "output/reproduce")]
        out: PathBuf,
        /// The report [default: OUT/REPRODUCTION.md].
        #[arg(long)]
        report: Option<PathBuf>,
        /// The fitted overlay; `none` for the defaults alone.
        #[arg(long, default_value = "scenarios/overlays/paper_fit.toml")]
        overlay: String,
        /// Seeds 1..=N per claim.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// Directory of the shipped scenarios.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
        /// Backend of the ensembles: cpu (the default), gpu, or auto.
        #[arg(long, value_enum, default_value = "cpu")]
        backend: BackendChoice,
    },
    /// Check a scenario file and print the resolved scenario.
    Validate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Partial scenario merged over the scenario before `--set` (repeatable; later ones win).
        #[arg(long = "overlay", value_name = "FILE")]
        overlay: Vec<PathBuf>,
        /// Override any scenario key, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the fully resolved scenario as TOML.
        #[arg(long)]
        print: bool,
    },
}

/// Loads a scenario with its overrides (flags and `--set`), printing the loader's notes.
fn load(path: &std::path::Path, overrides: &skinswarm::scenario::Overrides) -> Result<Scenario, Error> {
    let (sc, notes) = Scenario::load_with(path, overrides).map_err(|e| not_a_sweep(path, e))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok(sc)
}

/// A scenario error on a sweep file becomes a pointer to `skinswarm sweep`.
fn not_a_sweep(path: &Path, e: Error) -> Error {
    let is_sweep = std::fs::read_to_string(path).is_ok_and(|t| skinswarm::sweep::looks_like_sweep(&t));
    match e {
        Error::Parse { .. } if is_sweep => Error::Parse {
            path: path.to_path_buf(),
            message: format!(
                "this is a sweep file (it has `delta_d`, `f_scale_factor`, `seeds`), not a scenario: run it with \
                 `skinswarm sweep {}` (`skinswarm validate` checks it too)",
                path.display()
            ),
        },
        e => e,
    }
}

/// The exit code of a command stopped by `sig`.
fn exit_for(sig: Signal) -> ExitCode {
    ExitCode::from(sig.exit_code())
}

/// Only `--set` overrides.
fn sets(set: &[String]) -> skinswarm::scenario::Overrides {
    skinswarm::scenario::Overrides::from_set(set)
}

/// The error and its causes, each cause once (an error's message often includes its source's).
fn report(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg = format!("{msg}: {c}");
        }
    }
    msg
}

fn main() -> ExitCode {
    // The Vulkan loader complains when XDG_RUNTIME_DIR is unset (headless machines, CI).
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("skinswarm-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", report(&e));
            // A caught panic is a bug, not bad input: the exit code of a Rust panic.
            if matches!(e.downcast_ref::<Error>(), Some(Error::Internal { .. })) {
                return ExitCode::from(101);
            }
            ExitCode::from(2)
        }
    }
}

fn real_main() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    skinswarm::preflight::set_enabled(!cli.no_memory_check);
    match cli.command {
        Command::Validate { scenario, overlay, set, print } => {
            let text = std::fs::read_to_string(&scenario).map_err(|e| Error::io(&scenario, "reading", e))?;
            if skinswarm::sweep::looks_like_sweep(&text) && set.is_empty() && !print {
                let sw = Sweep::load(&scenario).map_err(|e| match e {
                    // The sweep's base scenario is another file: say which sweep asked for it.
                    e @ (Error::Io { .. } | Error::Parse { .. } | Error::Invalid { .. }) => {
                        Error::Parse { path: scenario.clone(), message: format!("in the sweep's base scenario: {e}") }
                    }
                    e => e,
                })?;
                eprintln!(
                    "{}: a valid sweep file ({} runs of {}, {} steps each); run it with `skinswarm sweep {}`",
                    scenario.display(),
                    sw.points.len(),
                    sw.base.name,
                    sw.base.steps,
                    scenario.display()
                );
                return Ok(ExitCode::SUCCESS);
            }
            let sc = load(&scenario, &skinswarm::scenario::Overrides { overlays: overlay.clone(), ..sets(&set) })?;
            if print {
                print!("{}", toml::to_string(&sc).context("serializing the scenario")?);
            }
            eprintln!(
                "{}: valid ({} defense + {} threat agents, {} steps, {} model)",
                scenario.display(),
                sc.n_defense(),
                sc.n_threat(),
                sc.steps,
                match sc.model {
                    skinswarm::params::DefenseModel::Adaptive => "adaptive",
                    skinswarm::params::DefenseModel::Traditional => "traditional",
                }
            );
            warn_stability(&sc);
            eprintln!("note: {}", skinswarm::preflight::describe(&sc));
            Ok(ExitCode::SUCCESS)
        }
        Command::Adapters => {
            skinswarm::gpu::backends()?;
            let list = skinswarm::gpu::list_adapters();
            if list.is_empty() {
                println!("no adapters found (install a Vulkan driver, e.g. mesa-vulkan-drivers, or use --backend cpu)");
            }
            for (i, a) in list.iter().enumerate() {
                println!("[{i}] {} ({}, {}, driver {})", a.name, a.backend, a.device_type, a.driver);
                println!(
                    "    max_storage_buffer_binding_size {} B, max_buffer_size {} B, {} storage buffers/stage,",
                    a.max_storage_buffer_binding_size, a.max_buffer_size, a.max_storage_buffers_per_shader_stage
                );
                println!(
                    "    {} workgroups/dimension, {} invocations/workgroup, timestamp queries {}",
                    a.max_compute_workgroups_per_dimension,
                    a.max_compute_invocations_per_workgroup,
                    if a.timestamp_query { "yes" } else { "no" }
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Verify { scenario, steps, set } => {
            if steps == 0 {
                return Err(Error::BadOption {
                    option: "--steps",
                    message: "0 steps compares nothing: allowed 1 or more".into(),
                }
                .into());
            }
            let sc = load(&scenario, &sets(&set))?;
            warn_stability(&sc);
            let stop = Interrupt::install()?;
            let t0 = std::time::Instant::now();
            let one = std::slice::from_ref(&sc);
            skinswarm::preflight::check_cpu("verify (the cpu side)", one)?;
            let ctx = skinswarm::gpu::GpuContext::new()?;
            let desc = format!("verify (the gpu side, {})", ctx.summary.name);
            skinswarm::preflight::check_gpu(&desc, one, &ctx.summary.device_type)?;
            let mut gpu = skinswarm::gpu::GpuSim::from_state(
                &sc,
                skinswarm::state::initial_agents(&sc),
                skinswarm::state::Leaders::initial(&sc),
                ctx,
            )?;
            eprintln!(
                "verify {}: {} steps, cpu vs gpu ({}), adapter + pipelines {:.0} ms",
                sc.name,
                steps,
                gpu.adapter_name(),
                t0.elapsed().as_secs_f64() * 1e3
            );
            let (reports, compared) = skinswarm::verify::verify_passes_until(&sc, steps, &mut gpu, Some(&stop))?;
            skinswarm::verify::print_reports(&reports);
            if let Some(sig) = stop.signal().filter(|_| compared < steps) {
                eprintln!("interrupted by {sig}: {compared} of {steps} steps compared (the table covers those)");
                return Ok(exit_for(sig));
            }
            let bad = reports.iter().filter(|r| !r.ok).count();
            if bad > 0 {
                eprintln!(
                    "{bad} buffers beyond tolerance (integers exact; floats within {:e} of the buffer's scale)",
                    skinswarm::verify::REL_TOL
                );
                return Ok(ExitCode::from(1));
            }
            eprintln!("all passes agree within tolerance");
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep { sweep, overlay, out, shard, force, backend } => {
            sweep_cmd(&sweep, &overlay, &out, shard.as_deref(), force, backend)
        }
        Command::Bench { out, sizes, backends, steps, scenario, sweep } => {
            bench_cmd(&out, &sizes, &backends, steps, scenario.as_deref(), sweep.as_deref())
        }
        Command::Fit { fit, out, overlay, evaluations, backend, force, quiet } => {
            fit_cmd(&fit, out, &overlay, evaluations, backend, force, quiet)
        }
        Command::Reproduce { out, report, overlay, seeds, scenarios, backend } => {
            if !(1..=1000).contains(&seeds) {
                return Err(
                    Error::BadOption { option: "--seeds", message: format!("{seeds}: allowed 1..=1000") }.into()
                );
            }
            let report = report.unwrap_or_else(|| out.join("REPRODUCTION.md"));
            let overlay = (overlay != "none").then(|| PathBuf::from(&overlay));
            let stop = Interrupt::install()?;
            let t0 = std::time::Instant::now();
            let opts = skinswarm::reproduce::ReproduceOptions {
                scenarios,
                overlay,
                seeds,
                out: out.clone(),
                report: report.clone(),
                backend,
                interrupt: Some(stop.clone()),
            };
            if !skinswarm::reproduce::reproduce(&opts)? {
                eprintln!("reproduce: interrupted; nothing written");
                return Ok(exit_for(stop.signal().unwrap_or(Signal::Int)));
            }
            eprintln!("reproduce: {:.1} s -> {}", t0.elapsed().as_secs_f64(), report.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::SweepMerge { dir } => {
            let n = skinswarm::sweep::merge(&dir)?;
            eprintln!("merged {n} runs -> {}", dir.join("sweep.csv").display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Figures { out, scenarios, backend, size, force } => {
            let size = skinswarm::render::parse_size(&size)?;
            let stop = Interrupt::install()?;
            let r = skinswarm::figures::make_figures(scenarios.as_deref(), &out, backend, size, force, Some(&stop))?;
            if let Some(sig) = r.interrupted {
                eprintln!(
                    "figures interrupted by {sig} after {:.1} s: the finished ones are in {} (see figures.json)",
                    r.secs,
                    out.display()
                );
                return Ok(exit_for(sig));
            }
            eprintln!(
                "figures written to {} in {:.1} s (index: {})",
                out.display(),
                r.secs,
                out.join("index.md").display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Run {
            scenario,
            out,
            seed,
            steps,
            scale,
            overlay,
            set,
            snapshots,
            force,
            threads,
            quiet,
            backend,
            frames,
            size,
            gif,
            plots,
            checkpoint_every,
            resume,
        } => {
            let overrides =
                skinswarm::scenario::Overrides { overlays: overlay.clone(), set, seed, steps, snapshots, scale };
            let sc = load(&scenario, &overrides)?;
            warn_stability(&sc);
            if let Some(t) = threads {
                check_threads(t)?;
                rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("starting the thread pool")?;
            }
            let out_dir = skinswarm::outdir::normalize(
                &resume.clone().or(out).unwrap_or_else(|| PathBuf::from("output").join(&sc.name)),
            )?;
            let (width, height) = skinswarm::render::parse_size(&size)?;
            let frames_opt = match frames {
                Some(f) => Some(skinswarm::run::FrameOptions {
                    schedule: skinswarm::render::FrameSchedule::parse(&f, sc.steps)?,
                    width,
                    height,
                    gif,
                    camera: None,
                }),
                None if gif => {
                    return Err(Error::BadOption {
                        option: "--gif",
                        message: "needs --frames every=N or at=LIST".into(),
                    }
                    .into())
                }
                None => None,
            };
            let stop = Interrupt::install()?;
            let opts = RunOptions {
                scenario_file: scenario.clone(),
                overlays: overlay.clone(),
                out_dir: out_dir.clone(),
                force,
                progress: !quiet,
                interrupt: Some(stop.clone()),
                backend,
                frames: frames_opt,
                plots,
                checkpoint_every,
            };
            let (engine, note) = Engine::new(&sc, backend)?;
            let on = match engine.adapter() {
                Some(a) => format!("the gpu backend ({a})"),
                None => "the cpu backend".to_string(),
            };
            let (status, summary) = match resume {
                None => run_engine_to_dir(&sc, &opts, engine, note)?,
                Some(_) => {
                    let ck = skinswarm::checkpoint::Checkpoint::read(&out_dir)?;
                    ck.check_matches(&sc, &out_dir.join(skinswarm::checkpoint::FILE))?;
                    if ck.binary != skinswarm::checkpoint::binary_identity() {
                        eprintln!(
                            "warning: the checkpoint was written by skinswarm {}, this is {}: the continued run may \
                             differ from a straight run of either",
                            ck.binary,
                            skinswarm::checkpoint::binary_identity()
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
                    skinswarm::run::resume_engine_to_dir(&sc, &opts, engine, note, ck)?
                }
            };
            let m = &summary.last;
            eprintln!(
                "{}: {} steps on {on} in {:.2} s -> {}",
                sc.name,
                summary.steps_completed,
                summary.wall_time_s,
                out_dir.display()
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
            if status == RunStatus::Interrupted {
                let sig = stop.signal().unwrap_or(Signal::Int);
                eprintln!(
                    "  interrupted by {sig}: the files hold the {} steps completed (see run.json); continue with \
                     `skinswarm run {} --resume {}` (and the same --set/--seed)",
                    summary.steps_completed,
                    scenario.display(),
                    out_dir.display()
                );
                return Ok(exit_for(sig));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `skinswarm fit`: runs the fit to its budget (or a signal) and writes its files.
fn fit_cmd(
    fit: &Path,
    out: Option<PathBuf>,
    overlays: &[PathBuf],
    evaluations: Option<u32>,
    backend: BackendChoice,
    force: bool,
    quiet: bool,
) -> anyhow::Result<ExitCode> {
    let mut f = skinswarm::fit::Fit::load(fit, overlays)?;
    if let Some(n) = evaluations {
        if n == 0 {
            return Err(Error::BadOption { option: "--evaluations", message: "must be at least 1".into() }.into());
        }
        f.file.budget.evaluations = n;
    }
    let out = out.unwrap_or_else(|| skinswarm::fit_out::default_out(fit));
    skinswarm::run::prepare_out_dir(&out, force)?;
    let stop = Interrupt::install()?;
    let command: Vec<String> = std::env::args().collect();
    let r = skinswarm::fit_out::run_fit(&f, &out, backend, Some(stop.clone()), &command.join(" "), !quiet)?;
    eprintln!(
        "fit: {} evaluations in {:.1} s ({:?}); best loss {} -> {}",
        r.evaluations,
        r.secs,
        r.stop,
        r.best.as_ref().map_or("none".into(), |b| format!("{:.4} at evaluation {}", b.loss, b.index)),
        out.display()
    );
    if r.stop == skinswarm::fit::Stop::Interrupted {
        return Ok(exit_for(stop.signal().unwrap_or(Signal::Int)));
    }
    Ok(ExitCode::SUCCESS)
}

/// `skinswarm sweep`: the whole sweep, or one shard's part file.
fn sweep_cmd(
    sweep: &Path,
    overlays: &[PathBuf],
    out: &Path,
    shard: Option<&str>,
    force: bool,
    backend: BackendChoice,
) -> anyhow::Result<ExitCode> {
    let out = &skinswarm::outdir::normalize(out)?;
    let sw = Sweep::load_with(sweep, overlays, &[])?;
    let shard = shard.map(skinswarm::sweep::parse_shard).transpose()?;
    let manifest_name = match shard {
        Some((i, n)) => {
            std::fs::create_dir_all(out).map_err(|e| Error::io(out, "creating", e))?;
            // A part file from an earlier try is stale until this shard completes.
            let old = out.join(skinswarm::sweep::part_name(i, n));
            if old.is_file() {
                std::fs::remove_file(&old).map_err(|e| Error::io(&old, "removing", e))?;
            }
            skinswarm::shard::part_manifest_name(i, n)
        }
        None => {
            skinswarm::outdir::prepare(out, force, skinswarm::outdir::SWEEP_FILES)?;
            "sweep.json".to_string()
        }
    };
    let stop = Interrupt::install()?;
    let t0 = std::time::Instant::now();
    let e = skinswarm::sweep::run_sweep_to_dir(&sw, sweep, out, shard, backend, Some(&stop))?;
    let secs = t0.elapsed().as_secs_f64();
    if let Some(sig) = e.interrupted {
        eprintln!(
            "sweep interrupted by {sig} at step {} of {}: no run finished, no rows written ({} says interrupted)",
            e.steps_completed,
            sw.base.steps,
            out.join(&manifest_name).display()
        );
        return Ok(exit_for(sig));
    }
    match shard {
        Some((i, n)) => {
            let p = out.join(skinswarm::sweep::part_name(i, n));
            eprintln!("shard {i}/{n}: {} of {} runs in {secs:.2} s -> {}", e.rows.len(), sw.points.len(), p.display());
        }
        None => {
            eprintln!(
                "sweep: {} runs in {secs:.2} s ({:.1} simulations/s, {} ensemble) -> {}",
                e.rows.len(),
                e.rows.len() as f64 / secs,
                e.backend,
                out.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `skinswarm bench`: every backend at every size, then the sweep; stops
/// between measurements on SIGINT or SIGTERM, `bench.csv` holding the finished ones.
fn bench_cmd(
    out: &Path,
    sizes: &[usize],
    backends: &[String],
    steps: u32,
    scenario: Option<&Path>,
    sweep: Option<&str>,
) -> anyhow::Result<ExitCode> {
    let inputs = skinswarm::bench_run::Inputs::resolve(sizes, backends, steps, scenario, sweep)?;
    let out = &skinswarm::outdir::normalize(out)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, "creating", e))?;
    let stop = Interrupt::install()?;
    let (signal, done) = skinswarm::bench_run::bench_to_dir(out, &inputs, &stop)?;
    eprintln!("-> {}", out.join("bench.csv").display());
    if let Some(sig) = signal {
        eprintln!("bench interrupted by {sig}: bench.csv holds the {done} finished measurements");
        return Ok(exit_for(sig));
    }
    Ok(ExitCode::SUCCESS)
}
