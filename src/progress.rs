//! What a long command tells the user while it works: one progress bar at a
//! time on a terminal (nothing in a pipe or a file), and notes said once per
//! process however many runs a command makes.
//!
//! Every command that can take more than a second (run, figures, sweep,
//! reproduce, fit, bench) draws its bar through [`Progress`]; a bar started
//! while another is shown stays hidden, so a command that runs other
//! commands' work (figures runs scenarios and sweeps) shows its own bar only.

use std::collections::HashSet;
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Whether a bar is drawn now (the outermost one).
static SHOWN: AtomicBool = AtomicBool::new(false);

/// Whether bars are turned off for the whole process (`--quiet`).
static QUIET: AtomicBool = AtomicBool::new(false);

/// The notes said so far.
static SAID: Mutex<Option<HashSet<String>>> = Mutex::new(None);

/// Turns every progress bar of this process off (`--quiet`) or back on.
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether bars can be drawn: stderr is a terminal and `--quiet` was not given.
pub fn drawable() -> bool {
    !QUIET.load(Ordering::Relaxed) && std::io::stderr().is_terminal()
}

/// Prints `prefix: line` on stderr unless this process printed the same line before
/// (a command that starts several engines says which backend runs them once).
pub fn note_once(prefix: &str, line: &str) {
    let mut said = SAID.lock().unwrap_or_else(|p| p.into_inner());
    if said.get_or_insert_with(HashSet::new).insert(format!("{prefix}: {line}")) {
        eprintln!("{prefix}: {line}");
    }
}

/// A progress bar on stderr: drawn only on a terminal, only when no other bar
/// is drawn, never with `--quiet`; cleared when dropped.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    /// A bar of `len` units (`unit`: "steps", "runs", "figures", ...) labelled `msg`.
    pub fn new(len: u64, unit: &str, msg: &str) -> Self {
        Self::maybe(true, len, unit, msg)
    }

    /// [`Progress::new`] when `on`, else a bar that draws nothing.
    pub fn maybe(on: bool, len: u64, unit: &str, msg: &str) -> Self {
        if !on || !drawable() || SHOWN.swap(true, Ordering::AcqRel) {
            return Self { bar: None };
        }
        let b = indicatif::ProgressBar::new(len);
        let template = format!("{{spinner}} {{msg}} [{{bar:40}}] {{pos}}/{{len}} {unit} ({{elapsed}}, eta {{eta}})");
        b.set_style(
            indicatif::ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b.set_message(msg.to_string());
        b.enable_steady_tick(std::time::Duration::from_millis(200));
        Self { bar: Some(b) }
    }

    /// Whether this bar is drawn.
    pub fn shown(&self) -> bool {
        self.bar.is_some()
    }

    /// Moves the bar to `pos` units.
    pub fn set(&self, pos: u64) {
        if let Some(b) = &self.bar {
            b.set_position(pos);
        }
    }

    /// Advances the bar by `n` units.
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    /// Changes the label (the part of the work under way).
    pub fn label(&self, msg: &str) {
        if let Some(b) = &self.bar {
            b.set_message(msg.to_string());
        }
    }

    /// Prints `line` on stderr above the bar (or plainly when none is drawn).
    pub fn println(&self, line: &str) {
        self.suspend(|| eprintln!("{line}"));
    }

    /// Runs `f` (which prints) with the bar cleared, then draws it again.
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        match &self.bar {
            Some(b) => b.suspend(f),
            None => f(),
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
            SHOWN.store(false, Ordering::Release);
        }
    }
}
