//! Library values as Python objects: agent state by original id, metrics
//! columns and the threat analysis, as dicts of NumPy arrays and scalars.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use skinswarm::analysis::ThreatAnalysis;
use skinswarm::buffers::Element;
use skinswarm::metrics::StepMetrics;
use skinswarm::params::THREAT_CLASS;
use skinswarm::space::Vector;
use skinswarm::state::Agents;

/// `pos` and `vel` (float32, shape `(n, dim)`: one row per agent, one column per
/// component of the space, 2 or 3), `x, y, vx, vy` (float32, their columns; in 3-D
/// also `z, vz`), `group` (uint8: 0 defense, 1 threat), `class` (int8, -1 for
/// threats), `alerted` (bool), `barrier` (uint32: 0, or the front of a barrier
/// unit, 1 to 4, as the snapshots' `barrier` column), indexed by original id.
pub(crate) fn state_dict<'py, V: Vector + Element>(py: Python<'py>, a: &Agents<V>) -> PyResult<Bound<'py, PyDict>> {
    let n = a.len();
    let (mut group, mut class) = (vec![0u8; n], vec![0i8; n]);
    let (mut alerted, mut barrier) = (vec![false; n], vec![0u32; n]);
    let (pos, vel) = (by_id(&a.pos, &a.orig_id), by_id(&a.vel, &a.orig_id));
    for i in 0..n {
        let id = a.orig_id[i] as usize;
        let threat = a.class[i] == THREAT_CLASS;
        group[id] = threat as u8;
        class[id] = if threat { -1 } else { a.class[i] as i8 };
        alerted[id] = a.alert[i] != 0;
        barrier[id] = a.barrier[i];
    }
    let d = PyDict::new(py);
    for (k, (p, v)) in [("x", "vx"), ("y", "vy"), ("z", "vz")].into_iter().take(V::DIM).enumerate() {
        d.set_item(p, PyArray1::from_vec(py, pos.column(k).to_vec()))?;
        d.set_item(v, PyArray1::from_vec(py, vel.column(k).to_vec()))?;
    }
    d.set_item("pos", pos.into_pyarray(py))?;
    d.set_item("vel", vel.into_pyarray(py))?;
    d.set_item("group", PyArray1::from_vec(py, group))?;
    d.set_item("class", PyArray1::from_vec(py, class))?;
    d.set_item("alerted", PyArray1::from_vec(py, alerted))?;
    d.set_item("barrier", PyArray1::from_vec(py, barrier))?;
    Ok(d)
}

/// The vectors `v` (one per agent, in the state's order) as an `(n, dim)` array whose
/// row `orig_id[i]` is `v[i]`.
fn by_id<V: Vector>(v: &[V], orig_id: &[u32]) -> Array2<f32> {
    let mut out = Array2::<f32>::zeros((v.len(), V::DIM));
    for (i, &id) in orig_id.iter().enumerate() {
        for k in 0..V::DIM {
            out[[id as usize, k]] = v[i].component(k);
        }
    }
    out
}

/// A vector as a tuple-like Python list of its components.
fn components<V: Vector>(v: V) -> Vec<f32> {
    (0..V::DIM).map(|k| v.component(k)).collect()
}

/// A metrics column: integers as int64, floats as float32 (the values `metrics.csv` prints).
enum Col {
    Int(fn(&StepMetrics) -> u32),
    Float(fn(&StepMetrics) -> f32),
}

/// The columns of `metrics.csv`, in its order (a test compares the names with its header).
const COLUMNS: [(&str, Col); 19] = [
    ("step", Col::Int(|m| m.step)),
    ("lqi", Col::Float(|m| m.lqi)),
    ("lqi_strict", Col::Float(|m| m.lqi_strict)),
    ("psi", Col::Float(|m| m.psi)),
    ("psi_radial", Col::Float(|m| m.psi_radial)),
    ("psi_angular", Col::Float(|m| m.psi_angular)),
    ("rho_perception", Col::Float(|m| m.rho_perception)),
    ("n_perceived", Col::Int(|m| m.n_perceived)),
    ("kappa", Col::Float(|m| m.kappa)),
    ("i_threat", Col::Float(|m| m.i_threat)),
    ("sigma_repel", Col::Float(|m| m.sigma_repel)),
    ("beta_barrier", Col::Float(|m| m.beta_barrier)),
    ("sigma_strength", Col::Float(|m| m.sigma_strength)),
    ("n_barrier", Col::Int(|m| m.n_barrier)),
    ("dsr", Col::Float(|m| m.dsr)),
    ("caip", Col::Float(|m| m.caip)),
    ("drur", Col::Float(|m| m.drur)),
    ("tdt", Col::Float(|m| m.tdt)),
    ("core_intrusion", Col::Int(|m| m.core_intrusion)),
];

