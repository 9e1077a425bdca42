//! `skinswarm._native`: the PyO3 extension behind the `skinswarm` Python
//! package. It wraps the library crate (one implementation): scenarios
//! ([`scenario`]), stepped simulations and ensembles ([`session`]), designs of
//! runs ([`points`]), and maps
//! the library's errors to Python exceptions ([`to_py_err`]).

use pyo3::exceptions::{PyFileExistsError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use skinswarm::run::BackendChoice;
use skinswarm::Error;

mod convert;
mod points;
mod scenario;
mod session;
mod sweeps;

pyo3::create_exception!(
    skinswarm,
    ScenarioError,
    PyValueError,
    "A scenario file, overlay or override is invalid: the CLI's message, with the file (`path`), the dotted `key` and the `line` where known (else None)."
);
pyo3::create_exception!(
    skinswarm,
    GpuError,
    PyRuntimeError,
    "The GPU backend failed (no adapter, out of memory, a buffer above the adapter's limits, device lost); the message says what to do."
);

pyo3::create_exception!(
    skinswarm,
    SimulationError,
    PyRuntimeError,
    "The simulation's state became non-finite (a blow-up), on either backend: the message names the step, the first agent and the likely cause (a smaller dt, gentler gains)."
);

/// The line number in a toml parser message ("... at line 3, column 5 ...").
fn line_in(message: &str) -> Option<usize> {
    let rest = &message[message.find("line ")? + 5..];
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// `file:LINE` as the file and the line (a path without a line: itself, None).
fn file_and_line(path: &std::path::Path) -> (String, Option<usize>) {
    let p = path.display().to_string();
    match p.rsplit_once(':').map(|(f, l)| (f, l.parse::<usize>())) {
        Some((f, Ok(l))) => (f.to_string(), Some(l)),
        _ => (p, None),
    }
}

/// A `ScenarioError` with its `path`, `key` and `line` attributes.
fn scenario_error(message: String, path: Option<String>, key: Option<String>, line: Option<usize>) -> PyErr {
    Python::attach(|py| {
        let err = ScenarioError::new_err(message);
        let value = err.value(py);
        let set = |name: &str, v: Py<PyAny>| value.setattr(name, v).expect("exception attributes are writable");
        set("path", path.into_pyobject(py).expect("str").unbind());
        set("key", key.into_pyobject(py).expect("str").unbind());
        set("line", line.into_pyobject(py).expect("int").unbind());
        err
    })
}

/// Maps a library error to the Python exception documented for it.
pub(crate) fn to_py_err(e: Error) -> PyErr {
    let message = e.to_string();
    match e {
        Error::Parse { path, message: m } => {
            scenario_error(message, Some(path.display().to_string()), None, line_in(&m))
        }
        // The path carries the key's line as `file:LINE` where it is known.
        Error::Invalid { path, key, .. } | Error::SweepKey { path, key, .. } => {
            let (file, line) = file_and_line(&path);
            scenario_error(message, Some(file), Some(key), line)
        }
        Error::Override { arg, .. } => {
            let key = arg.split_once('=').map(|(k, _)| k.trim().to_string());
            scenario_error(message, Some("--set".into()), key, None)
        }
        Error::OutputNotEmpty(_) => PyFileExistsError::new_err(message),
        Error::Io { .. } => PyOSError::new_err(message),
        Error::BadOption { .. } => PyValueError::new_err(message),
        Error::NonFinite { .. } => SimulationError::new_err(message),
        Error::NotEnoughMemory { .. } => pyo3::exceptions::PyMemoryError::new_err(message),
        Error::NoAdapter { .. }
        | Error::ShaderValidation { .. }
        | Error::OutOfMemory { .. }
        | Error::TooLarge { .. }
        | Error::DeviceLost { .. }
        | Error::Gpu { .. } => GpuError::new_err(message),
        _ => PyRuntimeError::new_err(message),
    }
}

/// `"auto"`, `"cpu"` or `"gpu"` as a backend choice (ValueError otherwise).
pub(crate) fn backend_choice(name: &str) -> PyResult<BackendChoice> {
    match name {
        "auto" => Ok(BackendChoice::Auto),
        "cpu" => Ok(BackendChoice::Cpu),
        "gpu" => Ok(BackendChoice::Gpu),
        other => Err(PyValueError::new_err(format!(
            "backend: unknown backend {other:?}; allowed: \"auto\", \"cpu\", \"gpu\""
        ))),
    }
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The Vulkan loader complains when XDG_RUNTIME_DIR is unset (as the CLI's main does).
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join("skinswarm-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
    let py = m.py();
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("GpuError", py.get_type::<GpuError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<session::PySession>()?;
    m.add_function(wrap_pyfunction!(session::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(session::sweep_members, m)?)?;
    m.add_function(wrap_pyfunction!(points::check_points, m)?)?;
    m.add_function(wrap_pyfunction!(points::run_points, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::sweep_plan, m)?)?;
    m.add_function(wrap_pyfunction!(sweeps::sweep_lines, m)?)?;
    Ok(())
}
