//! `run_points`' native half: the scenarios of a design's rows (the base
//! scenario with each row's `key=value` overrides applied as the CLI's `--set`,
//! every row checked before anything runs) and a chunk of them run as one
//! ensemble, each member bit for bit its run alone.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use pyo3::prelude::*;

use skinswarm::run::{simulate_members, Engine};
use skinswarm::Scenario;

use crate::{backend_choice, to_py_err, ScenarioError};

/// The thread pool the design's runs use: this process's own, built again in
/// a forked child (a `ProcessPoolExecutor` on Linux forks the interpreter, and
/// the child's copy of a pool has no threads: work sent to it never ends).
pub(crate) fn pool() -> Arc<rayon::ThreadPool> {
    static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);
    let pid = std::process::id();
    let mut slot = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((owner, pool)) = slot.as_ref() {
        if *owner == pid {
            return pool.clone();
        }
    }
    // The parent's pool (copied by fork, without its threads) is never dropped: dropping it would wait on them.
    std::mem::forget(slot.take());
    let pool = Arc::new(rayon::ThreadPoolBuilder::new().build().expect("starting the thread pool"));
    *slot = Some((pid, pool.clone()));
    pool
}

/// Where the rows' scenarios come from: a scenario file with its overlays
/// (the overrides apply as on the command line), or the resolved TOML text of
/// a scenario that was not loaded from a file (the overrides apply over it).
struct Base {
    path: PathBuf,
    overlays: Vec<PathBuf>,
    text: Option<String>,
}

impl Base {
    fn scenario(&self, sets: &[String]) -> skinswarm::Result<Scenario> {
        match &self.text {
            Some(text) => Scenario::from_toml(text, &self.path, sets),
            None => Scenario::load_overlaid(&self.path, &self.overlays, sets),
        }
    }
}

/// `e` (a Python exception from [`to_py_err`]) as a `ScenarioError` whose
/// message starts with the design's row, with a `row` attribute (and the
/// original's `path`, `key` and `line`).
fn with_row(py: Python<'_>, e: PyErr, row: usize, sets: &[String]) -> PyErr {
    let value = e.value(py);
    let attr = |name: &str| value.getattr(name).ok().map(Bound::unbind);
    let key = attr("key");
    let message = format!("row {row} ({}): {}", sets.join(", "), value);
    let err = ScenarioError::new_err(message);
    let v = err.value(py);
    let none = || py.None();
    let set = |name: &str, x: Py<PyAny>| v.setattr(name, x).expect("exception attributes are writable");
    set("path", attr("path").unwrap_or_else(none));
    set("key", key.unwrap_or_else(none));
    set("line", attr("line").unwrap_or_else(none));
    set("row", row.into_pyobject(py).expect("int").into_any().unbind());
    err
}

/// The scenarios of `rows` (each row's `key=value` overrides), in order; the
/// first row that fails raises, naming the row (`first_row` + its index).
fn scenarios(py: Python<'_>, base: &Base, rows: &[Vec<String>], first_row: usize) -> PyResult<Vec<Scenario>> {
    let mut out = Vec::with_capacity(rows.len());
    for (r, sets) in rows.iter().enumerate() {
        let sc = py.detach(|| base.scenario(sets)).map_err(|e| with_row(py, to_py_err(e), first_row + r, sets))?;
        out.push(sc);
    }
    if let Some((r, sc)) = out.iter().enumerate().find(|(_, sc)| sc.steps != out[0].steps) {
        let message = format!(
            "row {}: steps = {}, but row {first_row} has steps = {}: the rows of a chunk run as one ensemble, \
             whose members run the same number of steps (vary `steps` in separate calls)",
            first_row + r,
            sc.steps,
            out[0].steps
        );
        return Err(with_row(py, ScenarioError::new_err(message), first_row + r, &rows[r]));
    }
    Ok(out)
}

fn base(path: PathBuf, overlays: Vec<PathBuf>, text: Option<String>) -> Base {
    Base { path, overlays, text }
}

/// Checks every row's scenario (the base with the row's overrides) without
/// running anything; raises `ScenarioError` naming the first bad row
/// (numbered from `first_row`) and its key.
#[pyfunction]
#[pyo3(signature = (path, overlays, text, rows, first_row=0))]
pub fn check_points(
    py: Python<'_>,
    path: PathBuf,
    overlays: Vec<PathBuf>,
    text: Option<String>,
    rows: Vec<Vec<String>>,
    first_row: usize,
) -> PyResult<()> {
    scenarios(py, &base(path, overlays, text), &rows, first_row).map(|_| ())
}

/// Runs the rows (numbered from `first_row` in messages) as one ensemble on
/// `backend`; returns each member's `summary.json` text, in row order, and the
/// backend that ran them.
#[pyfunction]
#[pyo3(signature = (path, overlays, text, rows, backend, first_row=0))]
pub fn run_points(
    py: Python<'_>,
    path: PathBuf,
    overlays: Vec<PathBuf>,
    text: Option<String>,
    rows: Vec<Vec<String>>,
    backend: &str,
    first_row: usize,
) -> PyResult<(Vec<String>, &'static str)> {
    let choice = backend_choice(backend)?;
    let members = scenarios(py, &base(path, overlays, text), &rows, first_row)?;
    if members.is_empty() {
        return Ok((Vec::new(), "cpu"));
    }
    let run = py.detach(|| {
        pool().install(|| -> skinswarm::Result<_> {
            let (mut engine, _note) = Engine::ensemble(&members, choice)?;
            let summaries = simulate_members(&members, &mut engine, |_, _| true).map_err(|e| {
                skinswarm::guard::describe_member(e, |m| format!("row {} ({})", first_row + m, rows[m].join(", ")))
            })?;
            Ok((summaries, engine.backend()))
        })
    });
    let (summaries, used) = run.map_err(to_py_err)?;
    let texts = summaries.iter().map(|s| serde_json::to_string(s).expect("a summary serializes")).collect();
    Ok((texts, used))
}
