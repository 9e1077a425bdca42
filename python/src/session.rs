//! `Session`: one simulation or an ensemble, stepped from Python with the GIL
//! released during every step and Ctrl-C checked between steps; and the
//! robustness sweep.

use std::path::PathBuf;
use std::time::Instant;

use numpy::{PyArray1, PyArray3, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use skinswarm::run::Analyses;
use skinswarm::rundir::session::MemberState;
use skinswarm::Session;

use crate::convert::{analysis_dict, metrics_dict, state_dict};
use crate::points::pool;
use crate::scenario::PyScenario;
use crate::{backend_choice, to_py_err};

/// A simulation (one member) or an ensemble (several) on one backend.
#[pyclass(name = "Session", module = "skinswarm._native")]
pub struct PySession {
    /// The session (a Mutex only to make the class `Sync`: every method takes
    /// `&mut self`, so PyO3's borrow check already excludes concurrent use and
    /// `get_mut` never blocks).
    inner: std::sync::Mutex<Session>,
    /// The scenario files of the members (recorded in `run.json`).
    files: Vec<PathBuf>,
}

impl PySession {
    fn session(&mut self) -> &mut Session {
        // A panic inside a step poisons the lock; the state is still the last complete step's.
        self.inner.get_mut().unwrap_or_else(|e| e.into_inner())
    }

    fn member(&mut self, m: usize) -> PyResult<usize> {
        let k = self.session().scenarios().len();
        if m < k {
            Ok(m)
        } else {
            Err(PyIndexError::new_err(format!("member {m}: the session has {k} member(s)")))
        }
    }

    /// `steps` steps, the GIL released during each, Ctrl-C checked after each.
    fn advance(&mut self, py: Python<'_>, steps: u32, progress: bool) -> PyResult<()> {
        let inner = self.session();
        let (start, name) = (inner.step_index(), inner.scenarios()[0].name.clone());
        let mut shown = Instant::now();
        for done in 1..=steps {
            py.detach(|| inner.step()).map_err(to_py_err)?;
            py.check_signals()?;
            if progress && (shown.elapsed().as_secs_f64() > 0.5 || done == steps) {
                shown = Instant::now();
                eprint!("\r{name}: step {} ({done}/{steps})", start + done);
                if done == steps {
                    eprintln!();
                }
            }
        }
        Ok(())
    }
}

#[pymethods]
impl PySession {
    /// Starts the members at their initial states on `backend` ("auto", "cpu", "gpu").
    #[new]
    fn new(py: Python<'_>, scenarios: Vec<PyRef<'_, PyScenario>>, backend: &str) -> PyResult<Self> {
        let choice = backend_choice(backend)?;
        if scenarios.is_empty() {
            return Err(PyValueError::new_err("an ensemble needs at least one scenario"));
        }
        let files = scenarios.iter().map(|s| s.path.clone()).collect();
        let members: Vec<_> = scenarios.iter().map(|s| s.sc.clone()).collect();
        let inner = py
            .detach(|| {
                if members.len() == 1 {
                    Session::new(&members[0], choice)
                } else {
                    Session::ensemble(&members, choice)
                }
            })
            .map_err(to_py_err)?;
        Ok(PySession { inner: std::sync::Mutex::new(inner), files })
    }

    /// Advances `n` steps; `external_force` (float32, shape (n_agents, dim), by
    /// member and original id) is added to every agent's total force during them.
    #[pyo3(signature = (n, external_force=None))]
    fn step(&mut self, py: Python<'_>, n: u32, external_force: Option<PyReadonlyArray2<'_, f32>>) -> PyResult<()> {
        let Some(f) = external_force else { return self.advance(py, n, false) };
        let dim = self.session().engine().dim() as usize;
        if f.shape()[1] != dim {
            return Err(PyValueError::new_err(format!(
                "external_force: shape {:?}, expected (n_agents, {dim}) for a dim = {dim} simulation",
                f.shape()
            )));
        }
        let forces: Vec<f32> = f.as_array().iter().copied().collect();
        self.session().set_external_force(Some(&forces)).map_err(to_py_err)?;
        let r = self.advance(py, n, false);
        self.session().set_external_force(None).map_err(to_py_err)?;
        r
    }

    /// Advances `steps` steps, or with None until the scenarios' `steps` are done.
    #[pyo3(signature = (steps=None, progress=false))]
    fn run(&mut self, py: Python<'_>, steps: Option<u32>, progress: bool) -> PyResult<()> {
        let s = self.session();
        let n = steps.unwrap_or_else(|| s.scenarios()[0].steps.saturating_sub(s.step_index()));
        self.advance(py, n, progress)
    }

    /// Member `m`'s agents by original id (see `convert::state_dict`).
    fn state<'py>(&mut self, py: Python<'py>, m: usize) -> PyResult<Bound<'py, PyDict>> {
        let m = self.member(m)?;
        match self.session().member_state(m).map_err(to_py_err)? {
            MemberState::Plane(a) => state_dict(py, &a),
            MemberState::Space(a) => state_dict(py, &a),
        }
    }

    /// Member `m`'s metrics so far, column name to array.
    fn metrics<'py>(&mut self, py: Python<'py>, m: usize) -> PyResult<Bound<'py, PyDict>> {
        let m = self.member(m)?;
        metrics_dict(py, self.session().metrics(m))
    }

    /// Member `m`'s threat analysis of the last step.
    fn analysis<'py>(&mut self, py: Python<'py>, m: usize) -> PyResult<Bound<'py, PyDict>> {
        let m = self.member(m)?;
        match self.session().analyses() {
            Analyses::Plane(a) => analysis_dict(py, &a[m]),
            Analyses::Space(a) => analysis_dict(py, &a[m]),
        }
    }

    /// Member `m`'s summary (`summary.json`) as JSON text.
    fn summary_json(&mut self, m: usize) -> PyResult<String> {
        let m = self.member(m)?;
        Ok(serde_json::to_string(&self.session().summary(m)).expect("a summary serializes"))
    }

    /// Writes member `m`'s run into `out_dir` (the CLI's files; a non-empty directory needs `force`).
    fn save(&mut self, py: Python<'_>, m: usize, out_dir: PathBuf, force: bool) -> PyResult<()> {
        let m = self.member(m)?;
        let file = self.files[m].clone();
        let inner = self.session();
        py.detach(|| inner.save(m, &out_dir, &file, force)).map_err(to_py_err)
    }

    /// The frame of the current state the CLI would write, as RGB (height, width, 3) uint8.
    fn render<'py>(&mut self, py: Python<'py>, width: u32, height: u32) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(16..=8192).contains(&width) || !(16..=8192).contains(&height) {
            return Err(PyValueError::new_err(format!("size: {width}x{height}; allowed 16..=8192 pixels each way")));
        }
        if self.session().scenarios().len() != 1 {
            return Err(PyValueError::new_err("render: an ensemble has no single frame; render a Simulation"));
        }
        let sc = self.session().scenarios()[0].clone();
        let inner = self.session();
        let frame = py.detach(|| inner.engine().render(&sc, width, height, None)).map_err(to_py_err)?;
        let rgb: Vec<u8> = frame.rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        PyArray1::from_vec(py, rgb).reshape([height as usize, width as usize, 3])
    }

    /// `"cpu"` or `"gpu"`.
    #[getter]
    fn backend(&mut self) -> &'static str {
        self.session().engine().backend()
    }

    /// The GPU adapter's name (None on the CPU).
    #[getter]
    fn adapter(&mut self) -> Option<String> {
        self.session().engine().adapter()
    }

    /// Which backend runs and why, in one line.
    #[getter]
    fn note(&mut self) -> Option<String> {
        self.session().note().map(str::to_string)
    }

    /// Steps taken.
    #[getter]
    fn step_index(&mut self) -> u32 {
        self.session().step_index()
    }

    /// Agents of each member.
    #[getter]
    fn member_agents(&mut self) -> Vec<usize> {
        self.session().ranges().iter().map(|r| r.len).collect()
    }
}

