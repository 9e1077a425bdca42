//! `skinswarm validate`: checks a scenario (or sweep) file and prints what it resolves to.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use skinswarm::sweep::AnySweep;
use skinswarm::Error;

use super::common::{load, sets, warn_stability};

/// The arguments of `validate`.
#[derive(Args)]
pub struct ValidateArgs {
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
}

/// Runs `validate`.
pub fn exec(a: ValidateArgs) -> anyhow::Result<ExitCode> {
    let ValidateArgs { scenario, overlay, set, print } = a;
    let text = skinswarm::infile::read_toml_text(&scenario)?;
    if skinswarm::sweep::looks_like_sweep(&text) && set.is_empty() && !print {
        return validate_sweep(&scenario);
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

/// A sweep file: loads it (and its base scenario) and says how to run it.
fn validate_sweep(scenario: &Path) -> anyhow::Result<ExitCode> {
    let sw = AnySweep::load_with(scenario, &[], &[]).map_err(|e| match e {
        // The sweep's base scenario is another file: say which sweep asked for it.
        e @ (Error::Io { .. } | Error::Parse { .. } | Error::Invalid { .. }) => {
            Error::Parse { path: scenario.to_path_buf(), message: format!("in the sweep's base scenario: {e}") }
        }
        e => e,
    })?;
    eprintln!(
        "{}: a valid sweep file ({} runs of {}, {} steps each); run it with `skinswarm sweep {}`",
        scenario.display(),
        sw.runs(),
        sw.base().name,
        sw.base().steps,
        scenario.display()
    );
    Ok(ExitCode::SUCCESS)
}
