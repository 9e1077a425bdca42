//! `sweep()`'s native half for general sweep files (`[grid]`, `[points]`,
//! `[sample]`): the plan checked whole before anything runs, and a chunk of its
//! runs run as ensembles, returned as the lines of `sweep.csv` (so the joined
//! chunks are the CLI's file, byte for byte). A worker that runs several
//! chunks of one call loads the plan once (the cache is keyed by the call's token).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use skinswarm::sweep::{AnySweep, SweepPlan};

use crate::points::pool;
use crate::{backend_choice, to_py_err};

/// Plans kept per process: the last few calls' (a call runs its chunks with one token).
const CACHED_PLANS: usize = 4;

/// The plans loaded in this process, by the token of the `sweep()` call.
type PlanCache = Mutex<Vec<(String, Arc<SweepPlan>)>>;

fn cached_plan(
    py: Python<'_>,
    token: &str,
    path: PathBuf,
    overlays: &[PathBuf],
    sets: &[String],
) -> PyResult<Arc<SweepPlan>> {
    static PLANS: PlanCache = Mutex::new(Vec::new());
    let found =
        PLANS.lock().unwrap_or_else(|e| e.into_inner()).iter().find(|(t, _)| t == token).map(|(_, p)| p.clone());
    if let Some(p) = found {
        return Ok(p);
    }
    let plan = Arc::new(py.detach(|| SweepPlan::load(&path, overlays, sets)).map_err(to_py_err)?);
    let mut plans = PLANS.lock().unwrap_or_else(|e| e.into_inner());
    if plans.len() >= CACHED_PLANS {
        plans.remove(0);
    }
    plans.push((token.to_string(), plan.clone()));
    Ok(plan)
}

/// What kind of sweep file `path` is and how many runs it has: `("general",
/// runs, header of sweep.csv)`, `("robustness", runs, None)` or `("fronts",
/// runs, None)`. Loads and checks the whole sweep (every run's scenario), so a
/// bad key or value raises here, before anything runs.
#[pyfunction]
#[pyo3(signature = (path, overlays, sets))]
pub fn sweep_plan(
    py: Python<'_>,
    path: PathBuf,
    overlays: Vec<PathBuf>,
    sets: Vec<String>,
) -> PyResult<(&'static str, usize, Option<String>)> {
    let sw = py.detach(|| AnySweep::load_with(&path, &overlays, &sets)).map_err(to_py_err)?;
    Ok(match sw {
        AnySweep::General(plan) => ("general", plan.runs().len(), Some(plan.header())),
        AnySweep::Robustness(s) => ("robustness", s.points.len(), None),
        AnySweep::Fronts(s) => ("fronts", s.points.len(), None),
    })
}

/// Runs the general sweep's runs `indices` (ascending) on `backend`; returns
/// their lines of `sweep.csv` (no line breaks) in run order and the backend.
/// `token` names the call: the plan is loaded once per process and token.
#[pyfunction]
#[pyo3(signature = (token, path, overlays, sets, indices, backend))]
pub fn sweep_lines(
    py: Python<'_>,
    token: &str,
    path: PathBuf,
    overlays: Vec<PathBuf>,
    sets: Vec<String>,
    indices: Vec<usize>,
    backend: &str,
) -> PyResult<(Vec<String>, &'static str)> {
    let choice = backend_choice(backend)?;
    if indices.windows(2).any(|w| w[0] >= w[1]) {
        return Err(PyValueError::new_err("indices: expected run indices in ascending order, each once"));
    }
    let plan = cached_plan(py, token, path, &overlays, &sets)?;
    let run = py.detach(|| pool().install(|| plan.run_indices(&indices, choice, None, &mut |_| {})));
    let run = run.map_err(to_py_err)?;
    Ok((run.rows.iter().map(skinswarm::sweep::plan::row_line).collect(), run.backend))
}
