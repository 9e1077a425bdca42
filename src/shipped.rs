//! The shipped scenario files (`scenarios/*.toml`), built into the binary so
//! that the commands work from any directory: `figures` and `bench` use these
//! copies without a path, and a scenario or sweep argument that names no file
//! on disk but a shipped one (`barrier`, `barrier.toml`) takes the built-in
//! copy ([`resolve`]). They are the files as they were when the binary was built.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::scenario::{Overrides, Scenario};
use crate::sweep::{FrontsSweep, Sweep};

/// Every shipped file: (file name, text).
pub const FILES: [(&str, &str); 12] = [
    ("barrier.toml", include_str!("../scenarios/barrier.toml")),
    ("barrier_large.toml", include_str!("../scenarios/barrier_large.toml")),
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

/// The shipped sweep file `name`, its base scenario taken from the shipped files too.
pub fn sweep(name: &str) -> Result<Sweep> {
    sweep_with(name, &[], &[])
}

/// The shipped fronts sweep file `name`, its base scenario taken from the shipped files too.
pub fn fronts_sweep(name: &str) -> Result<FrontsSweep> {
    fronts_sweep_with(name, &[], &[])
}

/// The built-in base scenario `base` of a sweep, with the sweep's `overrides` over `overlays`.
fn sweep_base(base: &Path, overlays: &[PathBuf], overrides: &[String]) -> Result<(Scenario, PathBuf)> {
    let base_name = base.to_string_lossy();
    let t = text(&base_name).ok_or_else(|| unknown(&base_name))?;
    let ov = Overrides { overlays: overlays.to_vec(), ..Overrides::from_set(overrides) };
    Ok((Scenario::from_toml_overlaid(t, &label(&base_name), &ov)?.0, label(&base_name)))
}

/// [`sweep`] with `overlays` merged over its base scenario and `extra` overrides after the sweep's own.
pub fn sweep_with(name: &str, overlays: &[PathBuf], extra: &[String]) -> Result<Sweep> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    Sweep::from_toml(t, &label(name), |base: &Path, o: &[String]| sweep_base(base, overlays, &[o, extra].concat()))
}

/// [`fronts_sweep`] with `overlays` merged over its base scenario and `extra` overrides after the sweep's own.
pub fn fronts_sweep_with(name: &str, overlays: &[PathBuf], extra: &[String]) -> Result<FrontsSweep> {
    let t = text(name).ok_or_else(|| unknown(name))?;
    FrontsSweep::from_toml(t, &label(name), |base: &Path, o: &[String]| {
        sweep_base(base, overlays, &[o, extra].concat())
    })
}

/// The sweep at `src`, of any kind, with `overlays` merged over its base scenario and
/// `sets` (`--set`) applied after the sweep's own overrides.
pub fn load_sweep(src: &Source, overlays: &[PathBuf], sets: &[String]) -> Result<crate::sweep::AnySweep> {
    match src {
        Source::File(p) => crate::sweep::AnySweep::load_with(p, overlays, sets),
        Source::BuiltIn(n) if crate::sweep::is_fronts(text(n).unwrap_or("")) => {
            Ok(crate::sweep::AnySweep::Fronts(fronts_sweep_with(n, overlays, sets)?))
        }
        Source::BuiltIn(n) => Ok(crate::sweep::AnySweep::Robustness(sweep_with(n, overlays, sets)?)),
    }
}
