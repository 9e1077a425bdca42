//! `skinswarm fit`: scenario keys fitted to targets, with the fit's files.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::{Interrupt, Signal};
use skinswarm::run::BackendChoice;
use skinswarm::Error;

use super::common::exit_for;

/// The arguments of `fit`.
#[derive(Args)]
pub struct FitArgs {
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
    /// Backend: `auto` (the default of every command): a hardware GPU if wgpu finds one, else the CPU; `cpu` is bit-for-bit reproducible on any machine; or `gpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    force: bool,
    /// No line per evaluation.
    #[arg(long, short)]
    quiet: bool,
    /// Instead of fitting: from this calibrated overlay, search for every claim of the
    /// report it misses, each claim alone, within the fit's bounds (`[reach]` budget per
    /// claim); writes reach.csv and reach.json [default out: output/fit-<stem>-reach/].
    #[arg(long, value_name = "OVERLAY")]
    reach: Option<PathBuf>,
}

/// Runs `fit` to its budget (or a signal) and writes its files.
pub fn exec(a: FitArgs) -> anyhow::Result<ExitCode> {
    let FitArgs { fit, out, overlay, evaluations, backend, force, quiet, reach } = a;
    let mut f = skinswarm::fit::Fit::load(&fit, &overlay)?;
    if let Some(from) = reach {
        if let Some(n) = evaluations {
            f.file.reach =
                Some(skinswarm::fit::ReachSpec { evaluations: n.max(1), ..f.file.reach.unwrap_or_default() });
        }
        let out = out.unwrap_or_else(|| {
            let d = skinswarm::fit_out::default_out(&fit);
            d.with_file_name(format!("{}-reach", d.file_name().map_or("fit".into(), |n| n.to_string_lossy())))
        });
        let mut inputs = vec![fit.clone(), from.clone()];
        inputs.extend(overlay.iter().cloned());
        let plan = skinswarm::outdir::Plan::new("reach.json", skinswarm::reach::OUTPUTS, &inputs);
        let _lock = skinswarm::outdir::prepare(&out, force, &plan)?;
        let stop = Interrupt::install()?;
        let r = skinswarm::reach::run_reach(&f, &from, &out, backend, Some(stop.clone()), !quiet)?;
        let met = r.rows.iter().filter(|x| x.met).count();
        eprintln!(
            "fit --reach: {} claims missed by {}; {} searched, {met} met, {} not reached; {} evaluations in {:.1} s -> {}",
            r.missed,
            from.display(),
            r.rows.len(),
            r.rows.len() - met,
            r.evaluations,
            r.secs,
            out.join("reach.csv").display()
        );
        if r.interrupted {
            return Ok(exit_for(stop.signal().unwrap_or(Signal::Int)));
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(n) = evaluations {
        if n == 0 {
            return Err(Error::BadOption { option: "--evaluations", message: "must be at least 1".into() }.into());
        }
        f.file.budget.evaluations = n;
    }
    let out = out.unwrap_or_else(|| skinswarm::fit_out::default_out(&fit));
    let mut inputs = vec![fit.clone()];
    inputs.extend(overlay.iter().cloned());
    let plan = skinswarm::outdir::Plan::new("fit.json", skinswarm::fit_out::OUTPUTS, &inputs);
    let _lock = skinswarm::outdir::prepare(&out, force, &plan)?;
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