/// The sweep of `path` (a sweep file of any kind) as one ensemble on
/// `backend`: (columns, backend used). A robustness sweep: `delta_d,
/// f_scale_factor, seed`, then the metric columns of `sweep.csv` (`ct` NaN
/// where the run never converged). A general sweep: the keys (the values as
/// written), `seed`, the metric columns. A
/// fronts sweep: `angle, analysis, seed, dsr, caip, drur, drur_avg,
/// first_detected_0, first_detected_1` (-1: never), `core_steps_0, core_steps_1`.
/// Rows in the sweep's point order.
///
/// `overlays` and `sets` apply as the CLI's `--overlay` and `--set`; `indices`
/// (ascending; None: all) picks the points to run (a chunk of the sweep).
#[pyfunction]
#[pyo3(signature = (path, backend, overlays=Vec::new(), sets=Vec::new(), indices=None))]
pub fn sweep<'py>(
    py: Python<'py>,
    path: PathBuf,
    backend: &str,
    overlays: Vec<PathBuf>,
    sets: Vec<String>,
    indices: Option<Vec<usize>>,
) -> PyResult<(Bound<'py, PyDict>, &'static str)> {
    use skinswarm::sweep::AnySweep;
    let choice = backend_choice(backend)?;
    let sw = py.detach(|| AnySweep::load_with(&path, &overlays, &sets)).map_err(to_py_err)?;
    let pick = |n: usize| -> PyResult<Vec<usize>> {
        let idx = indices.clone().unwrap_or_else(|| (0..n).collect());
        if idx.windows(2).any(|w| w[0] >= w[1]) || idx.last().is_some_and(|&i| i >= n) {
            return Err(PyValueError::new_err(format!(
                "indices: expected ascending indices of the {n} runs, each once"
            )));
        }
        Ok(idx)
    };
    let d = PyDict::new(py);
    let used = match sw {
        AnySweep::Robustness(mut sw) => {
            let idx = pick(sw.points.len())?;
            sw.points = idx.iter().map(|&i| sw.points[i]).collect();
            let run = py.detach(|| pool().install(|| skinswarm::sweep::run_points_on(&sw.base, &sw.points, choice)));
            let (rows, used) = run.map_err(to_py_err)?;
            d.set_item("delta_d", PyArray1::from_iter(py, rows.iter().map(|r| r.point.delta_d)))?;
            d.set_item("f_scale_factor", PyArray1::from_iter(py, rows.iter().map(|r| r.point.f_scale_factor)))?;
            d.set_item("seed", PyArray1::from_iter(py, rows.iter().map(|r| r.point.seed)))?;
            finals_columns(py, &d, rows.iter().map(|r| &r.finals))?;
            used
        }
        AnySweep::Fronts(mut sw) => {
            let idx = pick(sw.points.len())?;
            sw.points = idx.iter().map(|&i| sw.points[i]).collect();
            let run =
                py.detach(|| pool().install(|| skinswarm::sweep::run_fronts_until(&sw.base, &sw.points, choice, None)));
            let run = run.map_err(to_py_err)?;
            let rows = &run.rows;
            let names: Vec<&str> = rows.iter().map(|r| skinswarm::sweep::analysis_name(r.point.analysis)).collect();
            d.set_item("angle", PyArray1::from_iter(py, rows.iter().map(|r| r.point.angle)))?;
            d.set_item("analysis", names)?;
            d.set_item("seed", PyArray1::from_iter(py, rows.iter().map(|r| r.point.seed)))?;
            d.set_item("dsr", PyArray1::from_iter(py, rows.iter().map(|r| r.dsr)))?;
            d.set_item("caip", PyArray1::from_iter(py, rows.iter().map(|r| r.caip)))?;
            d.set_item("drur", PyArray1::from_iter(py, rows.iter().map(|r| r.drur)))?;
            d.set_item("drur_avg", PyArray1::from_iter(py, rows.iter().map(|r| r.drur_avg)))?;
            for g in 0..2 {
                let first = rows.iter().map(|r| r.first_detected[g].map_or(-1, i64::from));
                d.set_item(format!("first_detected_{g}"), PyArray1::from_iter(py, first))?;
                let core = rows.iter().map(|r| r.core_steps[g] as i64);
                d.set_item(format!("core_steps_{g}"), PyArray1::from_iter(py, core))?;
            }
            run.backend
        }
        AnySweep::General(plan) => {
            let idx = pick(plan.runs().len())?;
            let run = py.detach(|| pool().install(|| plan.run_indices(&idx, choice, None, &mut |_| {})));
            let run = run.map_err(to_py_err)?;
            for (j, k) in plan.keys().iter().enumerate() {
                d.set_item(k.as_str(), run.rows.iter().map(|r| r.run.values[j].clone()).collect::<Vec<_>>())?;
            }
            d.set_item("seed", PyArray1::from_iter(py, run.rows.iter().map(|r| r.run.seed)))?;
            finals_columns(py, &d, run.rows.iter().map(|r| &r.finals))?;
            run.backend
        }
    };
    Ok((d, used))
}

