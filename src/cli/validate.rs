//! `skinswarm validate`: checks a scenario (or sweep) file and prints what it resolves to.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use skinswarm::Error;

use super::common::{load, sets, warn_stability};

/// The arguments of `validate`.
#[derive(Args)]
pub struct ValidateArgs {
    /// Scenario file (TOML), or a shipped scenario by name (`barrier`): a file path wins.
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
    let src = skinswarm::shipped::resolve(&scenario);
    if src.text().is_ok_and(|t| skinswarm::sweep::looks_like_sweep(&t)) && set.is_empty() && !print {
        return validate_sweep(&src);
    }
    let (sc, label) = load(&scenario, &skinswarm::scenario::Overrides { overlays: overlay.clone(), ..sets(&set) })?;
    if print {
        print!("{}", toml::to_string(&sc).context("serializing the scenario")?);
    }
    eprintln!(
        "{}: valid ({} defense + {} threat agents, {} steps, {} model)",
        label.display(),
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
fn validate_sweep(src: &skinswarm::shipped::Source) -> anyhow::Result<ExitCode> {
    let label = src.label();
    let scenario = label.as_path();
    let sw = skinswarm::sweep::shipped::load_sweep(src, &[], &[]).map_err(|e| match e {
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
        src.arg()
    );
    Ok(ExitCode::SUCCESS)
}
