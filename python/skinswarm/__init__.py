"""skinswarm from Python: scenarios, simulations and ensembles on the CPU or GPU
backend of the skinswarm library (one implementation, in Rust), with state and
metrics as NumPy arrays and an external force for controllers.

>>> import skinswarm
>>> sc = skinswarm.Scenario.load("scenarios/barrier.toml", **{"steps": 50})
>>> sim = skinswarm.Simulation(sc, backend="cpu")
>>> sim.run()
>>> sim.metrics()["dsr"][-1]
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import GpuError, ScenarioError, SimulationError

__all__ = [
    "Scenario",
    "Simulation",
    "Ensemble",
    "sweep",
    "sweep_csv",
    "sweep_members",
    "run_points",
    "METRICS",
    "render",
    "ScenarioError",
    "SimulationError",
    "GROUPS",
    "GpuError",
    "BACKENDS",
    "__version__",
]

__version__: str = _native.__version__

#: The backends a Simulation or Ensemble accepts.
BACKENDS = ("auto", "cpu", "gpu")

PathLike = Union[str, "os.PathLike[str]"]


def _toml_literal(key: str, value: Any) -> str:
    """A Python value as the TOML literal of a ``--set key=value`` override."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_literal(key, v) for v in list(value)) + "]"
    raise TypeError(
        f"override {key!r}: value {value!r} of type {type(value).__name__}; "
        "allowed: bool, int, float, str or a list of them"
    )


def _keyword_form(e: "ScenarioError", sets: List[str], overrides: Dict[str, Any]) -> "ScenarioError":
    """The library's error about an override, in the form the caller wrote it: the
    keyword ``**{"defense.v_max": 8}`` where the CLI's message says ``--set defense.v_max=8``."""
    msg = str(e)
    for s, (k, v) in zip(sets, overrides.items()):
        msg = msg.replace(f"--set {s}: ", f"override **{{{k!r}: {v!r}}}: ", 1)
    msg = msg.replace("--set (over ", "a keyword override (over ")
    path = e.path
    if isinstance(path, str) and path.startswith("--set (over "):
        path = path.replace("--set (over ", "a keyword override (over ", 1)
    elif path == "--set":
        path = "keyword override"
    new = ScenarioError(msg)
    new.path, new.key, new.line = path, e.key, e.line
    return new


def _check_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend: unknown backend {backend!r}; allowed: " + ", ".join(map(repr, BACKENDS)))
    return backend


class Scenario:
    """A validated scenario: the parameters of one run, loaded from a TOML file.

    Create one with :meth:`Scenario.load`.
    """

    __slots__ = ("_native", "_recipe")

    def __init__(self, native: "_native.Scenario", recipe: Optional[Tuple[str, Tuple[str, ...], Tuple[str, ...]]] = None) -> None:
        """Wraps a native scenario (use :meth:`Scenario.load`); ``recipe`` is
        how it was loaded (file, overlays, ``key=value`` overrides), which
        :func:`run_points` loads again with each row's overrides."""
        self._native = native
        self._recipe = recipe

    @classmethod
    def load(cls, path: PathLike, overlays: Sequence[PathLike] = (), **overrides: Any) -> "Scenario":
        """Loads the scenario file ``path``, applies each overlay file (a partial
        scenario TOML whose keys are applied in order as overrides), then the
        ``overrides`` with the CLI's dotted keys (pass them as
        ``**{"defense.v_max": 8, "skin.r_target[2]": 36}``), and validates it.

        Raises :class:`ScenarioError` (a ``ValueError``) with the CLI's message,
        its ``path``, ``key`` and ``line`` attributes where known.
        """
        sets = [f"{k}={_toml_literal(k, v)}" for k, v in overrides.items()]
        ovs = [os.fspath(o) for o in overlays]
        try:
            native = _native.Scenario.load(os.fspath(path), ovs, sets)
        except ScenarioError as e:
            raise _keyword_form(e, sets, overrides) from None
        return cls(native, (os.fspath(path), tuple(ovs), tuple(sets)))

    def with_seed(self, seed: int) -> "Scenario":
        """A copy of this scenario with another seed."""
        return Scenario(self._native.with_seed(int(seed)), self._recipe)

    def resolved(self) -> Dict[str, Any]:
        """Every key of the scenario, defaults filled in, as a nested dict."""
        return json.loads(self._native.resolved_json())

    def to_toml(self) -> str:
        """The resolved scenario as TOML (what ``skinswarm validate --print`` prints)."""
        return self._native.resolved_toml()

    def validate(self) -> None:
        """Checks every value against its allowed range; raises :class:`ScenarioError`."""
        self._native.validate()

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self._native.name

    @property
    def path(self) -> str:
        """The file it was loaded from."""
        return os.fspath(self._native.path)

    @property
    def steps(self) -> int:
        """Steps of a full run."""
        return self._native.steps

    @property
    def seed(self) -> int:
        """The run's seed."""
        return self._native.seed

    @property
    def n_defense(self) -> int:
        """Defense agents."""
        return self._native.n_defense

    @property
    def n_threat(self) -> int:
        """Threat agents."""
        return self._native.n_threat

    @property
    def n_agents(self) -> int:
        """All agents (defense first, then threats, by original id)."""
        return self.n_defense + self.n_threat

    def __repr__(self) -> str:
        """The file, name, agents, steps and seed."""
        return repr(self._native)


