//! The `skinswarm` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use skinswarm::run::{run_engine_to_dir, BackendChoice, Engine, RunOptions, RunStatus};
use skinswarm::{Error, Scenario};

/// Simulator of heterogeneous swarms that defend themselves (Ma et al., Symmetry 2025, 17(9), 1555).
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    },
    /// Regenerate the paper's figures from the shipped scenarios.
    Figures {
        /// Output directory.
        #[arg(long, default_value = "output/figures")]
        out: PathBuf,
        /// Directory of the shipped scenarios.
        #[arg(long, default_value = "scenarios")]
        scenarios: PathBuf,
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
        /// Partial scenario merged over the sweep's base scenario before its overrides `--set` (repeatable; later ones win).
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
        /// Scenario to scale.
        #[arg(long, default_value = "scenarios/scaling.toml")]
        scenario: PathBuf,
        /// Sweep file whose throughput is measured too (empty to skip).
        #[arg(long, default_value = "scenarios/sweep_robustness.toml")]
        sweep: String,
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

fn load(
    path: &std::path::Path,
    overlays: &[PathBuf],
    set: &[String],
    seed: Option<u64>,
    steps: Option<u32>,
) -> Result<Scenario, Error> {
    let mut all: Vec<String> = set.to_vec();
    if let Some(s) = seed {
        all.push(format!("seed={s}"));
    }
    let mut sc = Scenario::load_with(path, overlays, &all)?;
    if let Some(s) = steps {
        // A shorter run keeps the snapshots that fall inside it.
        sc.steps = s;
        let before = sc.output.snapshots.len();
        sc.output.snapshots.retain(|&x| x <= s);
        if sc.output.snapshots.len() < before {
            eprintln!("note: --steps {s} drops the scenario's snapshots after step {s}");
        }
        sc.validate(std::path::Path::new("--steps"), &["steps".to_string()])?;
    }
    Ok(sc)
}

/// A flag set by Ctrl-C (a second Ctrl-C exits at once with code 130).
fn interrupt_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
    })
    .context("installing the Ctrl-C handler")?;
    Ok(flag)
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
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Validate { scenario, overlay, set, print } => {
            let sc = load(&scenario, &overlay, &set, None, None)?;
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
            Ok(ExitCode::SUCCESS)
        }
        Command::Adapters => {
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
            let sc = load(&scenario, &[], &set, None, None)?;
            let t0 = std::time::Instant::now();
            let mut gpu = skinswarm::gpu::GpuSim::new(&sc)?;
            eprintln!(
                "verify {}: {} steps, cpu vs gpu ({}), adapter + pipelines {:.0} ms",
                sc.name,
                steps,
                gpu.adapter_name(),
                t0.elapsed().as_secs_f64() * 1e3
            );
            let reports = skinswarm::verify::verify_passes(&sc, steps, &mut gpu)?;
            skinswarm::verify::print_reports(&reports);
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
            let sw = skinswarm::sweep::Sweep::load_with(&sweep, &overlay, &[])?;
            let t0 = std::time::Instant::now();
            match shard {
                Some(s) => {
                    let (i, n) = skinswarm::sweep::parse_shard(&s)?;
                    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, "creating", e))?;
                    let pts = skinswarm::sweep::shard_points(&sw.points, i, n);
                    let (rows, used) = skinswarm::sweep::run_points_on(&sw.base, &pts, backend)?;
                    let p = skinswarm::sweep::write_part(&rows, &out, i, n, sw.points.len())?;
                    let name = format!("sweep.part-{i}-of-{n}.json");
                    skinswarm::sweep::write_manifest(
                        &sw,
                        &sweep,
                        &out,
                        &name,
                        Some((i, n)),
                        skinswarm::sweep::Ran { runs: rows.len(), secs: t0.elapsed().as_secs_f64(), backend: used },
                    )?;
                    eprintln!(
                        "shard {i}/{n}: {} of {} runs in {:.2} s -> {}",
                        rows.len(),
                        sw.points.len(),
                        t0.elapsed().as_secs_f64(),
                        p.display()
                    );
                }
                None => {
                    skinswarm::run::prepare_out_dir(&out, force)?;
                    let (mut rows, used) = skinswarm::sweep::run_points_on(&sw.base, &sw.points, backend)?;
                    let secs = t0.elapsed().as_secs_f64();
                    skinswarm::sweep::write_outputs(&mut rows, &out)?;
                    let ran = skinswarm::sweep::Ran { runs: rows.len(), secs, backend: used };
                    skinswarm::sweep::write_manifest(&sw, &sweep, &out, "sweep.json", None, ran)?;
                    eprintln!(
                        "sweep: {} runs in {secs:.2} s ({:.1} simulations/s, {used} ensemble) -> {}",
                        rows.len(),
                        rows.len() as f64 / secs,
                        out.display()
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { out, sizes, backends, steps, scenario, sweep } => {
            let base = Scenario::load(&scenario, &[])?;
            std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, "creating", e))?;
            let mut rows = Vec::new();
            println!(
                "{:<4} {:<34} {:>9} {:>6} {:>10} {:>13} {:>10} {:>10} {:>5}",
                "", "adapter", "N", "steps", "steps/s", "agent-steps/s", "host B/ag", "gpu B/ag", "reps"
            );
            for name in &backends {
                let backend = match name.as_str() {
                    "cpu" => BackendChoice::Cpu,
                    "gpu" => BackendChoice::Gpu,
                    other => {
                        return Err(Error::BadOption {
                            option: "--backends",
                            message: format!("`{other}`: expected cpu or gpu"),
                        }
                        .into())
                    }
                };
                for &n in &sizes {
                    let r = match skinswarm::bench::measure(&base, n, backend, (steps / 3).max(2), steps) {
                        Ok(r) => r,
                        Err(e) => {
                            eprintln!("{name} at N = {n}: {e}");
                            continue;
                        }
                    };
                    println!(
                        "{:<4} {:<34} {:>9} {:>6} {:>10.2} {:>13.3e} {:>10.1} {:>10.1} {:>5}",
                        r.backend,
                        r.adapter,
                        r.n,
                        r.steps,
                        r.steps_per_s,
                        r.agent_steps_per_s,
                        r.host_bytes_per_agent,
                        r.gpu_bytes_per_agent,
                        r.reps
                    );
                    if !r.pass_ms.is_empty() {
                        let parts: Vec<String> = r.pass_ms.iter().map(|(p, ms)| format!("{p} {ms:.2}")).collect();
                        println!("     ms/step by pass: {}", parts.join(", "));
                    }
                    rows.push(r);
                    skinswarm::bench::write_csv(&rows, &out)?;
                }
            }
            if !sweep.is_empty() {
                // The sweep as one ensemble on each backend (one set of buffers).
                let sw = skinswarm::sweep::Sweep::load(std::path::Path::new(&sweep))?;
                for name in &backends {
                    let b = if name == "gpu" { BackendChoice::Gpu } else { BackendChoice::Cpu };
                    let t0 = std::time::Instant::now();
                    let (r, used) = match skinswarm::sweep::run_points_on(&sw.base, &sw.points, b) {
                        Ok(x) => x,
                        Err(e) => {
                            eprintln!("sweep on {name}: {e}");
                            continue;
                        }
                    };
                    let secs = t0.elapsed().as_secs_f64();
                    let agents: usize = sw.base.n_defense() + sw.base.n_threat();
                    println!(
                        "sweep {sweep} ({used} ensemble of {} members, {} agents): {secs:.2} s = {:.1} simulations/s, \
                         {:.3e} agent-steps/s",
                        r.len(),
                        r.len() * agents,
                        r.len() as f64 / secs,
                        (r.len() * agents) as f64 * sw.base.steps as f64 / secs
                    );
                    // The same runs one simulation at a time (a few), for the ratio.
                    let few = &sw.points[..sw.points.len().min(5)];
                    let t0 = std::time::Instant::now();
                    let mut done = 0;
                    for p in few {
                        if skinswarm::sweep::run_points_on(&sw.base, std::slice::from_ref(p), b).is_ok() {
                            done += 1;
                        }
                    }
                    let one_by_one = done as f64 / t0.elapsed().as_secs_f64();
                    println!(
                        "     one simulation at a time on {used}: {one_by_one:.1} simulations/s ({done} runs); \
                         ensemble / separate = {:.1}x",
                        r.len() as f64 / secs / one_by_one
                    );
                }
            }
            eprintln!("-> {}", out.join("bench.csv").display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Fit { fit, out, overlay, evaluations, backend, force, quiet } => {
            let mut f = skinswarm::fit::Fit::load(&fit, &overlay)?;
            if let Some(n) = evaluations {
                if n == 0 {
                    return Err(
                        Error::BadOption { option: "--evaluations", message: "must be at least 1".into() }.into()
                    );
                }
                f.file.budget.evaluations = n;
            }
            let out = out.unwrap_or_else(|| skinswarm::fit_out::default_out(&fit));
            skinswarm::run::prepare_out_dir(&out, force)?;
            let flag = interrupt_flag()?;
            let command: Vec<String> = std::env::args().collect();
            let r = skinswarm::fit_out::run_fit(&f, &out, backend, Some(flag), &command.join(" "), !quiet)?;
            eprintln!(
                "fit: {} evaluations in {:.1} s ({:?}); best loss {} -> {}",
                r.evaluations,
                r.secs,
                r.stop,
                r.best.as_ref().map_or("none".into(), |b| format!("{:.4} at evaluation {}", b.loss, b.index)),
                out.display()
            );
            if r.stop == skinswarm::fit::Stop::Interrupted {
                return Ok(ExitCode::from(130));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Reproduce { out, report, overlay, seeds, scenarios, backend } => {
            if !(1..=1000).contains(&seeds) {
                return Err(
                    Error::BadOption { option: "--seeds", message: format!("{seeds}: allowed 1..=1000") }.into()
                );
            }
            let report = report.unwrap_or_else(|| out.join("REPRODUCTION.md"));
            let overlay = (overlay != "none").then(|| PathBuf::from(&overlay));
            let flag = interrupt_flag()?;
            let t0 = std::time::Instant::now();
            let opts = skinswarm::reproduce::ReproduceOptions {
                scenarios,
                overlay,
                seeds,
                out: out.clone(),
                report: report.clone(),
                backend,
                interrupt: Some(flag),
            };
            if !skinswarm::reproduce::reproduce(&opts)? {
                eprintln!("reproduce: interrupted; nothing written");
                return Ok(ExitCode::from(130));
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
            let secs = skinswarm::figures::make_figures(&scenarios, &out, backend, size, force)?;
            eprintln!(
                "figures written to {} in {secs:.1} s (index: {})",
                out.display(),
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
        } => {
            let mut sets = set;
            if let Some(n) = scale {
                sets.push(format!("scale.agents={n}"));
            }
            if let Some(s) = &snapshots {
                let list: Vec<String> = s.iter().map(|x| x.to_string()).collect();
                sets.push(format!("output.snapshots=[{}]", list.join(",")));
            }
            let sc = load(&scenario, &overlay, &sets, seed, steps)?;
            if let Some(t) = threads {
                if t == 0 {
                    return Err(Error::BadOption { option: "--threads", message: "must be at least 1".into() }.into());
                }
                rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("starting the thread pool")?;
            }
            let out_dir = out.unwrap_or_else(|| PathBuf::from("output").join(&sc.name));
            let (width, height) = skinswarm::render::parse_size(&size)?;
            let frames_opt = match frames {
                Some(f) => Some(skinswarm::run::FrameOptions {
                    schedule: skinswarm::render::FrameSchedule::parse(&f, sc.steps)?,
                    width,
                    height,
                    gif,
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
            let flag = Arc::new(AtomicBool::new(false));
            {
                let flag = flag.clone();
                // A second Ctrl-C while stopping falls through to the default handler's exit.
                ctrlc::set_handler(move || {
                    if flag.swap(true, Ordering::SeqCst) {
                        std::process::exit(130);
                    }
                })
                .context("installing the Ctrl-C handler")?;
            }
            let opts = RunOptions {
                scenario_file: scenario.clone(),
                overlays: overlay.clone(),
                out_dir: out_dir.clone(),
                force,
                progress: !quiet,
                interrupt: Some(flag),
                backend,
                frames: frames_opt,
                plots,
            };
            let (engine, note) = Engine::new(&sc, backend)?;
            let on = match engine.adapter() {
                Some(a) => format!("the gpu backend ({a})"),
                None => "the cpu backend".to_string(),
            };
            let (status, summary) = run_engine_to_dir(&sc, &opts, engine, note)?;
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
                eprintln!(
                    "  interrupted: the files hold the {} steps completed (see run.json)",
                    summary.steps_completed
                );
                return Ok(ExitCode::from(130));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
