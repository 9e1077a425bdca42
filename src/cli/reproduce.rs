//! `skinswarm reproduce`: every claim of the paper, for the defaults and the fitted overlay.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::{Interrupt, Signal};
use skinswarm::run::BackendChoice;
use skinswarm::Error;

use super::common::exit_for;

/// The arguments of `reproduce`.
#[derive(Args)]
pub struct ReproduceArgs {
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
    /// Replace the report and figures of an earlier run (a non-empty --out and an existing
    /// --report are refused otherwise); nothing else is removed.
    #[arg(long)]
    force: bool,
}

/// Runs `reproduce`.
pub fn exec(a: ReproduceArgs) -> anyhow::Result<ExitCode> {
    let ReproduceArgs { out, report, overlay, seeds, scenarios, backend, force } = a;
    if !(1..=1000).contains(&seeds) {
        return Err(Error::BadOption { option: "--seeds", message: format!("{seeds}: allowed 1..=1000") }.into());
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
        force,
        interrupt: Some(stop.clone()),
    };
    if !skinswarm::reproduce::reproduce(&opts)? {
        eprintln!("reproduce: interrupted; nothing written");
        return Ok(exit_for(stop.signal().unwrap_or(Signal::Int)));
    }
    eprintln!("reproduce: {:.1} s -> {}", t0.elapsed().as_secs_f64(), report.display());
    Ok(ExitCode::SUCCESS)
}
