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
    /// Backend: `auto` (the default of every command): a hardware GPU if wgpu finds one, else the CPU; `cpu` is bit-for-bit reproducible on any machine; or `gpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// The fit file whose `[claims]` give each claim its role (target, constraint, held out);
    /// `none` for no roles [default: scenarios/fit_paper.toml where it exists].
    #[arg(long, value_name = "FILE")]
    fit: Option<String>,
    /// The `reach.csv` of `skinswarm fit --reach` for the column `best reachable`; `none` for
    /// no column values [default: scenarios/overlays/paper_reach.csv where it exists].
    #[arg(long, value_name = "FILE")]
    reach: Option<String>,
    /// Replace the report and figures of an earlier run (a non-empty --out and an existing
    /// --report are refused otherwise); nothing else is removed.
    #[arg(long)]
    force: bool,
}

/// An optional input: `none` is none, a given path must exist (it is checked when read),
/// and with nothing given the default is used where it exists.
fn optional_input(given: Option<String>, default: &str) -> Option<PathBuf> {
    match given.as_deref() {
        Some("none") => None,
        Some(p) => Some(PathBuf::from(p)),
        None => Some(PathBuf::from(default)).filter(|p| p.is_file()),
    }
}

/// Runs `reproduce`.
pub fn exec(a: ReproduceArgs) -> anyhow::Result<ExitCode> {
    let ReproduceArgs { out, report, overlay, seeds, scenarios, backend, fit, reach, force } = a;
    if !(1..=1000).contains(&seeds) {
        return Err(Error::BadOption { option: "--seeds", message: format!("{seeds}: allowed 1..=1000") }.into());
    }
    let report = report.unwrap_or_else(|| out.join("REPRODUCTION.md"));
    let overlay = (overlay != "none").then(|| PathBuf::from(&overlay));
    check_inputs(&scenarios, overlay.as_deref())?;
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
        fit: optional_input(fit, "scenarios/fit_paper.toml"),
        reach: optional_input(reach, "scenarios/overlays/paper_reach.csv"),
    };
    if !skinswarm::reproduce::reproduce(&opts)? {
        eprintln!("reproduce: interrupted; nothing written");
        return Ok(exit_for(stop.signal().unwrap_or(Signal::Int)));
    }
    eprintln!("reproduce: {:.1} s -> {}", t0.elapsed().as_secs_f64(), report.display());
    Ok(ExitCode::SUCCESS)
}

/// `reproduce` reads the checkout's scenarios and overlay: outside it, say where they come from.
fn check_inputs(scenarios: &std::path::Path, overlay: Option<&std::path::Path>) -> Result<(), Error> {
    let hint = "`reproduce` runs the claims from the shipped scenario files and the fitted overlay of \
                the repository (its scenarios/ and scenarios/overlays/paper_fit.toml): run it from the \
                repository's root, or give --scenarios DIR (a copy of scenarios/) and --overlay FILE \
                (or --overlay none for the defaults alone)";
    if !scenarios.join("sweep_robustness.toml").is_file() {
        return Err(Error::BadOption {
            option: "--scenarios",
            message: format!("no {} here; {hint}", scenarios.join("sweep_robustness.toml").display()),
        });
    }
    if let Some(o) = overlay {
        if std::fs::metadata(o).is_err() {
            return Err(Error::BadOption { option: "--overlay", message: format!("no file {}; {hint}", o.display()) });
        }
        // A FIFO or a device is refused naming what it is (read later, it would block or never end).
        skinswarm::infile::check_regular(o, skinswarm::infile::TOML_MAX_BYTES)?;
    }
    Ok(())
}
