//! Helpers shared by the commands: loading a scenario with its notes and
//! warnings, checking `--threads`, the exit code of a signal.

use std::path::Path;
use std::process::ExitCode;

use skinswarm::interrupt::Signal;
use skinswarm::scenario::Overrides;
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

/// Loads a scenario with its overrides (flags and `--set`), printing the loader's notes.
pub fn load(path: &Path, overrides: &Overrides) -> Result<Scenario, Error> {
    let (sc, notes) = Scenario::load_with(path, overrides).map_err(|e| not_a_sweep(path, e))?;
    for n in notes {
        eprintln!("note: {n}");
    }
    Ok(sc)
}

/// A scenario error on a sweep file becomes a pointer to `skinswarm sweep`.
fn not_a_sweep(path: &Path, e: Error) -> Error {
    let is_sweep = skinswarm::infile::read_toml_text(path).is_ok_and(|t| skinswarm::sweep::looks_like_sweep(&t));
    match e {
        Error::Parse { .. } if is_sweep => Error::Parse {
            path: path.to_path_buf(),
            message: format!(
                "this is a sweep file (it has a sweep's axes: `delta_d`, `f_scale_factor`, `seeds`, or `angle`, \
                 `analysis`, `seeds`), not a scenario: run it with `skinswarm sweep {}` (`skinswarm validate` checks \
                 it too)",
                path.display()
            ),
        },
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
