//! `skinswarm figures`: the paper's figures from the shipped scenarios.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use skinswarm::interrupt::Interrupt;
use skinswarm::run::BackendChoice;

use super::common::exit_for;

/// The arguments of `figures`.
#[derive(Args)]
pub struct FiguresArgs {
    /// Output directory.
    #[arg(long, default_value = "output/figures")]
    out: PathBuf,
    /// Directory of the scenario files [default: the built-in copies of the shipped ones].
    #[arg(long)]
    scenarios: Option<PathBuf>,
    /// Backend: `auto` (the default of every command): a hardware GPU if wgpu finds one, else the CPU; `cpu` is bit-for-bit reproducible on any machine; or `gpu`.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
    /// Frame size in pixels.
    #[arg(long, default_value = "560x420", value_name = "WxH")]
    size: String,
    /// Overwrite a non-empty output directory.
    #[arg(long)]
    force: bool,
    /// A parameter set (a partial scenario such as scenarios/overlays/paper_fit.toml) that
    /// every figure is drawn with; its keys apply after each scenario's and sweep's own, as
    /// `reproduce` applies the fitted set (repeatable, later files winning).
    #[arg(long = "overlay", value_name = "FILE")]
    overlay: Vec<PathBuf>,
}

/// Runs `figures`.
pub fn exec(a: FiguresArgs) -> anyhow::Result<ExitCode> {
    let FiguresArgs { out, scenarios, backend, size, force, overlay } = a;
    let size = skinswarm::render::parse_size(&size)?;
    let stop = Interrupt::install()?;
    let src = skinswarm::figures::Inputs::new(scenarios.as_deref(), &overlay)?;
    let r = skinswarm::figures::make_figures(&src, &out, backend, size, force, Some(&stop))?;
    if let Some(sig) = r.interrupted {
        eprintln!(
            "figures interrupted by {sig} after {:.1} s: the finished ones are in {} (see figures.json)",
            r.secs,
            out.display()
        );
        return Ok(exit_for(sig));
    }
    eprintln!("figures written to {} in {:.1} s (index: {})", out.display(), r.secs, out.join("index.md").display());
    Ok(ExitCode::SUCCESS)
}
