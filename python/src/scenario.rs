//! `Scenario`: a scenario file loaded with overlays and the CLI's dotted
//! overrides, validated by the library.

use std::path::PathBuf;

use pyo3::prelude::*;

use skinswarm::Scenario;

use crate::to_py_err;

/// A validated scenario (parameters of one run).
#[pyclass(name = "Scenario", module = "skinswarm._native", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    /// The scenario.
    pub(crate) sc: Scenario,
    /// The file it was loaded from.
    pub(crate) path: PathBuf,
}

#[pymethods]
impl PyScenario {
    /// Loads `path`, merges each overlay file over it in order (as the CLI's
    /// `--overlay`), then applies the `key=value` overrides (the CLI's `--set`),
    /// and validates the result; errors name the file (overlay or scenario) and line.
    #[staticmethod]
    #[pyo3(signature = (path, overlays, overrides))]
    fn load(path: PathBuf, overlays: Vec<PathBuf>, overrides: Vec<String>) -> PyResult<Self> {
        let sc = Scenario::load_overlaid(&path, &overlays, &overrides).map_err(to_py_err)?;
        Ok(PyScenario { sc, path })
    }

    /// A copy with another seed.
    fn with_seed(&self, seed: u64) -> Self {
        let mut sc = self.sc.clone();
        sc.seed = seed;
        PyScenario { sc, path: self.path.clone() }
    }

    /// Validates the scenario again (raises ScenarioError if a value is out of range).
    fn validate(&self) -> PyResult<()> {
        self.sc.validate(&self.path, &[]).map_err(to_py_err)
    }

    /// The resolved scenario (every key, defaults filled in) as JSON text.
    fn resolved_json(&self) -> String {
        serde_json::to_string(&self.sc).expect("a scenario serializes")
    }

    /// The resolved scenario as TOML text (what `skinswarm validate --print` prints).
    fn resolved_toml(&self) -> PyResult<String> {
        toml::to_string(&self.sc).map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.sc.name.clone()
    }

    /// The file it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Steps of a full run.
    #[getter]
    fn steps(&self) -> u32 {
        self.sc.steps
    }

    /// Seed of the run.
    #[getter]
    fn seed(&self) -> u64 {
        self.sc.seed
    }

    /// Defense agents.
    #[getter]
    fn n_defense(&self) -> usize {
        self.sc.n_defense()
    }

    /// Threat agents.
    #[getter]
    fn n_threat(&self) -> usize {
        self.sc.n_threat()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}, name={:?}, agents={}, steps={}, seed={})",
            self.path.display().to_string(),
            self.sc.name,
            self.sc.n_defense() + self.sc.n_threat(),
            self.sc.steps,
            self.sc.seed
        )
    }
}
