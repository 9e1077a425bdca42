"""Type stubs of the skinswarm package (see __init__.py for the docs)."""

import os
from concurrent.futures import Executor
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike[str]]

__version__: str
BACKENDS: Tuple[str, str, str]

class ScenarioError(ValueError):
    """A scenario file, overlay or override is invalid (the CLI's message)."""

    path: Optional[str]
    key: Optional[str]
    line: Optional[int]
    #: The design's row (run_points only).
    row: Optional[int]

class GpuError(RuntimeError):
    """The GPU backend failed; the message says what to do."""

class SimulationError(RuntimeError):
    """The state became non-finite (a blow-up) on either backend; the message names the step and cause."""

GROUPS: Tuple[str, str]

class Scenario:
    """A validated scenario: the parameters of one run."""

    @classmethod
    def load(cls, path: PathLike, overlays: Sequence[PathLike] = (), **overrides: Any) -> Scenario:
        """Loads a scenario file with overlays and dotted-key overrides."""
    def with_seed(self, seed: int) -> Scenario:
        """A copy with another seed."""
    def resolved(self) -> Dict[str, Any]:
        """Every key, defaults filled in, as a nested dict."""
    def to_toml(self) -> str:
        """The resolved scenario as TOML."""
    def validate(self) -> None:
        """Checks every value against its allowed range."""
    @property
    def name(self) -> str:
        """The scenario's name."""
    @property
    def path(self) -> str:
        """The file it was loaded from."""
    @property
    def steps(self) -> int:
        """Steps of a full run."""
    @property
    def seed(self) -> int:
        """The run's seed."""
    @property
    def n_defense(self) -> int:
        """Defense agents."""
    @property
    def n_threat(self) -> int:
        """Threat agents."""
    @property
    def n_agents(self) -> int:
        """All agents."""

class _Base:
    @property
    def backend(self) -> str:
        """``"cpu"`` or ``"gpu"``."""
    @property
    def adapter(self) -> Optional[str]:
        """The GPU adapter's name, None on the CPU."""
    @property
    def note(self) -> Optional[str]:
        """Which backend runs and why, in one line."""
    @property
    def step_index(self) -> int:
        """Steps taken so far."""
    @property
    def n_agents(self) -> int:
        """Agents in all (rows of ``external_force``)."""
    def step(self, n: int = 1, external_force: Optional[npt.ArrayLike] = None) -> None:
        """Advances ``n`` steps, optionally with an external force per agent."""
    def run(self, steps: Optional[int] = None, progress: bool = False) -> None:
        """Advances ``steps`` steps, or to the scenario's ``steps``."""

class Simulation(_Base):
    """One simulation of a scenario on a backend."""

    scenario: Scenario
    def __init__(self, scenario: Union[Scenario, PathLike], backend: str = "auto", seed: Optional[int] = None) -> None:
        """Starts the simulation at its initial state."""
    def state(self) -> Dict[str, np.ndarray]:
        """The agents by original id: ``pos``, ``vel`` (``(n_agents, dim)``), ``x, y, vx, vy``, ``group``, ``class``, ``alerted``, ``barrier``."""
    def metrics(self, frame: bool = False) -> Any:
        """The metrics columns (or a pandas DataFrame)."""
    def analysis(self) -> Dict[str, Any]:
        """The threat analysis of the last step."""
    def summary(self) -> Dict[str, Any]:
        """What ``summary.json`` holds."""
    def save(self, out_dir: PathLike, force: bool = False) -> None:
        """Writes the files ``skinswarm run`` writes."""

class Ensemble(_Base):
    """Independent simulations stepped together."""

    scenarios: List[Scenario]
    def __init__(self, scenarios: Iterable[Union[Scenario, PathLike]], backend: str = "auto") -> None:
        """Starts the members."""
    def __len__(self) -> int:
        """Members."""
    def state(self) -> List[Dict[str, np.ndarray]]:
        """Each member's agents."""
    def metrics(self, frame: bool = False) -> List[Any]:
        """Each member's metrics."""
    def analysis(self) -> List[Dict[str, Any]]:
        """Each member's threat analysis."""
    def summary(self) -> List[Dict[str, Any]]:
        """Each member's summary."""
    def save(self, out_dir: PathLike, force: bool = False) -> List[str]:
        """Writes each member's files into ``out_dir/member_NNN``."""

#: The final metrics of a run (the metric columns of sweep.csv).
METRICS: Tuple[str, ...]

Key = Union[str, Sequence[str]]

def run_points(
    scenario: Union[Scenario, PathLike],
    keys: Sequence[Key],
    X: npt.ArrayLike,
    metrics: Optional[Sequence[str]] = None,
    backend: str = "auto",
    executor: Optional[Executor] = None,
    seeds: Optional[Sequence[int]] = None,
    chunk_size: int = 256,
    overlays: Sequence[PathLike] = (),
) -> Dict[str, npt.NDArray[np.float64]]:
    """Runs an (n, k) design (a row per run, a column per dotted key or tuple of
    tied keys, applied as ``--set``); metric name to a float64 array in row order.
    Every row is checked first (ScenarioError with ``row`` and ``key``); chunks
    of at most ``chunk_size`` runs are ensembles, tasks of ``executor`` if given."""

def sweep(
    path: PathLike,
    backend: str = "auto",
    executor: Optional[Executor] = None,
    frame: bool = True,
    chunk_size: int = 256,
    overlays: Sequence[PathLike] = (),
    overrides: Sequence[str] = (),
) -> Any:
    """Runs a sweep file; its table (a DataFrame, or a dict of arrays with
    ``frame=False``): for [grid]/[points]/[sample] files the CLI's sweep.csv."""

def sweep_csv(
    path: PathLike,
    backend: str = "auto",
    executor: Optional[Executor] = None,
    chunk_size: int = 256,
    overlays: Sequence[PathLike] = (),
    overrides: Sequence[str] = (),
) -> str:
    """The text of sweep.csv for a general sweep file (the CLI's, byte for byte on the CPU)."""

def sweep_members(path: PathLike) -> Tuple[List[Scenario], List[Tuple[Any, ...]]]:
    """The sweep's scenarios and points."""

def render(sim: Simulation, size: Tuple[int, int] = (800, 600)) -> npt.NDArray[np.uint8]:
    """The frame the CLI would write, RGB (height, width, 3)."""
