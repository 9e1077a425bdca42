//! The shipped scenario files (`scenarios/*.toml`), built into the binary so
//! that `figures` and `bench` work from any directory: without a path they use
//! these copies, which are the files as they were when the binary was built.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::scenario::Scenario;
use crate::sweep::{FrontsSweep, Sweep};

/// Every shipped file: (file name, text).
pub const FILES: [(&str, &str); 11] = [
    ("barrier.toml", include_str!("../scenarios/barrier.toml")),
    ("fit_paper.toml", include_str!("../scenarios/fit_paper.toml")),
    ("layering.toml", include_str!("../scenarios/layering.toml")),
    ("scaling.toml", include_str!("../scenarios/scaling.toml")),
    ("sweep_fig3a.toml", include_str!("../scenarios/sweep_fig3a.toml")),
    ("sweep_fig3b.toml", include_str!("../scenarios/sweep_fig3b.toml")),
    ("sweep_fronts.toml", include_str!("../scenarios/sweep_fronts.toml")),
    ("sweep_robustness.toml", include_str!("../scenarios/sweep_robustness.toml")),
    ("threat_turn.toml", include_str!("../scenarios/threat_turn.toml")),
    ("traditional.toml", include_str!("../scenarios/traditional.toml")),
    ("two_fronts.toml", include_str!("../scenarios/two_fronts.toml")),
];

/// The text of the shipped file `name` (e.g. `barrier.toml`).
pub fn text(name: &str) -> Option<&'static str> {
    FILES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// How a built-in file is named in messages and manifests: `built-in:scenarios/NAME`.
pub fn label(name: &str) -> PathBuf {
    PathBuf::from(format!("built-in:scenarios/{name}"))
}

fn unknown(name: &str) -> Error {
    let names: Vec<&str> = FILES.iter().map(|(n, _)| *n).collect();
    Error::BadOption {
        option: "built-in scenario",
        message: format!("`{name}` is not a shipped file; the built-in ones are {}", names.join(", ")),
    }
}

/// The shipped scenario `name` with `overrides` applied.
pub fn scenario(name: &str, overrides: &[String]) -> Result<Scenario> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    Scenario::from_toml(t, &label(name), overrides)
}

/// The shipped sweep file `name`, its base scenario taken from the shipped files too.
pub fn sweep(name: &str) -> Result<Sweep> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    Sweep::from_toml(t, &label(name), |base: &Path, overrides: &[String]| {
        let base_name = base.to_string_lossy();
        Ok((scenario(&base_name, overrides)?, label(&base_name)))
    })
}

/// The shipped fronts sweep file `name`, its base scenario taken from the shipped files too.
pub fn fronts_sweep(name: &str) -> Result<FrontsSweep> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    FrontsSweep::from_toml(t, &label(name), |base: &Path, overrides: &[String]| {
        let base_name = base.to_string_lossy();
        Ok((scenario(&base_name, overrides)?, label(&base_name)))
    })
}