def _scenario(s: Union[Scenario, PathLike], seed: Optional[int]) -> Scenario:
    sc = s if isinstance(s, Scenario) else Scenario.load(s)
    return sc if seed is None else sc.with_seed(seed)


def _external(force: Any, n: int) -> np.ndarray:
    """Checks an external force array and returns it as C-contiguous float32."""
    a = np.asarray(force)
    # Integers are forces too (cast to float32); booleans, strings and objects are not.
    if a.dtype.kind not in "fiu":
        raise TypeError(f"external_force: dtype {a.dtype}; allowed: a float or integer array (shape ({n}, 2))")
    if a.shape != (n, 2):
        raise ValueError(f"external_force: shape {a.shape}; expected ({n}, 2), one (fx, fy) per agent by original id")
    if not np.all(np.isfinite(a)):
        bad = int(np.argwhere(~np.isfinite(a))[0][0])
        raise ValueError(f"external_force: row {bad} is not finite; every component must be finite")
    return np.ascontiguousarray(a, dtype=np.float32)


GROUPS = ("defense", "threat")
"""The names of the ``group`` codes of :meth:`Simulation.state`: ``GROUPS[code]``."""


def _state(native: Dict[str, np.ndarray]) -> Dict[str, np.ndarray]:
    return native


def _frame(columns: Dict[str, np.ndarray]) -> Any:
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("metrics(frame=True) needs pandas: pip install pandas") from e
    return pd.DataFrame(columns)


class _Base:
    """What Simulation and Ensemble share: the native session and the members."""

    def __init__(self, scenarios: List[Scenario], backend: str) -> None:
        self._scenarios = scenarios
        self._session = _native.Session([s._native for s in scenarios], _check_backend(backend))
        self._n = sum(s.n_agents for s in scenarios)

    @property
    def backend(self) -> str:
        """The backend running the simulation: ``"cpu"`` or ``"gpu"``."""
        return self._session.backend

    @property
    def adapter(self) -> Optional[str]:
        """The GPU adapter's name, None on the CPU."""
        return self._session.adapter

    @property
    def note(self) -> Optional[str]:
        """Which backend runs and why, in one line (``backend_reason`` in ``run.json``)."""
        return self._session.note

    @property
    def step_index(self) -> int:
        """Steps taken so far."""
        return self._session.step_index

    @property
    def n_agents(self) -> int:
        """Agents in all (the rows ``external_force`` must have)."""
        return self._n

    def step(self, n: int = 1, external_force: Any = None) -> None:
        """Advances ``n`` steps. ``external_force``, shape ``(n_agents, 2)``
        (float32 or float64; by original id, member after member in an
        ensemble; zeros where no force), is added to every agent's total force
        during these steps. Raises ``TypeError``/``ValueError`` for a wrong
        dtype, shape or a non-finite value, ``KeyboardInterrupt`` on Ctrl-C
        (between steps; the state holds the steps completed)."""
        if n < 0:
            raise ValueError(f"n: {n}; allowed: 0 or more steps")
        ext = None if external_force is None else _external(external_force, self._n)
        self._session.step(int(n), ext)

    def run(self, steps: Optional[int] = None, progress: bool = False) -> None:
        """Advances ``steps`` steps, or with None until the scenario's
        ``steps`` are done (the CLI's run); ``progress`` prints the step count
        to stderr. The GIL is released during every step; Ctrl-C raises
        ``KeyboardInterrupt`` between steps."""
        if steps is not None and steps < 0:
            raise ValueError(f"steps: {steps}; allowed: 0 or more")
        self._session.run(steps, bool(progress))


