//! Stopping long commands cleanly on SIGINT (Ctrl-C) and SIGTERM.
//!
//! [`Interrupt::install`] (once, in `main`) registers handlers for both
//! signals that only record which one came; the long loops of the library
//! (the step loop of `run` and of an ensemble, `verify` between steps, `bench`
//! between measurements, `figures` between runs) poll an [`Interrupt`] and
//! stop at the next boundary with complete files. A second signal while
//! stopping ends the process at once with the exit code of the signal that
//! arrived second (130 for SIGINT, 143 for SIGTERM).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A signal that asks a long command to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Signal {
    /// SIGINT (Ctrl-C).
    #[serde(rename = "SIGINT")]
    Int,
    /// SIGTERM (`kill`, a batch scheduler's time limit).
    #[serde(rename = "SIGTERM")]
    Term,
}

impl Signal {
    /// The conventional exit code of a process ended by this signal (128 + its number).
    pub fn exit_code(self) -> u8 {
        match self {
            Signal::Int => 130,
            Signal::Term => 143,
        }
    }

    /// `"SIGINT"` or `"SIGTERM"`.
    pub fn name(self) -> &'static str {
        match self {
            Signal::Int => "SIGINT",
            Signal::Term => "SIGTERM",
        }
    }

    fn code(self) -> usize {
        match self {
            Signal::Int => 1,
            Signal::Term => 2,
        }
    }

    fn from_code(c: usize) -> Option<Signal> {
        match c {
            1 => Some(Signal::Int),
            2 => Some(Signal::Term),
            _ => None,
        }
    }
}

impl std::fmt::Display for Signal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A shared stop request: set by a signal handler (or by [`Interrupt::trigger`]),
/// polled by the long loops. Cloning shares the request. The default one is
/// never set unless triggered.
#[derive(Clone, Debug, Default)]
pub struct Interrupt {
    /// Set once a stop was requested (read by the second signal's handler to exit at once).
    stop: Arc<AtomicBool>,
    /// Which signal asked first (0: none yet).
    which: Arc<AtomicUsize>,
}

impl Interrupt {
    /// A request that nothing sets except [`Interrupt::trigger`].
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers the SIGINT and SIGTERM handlers and returns the request they
    /// set. Call once per process: each call adds handlers.
    pub fn install() -> Result<Self> {
        let me = Self::new();
        let consts = [(signal_hook::consts::SIGINT, Signal::Int), (signal_hook::consts::SIGTERM, Signal::Term)];
        for (sig, s) in consts {
            let fail = |e: std::io::Error| Error::Signal { signal: s.name(), message: e.to_string() };
            // Handlers run in the order registered: a second signal (the flag is
            // already set) exits before anything else happens; the first records
            // which signal came, then sets the flag the loops poll.
            signal_hook::flag::register_conditional_shutdown(sig, s.exit_code().into(), me.stop.clone())
                .map_err(fail)?;
            // A second signal exits in the handler above before reaching this
            // store, so `which` keeps the first signal's name.
            signal_hook::flag::register_usize(sig, me.which.clone(), s.code()).map_err(fail)?;
            signal_hook::flag::register(sig, me.stop.clone()).map_err(fail)?;
        }
        Ok(me)
    }

    /// Requests a stop as if `signal` had arrived (tests, embedding programs).
    pub fn trigger(&self, signal: Signal) {
        let _ = self.which.compare_exchange(0, signal.code(), Ordering::SeqCst, Ordering::SeqCst);
        self.stop.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was requested.
    pub fn is_set(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// The signal that asked to stop, if one did.
    pub fn signal(&self) -> Option<Signal> {
        if !self.is_set() {
            return None;
        }
        Signal::from_code(self.which.load(Ordering::SeqCst)).or(Some(Signal::Int))
    }
}

/// `Some(signal)` when `interrupt` is given and set.
pub fn requested(interrupt: Option<&Interrupt>) -> Option<Signal> {
    interrupt.and_then(Interrupt::signal)
}

/// `bench.json` and `figures.json`: how a command without per-run manifests
/// ended, and what it finished.
#[derive(Clone, Debug, Serialize)]
pub struct CommandManifest {
    /// The command (`bench`, `figures`).
    pub command: &'static str,
    /// `running`, then `completed`, `interrupted` or `failed`.
    pub status: crate::run::RunStatus,
    /// The signal that interrupted it (null otherwise).
    pub signal: Option<Signal>,
    /// The error that failed it (null otherwise).
    pub error: Option<String>,
    /// What it finished, in order (measurements, figures).
    pub done: Vec<String>,
    /// What it skipped, each with the reason (bench: a size that does not fit memory).
    pub skipped: Vec<String>,
    /// skinswarm's version.
    pub crate_version: &'static str,
    /// The git commit skinswarm was built from.
    pub git_commit: &'static str,
    /// When it started (RFC 3339, UTC).
    pub start_time: String,
    /// When it ended (null while running).
    pub end_time: Option<String>,
    /// The files it wrote, with their digests (while running: the ones it may write, null):
    /// what its `--force` may remove ([`crate::ledger`]).
    pub files: crate::ledger::Ledger,
}

fn now() -> String {
    let s = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
    crate::output::rfc3339(s)
}

impl CommandManifest {
    /// A manifest of `command` saying `running`.
    pub fn start(command: &'static str) -> Self {
        CommandManifest {
            command,
            status: crate::run::RunStatus::Running,
            signal: None,
            error: None,
            done: Vec::new(),
            skipped: Vec::new(),
            crate_version: env!("CARGO_PKG_VERSION"),
            git_commit: env!("SKINSWARM_GIT_COMMIT"),
            start_time: now(),
            end_time: None,
            files: Default::default(),
        }
    }

    /// Records the end: failed with `error`, else interrupted by `signal`, else
    /// partial when something was skipped, else completed.
    pub fn end(&mut self, signal: Option<Signal>, error: Option<&Error>) {
        use crate::run::RunStatus;
        self.status = match (error, signal) {
            (Some(_), _) => RunStatus::Failed,
            (None, Some(_)) => RunStatus::Interrupted,
            (None, None) if !self.skipped.is_empty() => RunStatus::Partial,
            (None, None) => RunStatus::Completed,
        };
        self.signal = signal;
        self.error = error.map(|e| e.to_string());
        self.end_time = Some(now());
    }

    /// Writes the manifest to `path` (atomically).
    pub fn write(&self, path: &std::path::Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("manifest serializes");
        crate::output::write_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_signal_is_remembered() {
        let i = Interrupt::new();
        assert_eq!(i.signal(), None);
        let shared = i.clone();
        shared.trigger(Signal::Term);
        i.trigger(Signal::Int);
        assert!(i.is_set());
        assert_eq!(i.signal(), Some(Signal::Term));
        assert_eq!(Signal::Term.exit_code(), 143);
        assert_eq!(Signal::Int.exit_code(), 130);
    }
}
