//! `skinswarm bench`: throughput of each backend at each size, then of the sweep.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::Interrupt;

use super::common::exit_for;

/// The arguments of `bench`.
#[derive(Args)]
pub struct BenchArgs {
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
    /// Skins of the CPU's neighbour lists to measure each size at (`grid.skin`; 0: no lists)
    /// [default: the scenario's].
    #[arg(long, value_delimiter = ',')]
    skins: Vec<f32>,
    /// Overwrite a non-empty output directory (removing only the bench.csv, passes.csv and bench.json
    /// that an earlier bench.json lists as written by skinswarm, unchanged).
    #[arg(long)]
    force: bool,
}

/// Runs `bench`; stops within a step on SIGINT or SIGTERM, `bench.csv`
/// holding the finished measurements; a skipped size makes it `partial`.
pub fn exec(a: BenchArgs) -> anyhow::Result<ExitCode> {
    let inputs = skinswarm::bench_run::Inputs::resolve(
        &a.sizes,
        &a.backends,
        a.steps,
        a.scenario.as_deref(),
        a.sweep.as_deref(),
    )?
    .with_skins(&a.skins)?;
    let out = &skinswarm::outdir::normalize(&a.out)?;
    let read: Vec<PathBuf> =
        a.scenario.iter().cloned().chain(a.sweep.iter().filter(|s| !s.is_empty()).map(PathBuf::from)).collect();
    let plan = skinswarm::outdir::Plan::new("bench.json", skinswarm::bench_run::OUTPUTS, &read);
    let _lock = skinswarm::outdir::prepare(out, a.force, &plan)?;
    let stop = Interrupt::install()?;
    let (signal, m) = skinswarm::bench_run::bench_to_dir(out, &inputs, &stop)?;
    eprintln!("-> {}", out.join("bench.csv").display());
    if let Some(sig) = signal {
        eprintln!("bench interrupted by {sig}: bench.csv holds the {} finished measurements", m.done.len());
        return Ok(exit_for(sig));
    }
    if !m.skipped.is_empty() {
        eprintln!(
            "bench partial: {} measured, {} skipped (bench.json lists them with the reason): {}",
            m.done.len(),
            m.skipped.len(),
            m.skipped.join("; ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
