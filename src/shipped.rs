//! The shipped scenario files (`scenarios/*.toml`), built into the binary so
//! that the commands work from any directory: `figures` and `bench` use these
//! copies without a path, and a scenario or sweep argument that names no file
//! on disk but a shipped one (`barrier`, `barrier.toml`) takes the built-in
//! copy ([`resolve`]). They are the files as they were when the binary was built.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::scenario::{Overrides, Scenario};

/// Every shipped file: (file name, text).
pub const FILES: [(&str, &str); 21] = [
    ("barrier.toml", include_str!("../scenarios/barrier.toml")),
    ("barrier_3d.toml", include_str!("../scenarios/barrier_3d.toml")),
    ("barrier_large.toml", include_str!("../scenarios/barrier_large.toml")),
    ("fit_paper.toml", include_str!("../scenarios/fit_paper.toml")),
    ("layering.toml", include_str!("../scenarios/layering.toml")),
    ("layering_3d.toml", include_str!("../scenarios/layering_3d.toml")),
    ("lossy_network.toml", include_str!("../scenarios/lossy_network.toml")),
    ("noisy_sensing.toml", include_str!("../scenarios/noisy_sensing.toml")),
    ("obstacles.toml", include_str!("../scenarios/obstacles.toml")),
    ("obstacles_3d.toml", include_str!("../scenarios/obstacles_3d.toml")),
    ("scaling.toml", include_str!("../scenarios/scaling.toml")),
    ("scaling_3d.toml", include_str!("../scenarios/scaling_3d.toml")),
    ("sweep_fig3a.toml", include_str!("../scenarios/sweep_fig3a.toml")),
    ("sweep_fig3b.toml", include_str!("../scenarios/sweep_fig3b.toml")),
    ("sweep_fronts.toml", include_str!("../scenarios/sweep_fronts.toml")),
    ("sweep_network.toml", include_str!("../scenarios/sweep_network.toml")),
    ("sweep_robustness.toml", include_str!("../scenarios/sweep_robustness.toml")),
    ("threat_turn.toml", include_str!("../scenarios/threat_turn.toml")),
    ("traditional.toml", include_str!("../scenarios/traditional.toml")),
    ("two_fronts.toml", include_str!("../scenarios/two_fronts.toml")),
    ("two_fronts_3d.toml", include_str!("../scenarios/two_fronts_3d.toml")),
];

/// The text of the shipped file `name` (e.g. `barrier.toml`).
pub fn text(name: &str) -> Option<&'static str> {
    FILES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// How a built-in file is named in messages and manifests: `built-in:scenarios/NAME`.
pub fn label(name: &str) -> PathBuf {
    PathBuf::from(format!("built-in:scenarios/{name}"))
}

/// The error for `name`, which is no shipped file (naming the ones there are).
pub(crate) fn unknown(name: &str) -> Error {
    let names: Vec<&str> = FILES.iter().map(|(n, _)| *n).collect();
    Error::BadOption {
        option: "built-in scenario",
        message: format!("`{name}` is not a shipped file; the built-in ones are {}", names.join(", ")),
    }
}

/// Where a scenario (or sweep) argument points.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A file on disk (the argument as given).
    File(PathBuf),
    /// A shipped file by name: its file name (`barrier.toml`).
    BuiltIn(&'static str),
}

impl Source {
    /// How the source is named in messages and manifests: the path, or `built-in:scenarios/NAME`.
    pub fn label(&self) -> PathBuf {
        match self {
            Source::File(p) => p.clone(),
            Source::BuiltIn(n) => label(n),
        }
    }

    /// How a command line names it again: the path, or the bare name (`barrier`).
    pub fn arg(&self) -> String {
        match self {
            Source::File(p) => p.display().to_string(),
            Source::BuiltIn(n) => n.trim_end_matches(".toml").to_string(),
        }
    }

    /// The text of the file (read from disk, or the built-in copy).
    pub fn text(&self) -> Result<String> {
        match self {
            Source::File(p) => crate::infile::read_toml_text(p),
            Source::BuiltIn(n) => Ok(text(n).expect("a built-in name").to_string()),
        }
    }
}

/// The rule for a scenario argument: a path that exists on disk is that file
/// (a file path always wins); otherwise a bare name (no directory part) of a
/// shipped file, with or without `.toml` (`barrier`, `sweep_robustness.toml`),
/// is the built-in copy; anything else stays a path (and reading it fails,
/// naming it; [`missing_hint`] says what the built-in names are).
pub fn resolve(arg: &Path) -> Source {
    if arg.exists() || arg.components().count() != 1 {
        return Source::File(arg.to_path_buf());
    }
    let name = arg.to_string_lossy();
    let with_ext = if name.ends_with(".toml") { name.to_string() } else { format!("{name}.toml") };
    match FILES.iter().find(|(n, _)| *n == with_ext) {
        Some((n, _)) => Source::BuiltIn(n),
        None => Source::File(arg.to_path_buf()),
    }
}

/// The names a scenario argument may take for a built-in file, for a hint.
pub fn names() -> String {
    FILES.iter().map(|(n, _)| n.trim_end_matches(".toml")).collect::<Vec<_>>().join(", ")
}

/// A hint for an argument that named no file: the shipped names that work from any directory.
pub fn missing_hint(arg: &Path) -> String {
    format!(
        "no file `{}` here, and no shipped scenario of that name; the shipped scenarios and sweeps work by name \
         from any directory: {}",
        arg.display(),
        names()
    )
}

/// The scenario at `src` with `overrides` (overlays, `--set`, flags); returns the loader's notes too.
pub fn load_scenario(src: &Source, overrides: &Overrides) -> Result<(Scenario, Vec<String>)> {
    match src {
        Source::File(p) => Scenario::load_with(p, overrides),
        Source::BuiltIn(n) => Scenario::from_toml_overlaid(text(n).expect("a built-in name"), &label(n), overrides),
    }
}

/// The shipped scenario `name` with `overrides` applied.
pub fn scenario(name: &str, overrides: &[String]) -> Result<Scenario> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    Scenario::from_toml(t, &label(name), overrides)
}
