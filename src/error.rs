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
    /// A key or value of a sweep file (or of its points file) is refused.
    #[error("{path}: key `{key}`: {message}")]
    SweepKey {
        /// The sweep file or points file, with the line (`sweep.toml:7`).
        path: PathBuf,
        /// The key as the file writes it (`defense.c1a[2][2]`), or the keys of a run.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// An input file is not a regular file, or too large to be one of its kind.
    #[error("{path}: {message}")]
    InputFile {
        /// The input file.
        path: PathBuf,
        /// What it is instead, and the limit.
        message: String,
    },
    /// The output directory holds files from an earlier run.
    #[error("output directory {0} is not empty; pass --force to overwrite it or --out to choose another")]
    OutputNotEmpty(PathBuf),
    /// A file in the output directory would be overwritten, and it is not one
    /// that skinswarm wrote there (or not any more as it wrote it).
    #[error("{path} would be overwritten, and {why}. skinswarm replaces only the files it wrote there (the ones the previous manifest lists, unchanged): move this file away or choose another --out")]
    NotOwned {
        /// The file in the way.
        path: PathBuf,
        /// Why it is not skinswarm's to replace.
        why: String,
    },
    /// A command-line option has a bad value.
    #[error("{option}: {message}")]
    BadOption {
        /// The option, e.g. `--snapshots`.
        option: &'static str,
        /// What is wrong, with the allowed range.
        message: String,
    },
    /// No GPU adapter could be found.
    #[error("no GPU adapter found{detail}. Install a Vulkan driver (on Debian/Ubuntu without a GPU: `apt-get install mesa-vulkan-drivers libvulkan1` for the lavapipe software adapter), check `skinswarm adapters`, or run with `--backend cpu`")]
    NoAdapter {
        /// What wgpu said, if anything.
        detail: String,
    },
    /// A WGSL shader or pipeline failed validation (a bug in skinswarm; please report it).
    #[error("GPU pass `{pass}` failed validation on adapter {adapter}: {message}. This is a bug in skinswarm; `--backend cpu` still works")]
    ShaderValidation {
        /// The pass (shader entry point).
        pass: String,
        /// The adapter's name.
        adapter: String,
        /// wgpu's message (with the WGSL source line where it has one).
        message: String,
    },
    /// The GPU ran out of memory.
    #[error("the GPU ran out of memory allocating {what} ({bytes} bytes) on {adapter}. Use fewer agents, close other GPU programs, or run with `--backend cpu`")]
    OutOfMemory {
        /// What was being allocated.
        what: String,
        /// Its size.
        bytes: u64,
        /// The adapter's name.
        adapter: String,
    },
    /// A buffer would exceed the adapter's limits (checked before allocating).
    #[error("{n} agents need {bytes} bytes for the `{what}` buffer, above this adapter's limit of {limit} bytes ({adapter}); at most {n_fit} agents fit. Use fewer agents or `--backend cpu`")]
    TooLarge {
        /// Which buffer.
        what: String,
        /// Agents requested.
        n: usize,
        /// Bytes needed.
        bytes: u64,
        /// The adapter's limit.
        limit: u64,
        /// Agents that would fit.
        n_fit: usize,
        /// The adapter's name.
        adapter: String,
    },
    /// The GPU device was lost (driver reset, GPU removed, timeout).
    #[error("the GPU device was lost ({reason}). Rerun; if it repeats, update the driver or use `--backend cpu`")]
    DeviceLost {
        /// wgpu's reason.
        reason: String,
    },
    /// The finite-state guard: an agent's position or velocity became
    /// infinite or NaN (the dynamics blew up); the run stops there.
    #[error(
        "after step {step}: {}agent {orig_id} ({}) has a non-finite {quantity} = {value} \
         ({count} agent(s) non-finite), so the run stops there. Likely cause: {cause}",
        member.as_ref().map_or(String::new(), |(m, name)| format!("ensemble member {m} ({name}): ")),
        class.map_or("threat".to_string(), |k| format!("defense, class {k}"))
    )]
    NonFinite {
        /// Steps taken when the state was found non-finite (0: the initial state).
        step: u32,
        /// In an ensemble, the member's index and scenario name.
        member: Option<(usize, String)>,
        /// The agent's original id (its index in the initial state of its simulation).
        orig_id: u32,
        /// Its defense class, `None` for a threat agent.
        class: Option<u32>,
        /// The offending component: `x`, `y`, `vx` or `vy`.
        quantity: &'static str,
        /// Its value (inf, -inf or NaN).
        value: f32,
        /// Agents of the simulation with a non-finite position or velocity.
        count: u32,
        /// What in the scenario most likely made it blow up, and what to change.
        cause: String,
    },
    /// The estimated memory of a simulation exceeds what is available now
    /// (the resource pre-flight).
    #[error(
        "{what}: {n} agents need an estimated {} of {memory} memory ({bytes_per_agent} bytes per agent), \
         but only {} is available ({source_of_limit}); at most {n_fit} agents fit. Use fewer agents, \
         or pass --no-memory-check to try anyway",
        human_bytes(*needed),
        human_bytes(*available)
    )]
    NotEnoughMemory {
        /// What was being started (`run`, `bench cpu at N = ...`, ...).
        what: String,
        /// `host` or `GPU`.
        memory: &'static str,
        /// Agents requested (all members).
        n: usize,
        /// Estimated bytes needed.
        needed: u64,
        /// Bytes available.
        available: u64,
        /// Where `available` comes from (`MemAvailable in /proc/meminfo`, the adapter's limit).
        source_of_limit: String,
        /// The estimate's bytes per agent.
        bytes_per_agent: u64,
        /// Agents that would fit.
        n_fit: usize,
    },
    /// `sweep-merge` refused the part files of a directory.
    #[error("sweep-merge: {path}: {problem}")]
    SweepMerge {
        /// The part file (or the directory, for a missing part).
        path: PathBuf,
        /// What is wrong and what to do.
        problem: String,
    },
    /// A signal handler could not be installed.
    #[error("installing the {signal} handler failed: {message}")]
    Signal {
        /// The signal (`SIGINT`, `SIGTERM`).
        signal: &'static str,
        /// The operating system's message.
        message: String,
    },
    /// Any other error reported by wgpu.
    #[error("GPU error during {during}: {message}")]
    Gpu {
        /// What was being done.
        during: String,
        /// wgpu's message.
        message: String,
    },
    /// A checkpoint cannot be used to resume a run.
    #[error("{path}: cannot resume from this checkpoint: {message}")]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong, and what to do.
        message: String,
    },
    /// Another command holds the output directory's lock.
    #[error("output directory {dir} is in use by {holder}; wait for it to end or choose another --out")]
    Locked {
        /// The output directory.
        dir: PathBuf,
        /// Who holds it (`skinswarm (pid N)`).
        holder: String,
    },
    /// An error followed by others (a run whose files failed in several places).
    #[error("{first}; also: {also}")]
    Several {
        /// The first error.
        first: Box<Error>,
        /// The others, each naming its file.
        also: String,
    },
    /// skinswarm itself failed (a panic caught at the edge of a run): a bug.
    #[error("internal error (a bug in skinswarm, please report it): {message}")]
    Internal {
        /// The panic's message.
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

/// `1.23 GB`-style sizes (powers of 1000).
pub fn human_bytes(b: u64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut x = b as f64;
    let mut u = 0;
    while x >= 1000.0 && u + 1 < units.len() {
        x /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{x:.2} {}", units[u])
    }
}