/// Column name to array, one element per step, in `metrics.csv`'s order:
/// with several threat groups also `core_intrusion_g`, `n_perceived_g` and
/// `first_detected_g` (-1 until the group is detected; the CSV leaves it
/// empty), with the clustered analysis also `n_fronts`.
pub(crate) fn metrics_dict<'py>(py: Python<'py>, rows: &[StepMetrics]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in &COLUMNS {
        match col {
            Col::Int(f) => d.set_item(*name, PyArray1::from_iter(py, rows.iter().map(|m| f(m) as i64)))?,
            Col::Float(f) => d.set_item(*name, PyArray1::from_iter(py, rows.iter().map(f)))?,
        }
    }
    let Some(first) = rows.first() else { return Ok(d) };
    let int = |f: &dyn Fn(&StepMetrics) -> i64| PyArray1::from_iter(py, rows.iter().map(f));
    for g in 0..first.groups.n_groups as usize {
        d.set_item(format!("core_intrusion_{g}"), int(&|m| m.groups.core[g] as i64))?;
        d.set_item(format!("n_perceived_{g}"), int(&|m| m.groups.perceived[g] as i64))?;
        d.set_item(format!("first_detected_{g}"), int(&|m| m.groups.first_detected[g].map_or(-1, i64::from)))?;
    }
    if first.n_fronts.is_some() {
        d.set_item("n_fronts", int(&|m| m.n_fronts.unwrap_or(0) as i64))?;
    }
    Ok(d)
}

/// The threat analysis of a step as a dict of Python scalars (vectors as (x, y) tuples).
pub(crate) fn analysis_dict<'py, V: Vector>(py: Python<'py>, a: &ThreatAnalysis<V>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("n_p", a.n_p)?;
    d.set_item("p_c", pyo3::types::PyTuple::new(py, components(a.p_c))?)?;
    d.set_item("mu_d", a.mu_d)?;
    d.set_item("sigma_d", a.sigma_d)?;
    d.set_item("kappa", a.kappa)?;
    d.set_item("i_threat", a.i_threat)?;
    d.set_item("sigma_repel", a.sigma_repel)?;
    d.set_item("beta_barrier", a.beta_barrier)?;
    d.set_item("sigma_strength", a.sigma_strength)?;
    d.set_item("rho_perception", a.rho_perception)?;
    d.set_item("barrier_active", a.barrier_active)?;
    d.set_item("d_threat", pyo3::types::PyTuple::new(py, components(a.d_threat))?)?;
    d.set_item("n_barrier", a.n_barrier)?;
    // The fronts (barrier arcs): one in the single analysis, the clusters' in the clustered one.
    d.set_item("n_fronts", a.n_fronts)?;
    let fronts = pyo3::types::PyList::empty(py);
    for f in &a.fronts[..a.n_fronts as usize] {
        let fd = PyDict::new(py);
        fd.set_item("n_p", f.n_p)?;
        fd.set_item("p_c", pyo3::types::PyTuple::new(py, components(f.p_c))?)?;
        fd.set_item("kappa", f.kappa)?;
        fd.set_item("i_threat", f.i_threat)?;
        fd.set_item("d_threat", pyo3::types::PyTuple::new(py, components(f.d_threat))?)?;
        fd.set_item("sigma_repel", f.sigma_repel)?;
        fd.set_item("sigma_strength", f.sigma_strength)?;
        fd.set_item("n_barrier", f.n_barrier)?;
        fronts.append(fd)?;
    }
    d.set_item("fronts", fronts)?;
    Ok(d)
}