class Simulation(_Base):
    """One simulation of a scenario on a backend (``"auto"``: the GPU if an
    adapter is found, else the CPU; ``"cpu"``; ``"gpu"``), at its initial
    state; ``seed`` replaces the scenario's seed."""

    def __init__(self, scenario: Union[Scenario, PathLike], backend: str = "auto", seed: Optional[int] = None) -> None:
        """Starts the simulation (a scenario path is loaded with :meth:`Scenario.load`)."""
        self.scenario: Scenario = _scenario(scenario, seed)
        super().__init__([self.scenario], backend)

    def state(self) -> Dict[str, np.ndarray]:
        """The agents after the last step, by original id (defense first):
        ``pos`` and ``vel`` (float32, shape ``(n_agents, dim)``, ``dim`` = 2 for the
        planar model), ``x, y, vx, vy`` (float32, their columns), ``group`` (uint8 code: 0 defense, 1 threat;
        ``skinswarm.GROUPS[code]`` is its name, as in the snapshots' ``group``),
        ``class`` (int8: 0 inner, 1 middle, 2 outer, -1 threat), ``alerted`` (bool)
        and ``barrier`` (uint32, as the snapshots' column: 0, or the front of a
        barrier unit, 1 in the paper's single analysis, 1 to 4 in the clustered one)."""
        return _state(self._session.state(0))

    def metrics(self, frame: bool = False) -> Any:
        """The metrics of every step so far: column name to array, the columns of
        ``metrics.csv`` in its order (with several threat groups their per-group
        columns, ``first_detected_g`` -1 until detected; with the clustered analysis
        ``n_fronts``); with ``frame=True`` a pandas DataFrame."""
        cols = self._session.metrics(0)
        return _frame(cols) if frame else cols

    def analysis(self) -> Dict[str, Any]:
        """The threat analysis of the last step (``n_p, p_c, mu_d, sigma_d, kappa,
        i_threat, sigma_repel, beta_barrier, sigma_strength, rho_perception,
        barrier_active, d_threat, n_barrier``, and ``n_fronts`` with ``fronts``: one
        dict per barrier arc, ``n_p, p_c, kappa, i_threat, d_threat, sigma_repel,
        sigma_strength, n_barrier``; one front in the paper's single analysis, one per
        cluster of perceived threats with ``response.analysis = "clustered"``)."""
        return self._session.analysis(0)

    def summary(self) -> Dict[str, Any]:
        """What ``summary.json`` holds for the steps so far."""
        return json.loads(self._session.summary_json(0))

    def save(self, out_dir: PathLike, force: bool = False) -> None:
        """Writes the files ``skinswarm run`` writes (``metrics.csv``,
        ``summary.json``, ``run.json``, ``snapshots/``) into ``out_dir``; like
        the CLI, a non-empty directory raises ``FileExistsError`` unless ``force``."""
        self._session.save(0, os.fspath(out_dir), bool(force))

    def __repr__(self) -> str:
        """Scenario, backend and steps taken."""
        return f"Simulation({self.scenario.name!r}, backend={self.backend!r}, step={self.step_index})"


class Ensemble(_Base):
    """Independent simulations, one per scenario, stepped together in one set
    of buffers (each member's results are bit for bit those of its run alone on
    the same backend). The methods return one entry per member."""

    def __init__(self, scenarios: Iterable[Union[Scenario, PathLike]], backend: str = "auto") -> None:
        """Starts the members (all must have the same ``steps``)."""
        self.scenarios: List[Scenario] = [_scenario(s, None) for s in scenarios]
        if not self.scenarios:
            raise ValueError("Ensemble: needs at least one scenario")
        super().__init__(self.scenarios, backend)

    def __len__(self) -> int:
        """Members."""
        return len(self.scenarios)

    def state(self) -> List[Dict[str, np.ndarray]]:
        """Each member's agents (see :meth:`Simulation.state`)."""
        return [_state(self._session.state(m)) for m in range(len(self))]

    def metrics(self, frame: bool = False) -> List[Any]:
        """Each member's metrics (see :meth:`Simulation.metrics`)."""
        return [self._session.metrics(m) if not frame else _frame(self._session.metrics(m)) for m in range(len(self))]

    def analysis(self) -> List[Dict[str, Any]]:
        """Each member's threat analysis of the last step."""
        return [self._session.analysis(m) for m in range(len(self))]

    def summary(self) -> List[Dict[str, Any]]:
        """Each member's summary."""
        return [json.loads(self._session.summary_json(m)) for m in range(len(self))]

    def save(self, out_dir: PathLike, force: bool = False) -> List[str]:
        """Writes each member's files into ``out_dir/member_NNN``; returns the directories."""
        dirs = [os.path.join(os.fspath(out_dir), f"member_{m:03d}") for m in range(len(self))]
        for m, d in enumerate(dirs):
            self._session.save(m, d, bool(force))
        return dirs

    def __repr__(self) -> str:
        """Members, backend and steps taken."""
        return f"Ensemble({len(self)} members, backend={self.backend!r}, step={self.step_index})"


def sweep_members(path: PathLike) -> Tuple[List[Scenario], List[Tuple[Any, ...]]]:
    """The scenarios of the sweep file ``path``, one per point, and each point:
    ``(delta_d, f_scale_factor, seed)`` for a robustness sweep, ``(angle,
    analysis, seed)`` for a fronts sweep; pass the scenarios to :class:`Ensemble`."""
    members, points = _native.sweep_members(os.fspath(path))
    return [Scenario(m) for m in members], points


def render(sim: Simulation, size: Tuple[int, int] = (800, 600)) -> np.ndarray:
    """The frame of the simulation's current state that ``skinswarm run
    --frames`` would write, as an RGB ``uint8`` array of shape (height, width, 3)."""
    if not isinstance(sim, Simulation):
        raise TypeError(f"render: expected a Simulation, got {type(sim).__name__}")
    width, height = size
    return sim._session.render(int(width), int(height))


from ._experiments import METRICS, run_points, sweep, sweep_csv  # noqa: E402  (they use Scenario above)
