//! Typed errors of the library, with messages a user can act on.

use std::path::PathBuf;

/// Everything that can go wrong when loading a scenario or running it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {action} failed: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done ("reading", "writing", ...).
        action: &'static str,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The scenario file is not valid TOML, has an unknown key or a value of the wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// The scenario file.
        path: PathBuf,
        /// The parser's message (with line and column where it has them).
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("{path}: key `{key}` = {value} is out of range: allowed {allowed}")]
    Invalid {
        /// The scenario file (or `--set` for a command-line override).
        path: PathBuf,
        /// Dotted key, with an index for arrays (`defense.safety_radius[1]`).
        key: String,
        /// The rejected value as written.
        value: String,
        /// The allowed range or set.
        allowed: String,
    },
    /// A `--set key=value` override could not be applied.
    #[error("--set {arg}: {message}")]
    Override {
        /// The override as given.
        arg: String,
        /// What is wrong with it.
        message: String,
    },
    /// The output directory holds files from an earlier run.
    #[error("output directory {0} is not empty; pass --force to overwrite it or --out to choose another")]
    OutputNotEmpty(PathBuf),
    /// A command-line option has a bad value.
    #[error("{option}: {message}")]
    BadOption {
        /// The option, e.g. `--snapshots`.
        option: &'static str,
        /// What is wrong, with the allowed range.
        message: String,
    },
}

impl Error {
    /// Wraps an I/O error with the path and the action that failed.
    pub fn io(path: impl Into<PathBuf>, action: &'static str, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), action, source }
    }
}

/// Result alias of the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;
