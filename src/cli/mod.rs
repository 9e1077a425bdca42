//! The command line: the argument types of every subcommand and their
//! dispatch, one file per command. Binary-only; the work is in the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod adapters;
mod bench;
mod common;
mod figures;
mod fit;
mod reproduce;
mod run;
mod sweep;
mod sweep_merge;
mod validate;
mod verify;

/// Simulator of heterogeneous swarms that defend themselves (Ma et al., Symmetry 2025, 17(9), 1555).
#[derive(Parser)]
#[command(version, about)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    command: Command,
    /// Skip the memory pre-flight (the estimate of host and GPU memory checked
    /// against what is available before allocating).
    #[arg(long, global = true)]
    no_memory_check: bool,
}

/// The subcommands, in the order `--help` lists them.
#[derive(Subcommand)]
enum Command {
    /// Run a scenario and write metrics, summary, manifest and snapshots.
    Run(run::RunArgs),
    /// Regenerate the paper's figures from the shipped scenarios.
    Figures(figures::FiguresArgs),
    /// List the GPU adapters wgpu sees, with their limits.
    Adapters,
    /// The robustness sweep (figure 3): d_k shifts x F_scale factors x seeds.
    Sweep(sweep::SweepArgs),
    /// Throughput of each backend on the scaled barrier scenario; writes DIR/bench.csv.
    Bench(bench::BenchArgs),
    /// Merge the part files of a sharded sweep into sweep.csv, sweep_summary.csv and the plot.
    SweepMerge(sweep_merge::SweepMergeArgs),
    /// Run both backends from the same state and compare every pass's outputs.
    Verify(verify::VerifyArgs),
    /// Fit scenario keys to targets (a fit file: parameters, experiments, targets, budget);
    /// writes fit.csv, best.toml (an overlay), fit_convergence.png and fit.json.
    Fit(fit::FitArgs),
    /// Run every claim of the paper for the defaults and the fitted overlay; writes a report with figures.
    Reproduce(reproduce::ReproduceArgs),
    /// Check a scenario file and print the resolved scenario.
    Validate(validate::ValidateArgs),
}

/// Parses the command line and runs its command; the exit code is the command's.
pub fn dispatch() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    skinswarm::preflight::set_enabled(!cli.no_memory_check);
    match cli.command {
        Command::Run(a) => run::exec(a),
        Command::Figures(a) => figures::exec(a),
        Command::Adapters => adapters::exec(),
        Command::Sweep(a) => sweep::exec(a),
        Command::Bench(a) => bench::exec(a),
        Command::SweepMerge(a) => sweep_merge::exec(a),
        Command::Verify(a) => verify::exec(a),
        Command::Fit(a) => fit::exec(a),
        Command::Reproduce(a) => reproduce::exec(a),
        Command::Validate(a) => validate::exec(a),
    }
}
