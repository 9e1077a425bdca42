//! Helpers shared by the commands: loading a scenario with its notes and
//! warnings, checking `--threads`, the exit code of a signal.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use skinswarm::interrupt::Signal;
use skinswarm::scenario::Overrides;
use skinswarm::shipped::Source;
use skinswarm::{Error, Scenario};

/// `--threads` above this multiple of the available parallelism is refused.
const MAX_THREADS_PER_CORE: usize = 4;

/// Checks `--threads` (at least 1, at most [`MAX_THREADS_PER_CORE`] x the cores).
pub fn check_threads(t: usize) -> Result<(), Error> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let max = MAX_THREADS_PER_CORE * cores;
    if t == 0 || t > max {
        return Err(Error::BadOption {
            option: "--threads",
            message: format!(
                "{t} is out of range: allowed 1 to {max} ({MAX_THREADS_PER_CORE} x the {cores} cores available); \
                 leave it out to use every core"
            ),
        });
    }
    Ok(())
}

/// Prints the stability bounds `sc` breaks as warnings.
pub fn warn_stability(sc: &Scenario) {
    for w in skinswarm::guard::stability_warnings(sc) {
        eprintln!("warning: {w}");
    }
}

/// Loads the scenario an argument names (a file, or a shipped scenario by
/// name: [`skinswarm::shipped::resolve`]) with its overrides (flags and
/// `--set`), printing the loader's notes; returns the scenario and the label
/// of its source (the path, or `built-in:scenarios/NAME.toml`).
pub fn load(arg: &Path, overrides: &Overrides) -> Result<(Scenario, PathBuf), Error> {
    let src = skinswarm::shipped::resolve(arg);
    let (sc, notes) = skinswarm::shipped::load_scenario(&src, overrides).map_err(|e| not_a_sweep(&src, e))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok((sc, src.label()))
}

/// A scenario error on a sweep file becomes a pointer to `skinswarm sweep`;
/// a missing file names the shipped scenarios that work by name.
fn not_a_sweep(src: &Source, e: Error) -> Error {
    let path = src.label();
    let is_sweep = src.text().is_ok_and(|t| skinswarm::sweep::looks_like_sweep(&t));
    match e {
        Error::Parse { .. } if is_sweep => Error::Parse {
            path: path.clone(),
            message: format!(
                "this is a sweep file (it has a sweep's `[grid]`, `[points]` or `[sample]`, or the axes \
                 `delta_d`, `f_scale_factor`, `seeds`, or `angle`, `analysis`, `seeds`), not a scenario: run it with `skinswarm sweep {}` (`skinswarm validate` checks \
                 it too)",
                path.display()
            ),
        },
        // A bare name that is no file and no shipped one: say which names work.
        Error::Io { path: p, source, .. }
            if source.kind() == std::io::ErrorKind::NotFound && p.components().count() == 1 =>
        {
            Error::BadOption {
                option: "scenario",
                message: format!("{source}; {}", skinswarm::shipped::missing_hint(&p)),
            }
        }
        e => e,
    }
}

/// The exit code of a command stopped by `sig`.
pub fn exit_for(sig: Signal) -> ExitCode {
    ExitCode::from(sig.exit_code())
}

/// Only `--set` overrides.
pub fn sets(set: &[String]) -> Overrides {
    Overrides::from_set(set)
}
