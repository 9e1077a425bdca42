//! The shipped sweep files (`scenarios/sweep_*.toml`, built into the binary
//! with the scenarios, [`crate::shipped`]) loaded as sweeps, their base
//! scenarios taken from the shipped files too.

use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::scenario::{Overrides, Scenario};
use crate::shipped::{label, text, unknown, Source};
use crate::sweep::{is_fronts, AnySweep, FrontsSweep, Sweep};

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
pub fn load_sweep(src: &Source, overlays: &[PathBuf], sets: &[String]) -> Result<AnySweep> {
    match src {
        Source::File(p) => AnySweep::load_with(p, overlays, sets),
        Source::BuiltIn(n) if is_fronts(text(n).unwrap_or("")) => {
            Ok(AnySweep::Fronts(fronts_sweep_with(n, overlays, sets)?))
        }
        Source::BuiltIn(n) => Ok(AnySweep::Robustness(sweep_with(n, overlays, sets)?)),
    }
}
