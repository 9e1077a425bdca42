//! The `skinswarm` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use skinswarm::run::{run_to_dir, RunOptions, RunStatus};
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
    },
    /// Check a scenario file and print the resolved scenario.
    Validate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Override any scenario key, as for `run`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the fully resolved scenario as TOML.
        #[arg(long)]
        print: bool,
    },
}

fn load(path: &std::path::Path, set: &[String], seed: Option<u64>, steps: Option<u32>) -> Result<Scenario, Error> {
    let mut all: Vec<String> = set.to_vec();
    if let Some(s) = seed {
        all.push(format!("seed={s}"));
    }
    let mut sc = Scenario::load(path, &all)?;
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

fn main() -> ExitCode {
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
        Command::Validate { scenario, set, print } => {
            let sc = load(&scenario, &set, None, None)?;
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
        Command::Run { scenario, out, seed, steps, set, snapshots, force, threads, quiet } => {
            let mut sets = set;
            if let Some(s) = &snapshots {
                let list: Vec<String> = s.iter().map(|x| x.to_string()).collect();
                sets.push(format!("output.snapshots=[{}]", list.join(",")));
            }
            let sc = load(&scenario, &sets, seed, steps)?;
            if let Some(t) = threads {
                if t == 0 {
                    return Err(Error::BadOption { option: "--threads", message: "must be at least 1".into() }.into());
                }
                rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("starting the thread pool")?;
            }
            let out_dir = out.unwrap_or_else(|| PathBuf::from("output").join(&sc.name));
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
                out_dir: out_dir.clone(),
                force,
                progress: !quiet,
                interrupt: Some(flag),
            };
            let (status, summary) = run_to_dir(&sc, &opts)?;
            let m = &summary.last;
            eprintln!(
                "{}: {} steps on the cpu backend in {:.2} s -> {}",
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