/// The metric columns of `sweep.csv` ([`skinswarm::sweep::FINALS_HEADER`])
/// into `d`: each value as `sweep.csv` writes it, read back as a float64
/// (`never` in `ct`: NaN), so the columns equal `pandas.read_csv` of the file.
fn finals_columns<'a>(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    rows: impl Iterator<Item = &'a skinswarm::sweep::Finals>,
) -> PyResult<()> {
    let cells: Vec<String> = rows.map(|f| f.cells()).collect();
    let cells: Vec<Vec<&str>> = cells.iter().map(|c| c.split(',').collect()).collect();
    for (c, name) in skinswarm::sweep::FINALS_HEADER.split(',').enumerate() {
        let col = cells.iter().map(|r| if r[c] == "never" { f64::NAN } else { r[c].parse().unwrap_or(f64::NAN) });
        d.set_item(name, PyArray1::from_iter(py, col))?;
    }
    Ok(())
}

/// The members of the sweep `path`, one scenario per point, and each point:
/// `(delta_d, f_scale_factor, seed)` for a robustness sweep, `(angle,
/// analysis, seed)` for a fronts sweep, for running the sweep as an `Ensemble`.
#[pyfunction]
pub fn sweep_members<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Vec<PyScenario>, Bound<'py, PyList>)> {
    use skinswarm::sweep::{analysis_name, fronts_point_scenario, point_scenario, AnySweep};
    let scenario = |sc, file: &PathBuf| PyScenario { sc, path: file.clone() };
    match AnySweep::load_with(&path, &[], &[]).map_err(to_py_err)? {
        AnySweep::Robustness(sw) => {
            let members = sw.points.iter().map(|p| scenario(point_scenario(&sw.base, p), &sw.file.scenario)).collect();
            let points = sw.points.iter().map(|p| (p.delta_d, p.f_scale_factor, p.seed));
            Ok((members, PyList::new(py, points)?))
        }
        AnySweep::Fronts(sw) => {
            let file = &sw.file.scenario;
            let members = sw.points.iter().map(|p| scenario(fronts_point_scenario(&sw.base, p), file)).collect();
            let points = sw.points.iter().map(|p| (p.angle, analysis_name(p.analysis), p.seed));
            Ok((members, PyList::new(py, points)?))
        }
        AnySweep::General(plan) => {
            let file = PathBuf::from(&plan.spec.file.scenario);
            let members = (0..plan.runs().len()).map(|i| scenario(plan.member(i).clone(), &file)).collect();
            let points = plan.runs().iter().map(|r| (r.values.clone(), r.seed));
            Ok((members, PyList::new(py, points)?))
        }
    }
}
