"""Designs of runs from Python: :func:`run_points` runs an ``(n, k)`` design
(one row per run, one column per dotted key) and returns the final metrics of
every run, in row order; with an executor the rows run as tasks of a few hundred
runs each. Every task is one ensemble of the library (each member bit for bit
its run alone), so the result does not depend on the executor or the chunking.

The tasks are module-level functions of picklable arguments (file paths and
``key=value`` strings), so any :class:`concurrent.futures.Executor` can run them:
a ``ThreadPoolExecutor`` (the GIL is released during the steps), a
``ProcessPoolExecutor``, ``dask.distributed.Client.get_executor()`` or Ray's.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

#: The final metrics of a run, as the columns of ``sweep.csv`` name them: every
#: value of ``summary.json``'s ``final`` but the step, ``ct`` (NaN: never
#: converged), ``max_rho_perception``, the mean radius of each class and
#: ``alert_latency`` (NaN: rho_perception never passed 0.9).
METRICS: Tuple[str, ...] = (
    "dsr", "caip", "lqi", "lqi_strict", "psi", "psi_radial", "psi_angular", "drur", "tdt", "ct",
    "rho_perception", "n_perceived", "kappa", "i_threat", "sigma_repel", "beta_barrier",
    "sigma_strength", "n_barrier", "core_intrusion", "max_rho_perception",
    "mean_radius_class_0", "mean_radius_class_1", "mean_radius_class_2", "alert_latency",
)

#: Runs per task (one ensemble) unless ``chunk_size`` says otherwise.
DEFAULT_CHUNK = 256

# A scenario source as the tasks take it: (path, overlays, resolved TOML text or None, base overrides).
Source = Tuple[str, List[str], Optional[str], List[str]]


def finals(summary: Dict[str, Any]) -> Dict[str, float]:
    """The :data:`METRICS` of one run's summary (``summary.json`` as a dict)."""
    last = summary["final"]
    out = {k: float(v) for k, v in last.items() if k != "step"}
    out["ct"] = math.nan if summary["ct"] is None else float(summary["ct"])
    out["max_rho_perception"] = float(summary["max_rho_perception"])
    for c, r in enumerate(summary["mean_radius_by_class"]):
        out[f"mean_radius_class_{c}"] = float(r)
    latency = summary.get("alert_latency")
    out["alert_latency"] = math.nan if latency is None else float(latency)
    return out


def _literal(value: Any) -> str:
    """A design value as the TOML literal of its ``--set`` override. Integral
    floats are written as integers (exactly as typed on the command line, and
    valid for integer keys); other floats as their shortest repr."""
    from . import _toml_literal

    if isinstance(value, np.generic):
        value = value.item()
    negative_zero = value == 0.0 and math.copysign(1.0, value) < 0 if isinstance(value, float) else False
    if isinstance(value, float) and value.is_integer() and abs(value) < 2.0**53 and not negative_zero:
        return str(int(value))
    return _toml_literal("value", value)


def _columns(keys: Sequence[Union[str, Sequence[str]]]) -> List[Tuple[str, ...]]:
    """Each column's keys: a dotted key, or a tuple of keys tied to the column's value."""
    cols: List[Tuple[str, ...]] = []
    for j, k in enumerate(keys):
        group = (k,) if isinstance(k, str) else tuple(k)
        if not group or not all(isinstance(x, str) and x for x in group):
            raise TypeError(f"keys[{j}]: {k!r}; expected a dotted key or a tuple of dotted keys tied to one column")
        cols.append(group)
    flat = [x for g in cols for x in g]
    dup = sorted({x for x in flat if flat.count(x) > 1})
    if dup:
        raise ValueError(f"keys: {', '.join(dup)} named more than once; tie keys to one column with a tuple")
    return cols


def _design(X: Any, n_cols: int) -> np.ndarray:
    a = np.asarray(X)
    if a.ndim != 2 or a.shape[1] != n_cols:
        raise ValueError(f"X: shape {a.shape}; expected (n, {n_cols}): one row per run, one column per key")
    return a


def _row_sets(cols: List[Tuple[str, ...]], row: np.ndarray, seed: Optional[int]) -> List[str]:
    sets = [f"{key}={_literal(v)}" for keys, v in zip(cols, row) for key in keys]
    if seed is not None:
        sets.append(f"seed={int(seed)}")
    return sets


def _source(scenario: Any, overlays: Sequence[Any]) -> Tuple[Source, Optional[int]]:
    """The tasks' scenario source and the seed a row takes when ``seeds`` is None."""
    from . import Scenario

    if isinstance(scenario, Scenario):
        if overlays:
            raise ValueError("overlays: pass them to Scenario.load (the scenario given is loaded already)")
        recipe = scenario._recipe
        if recipe is None:  # not loaded from a file (sweep_members): overrides apply over its resolved TOML
            return (scenario.path, [], scenario.to_toml(), []), scenario.seed
        path, ovs, sets = recipe
        return (os.path.abspath(path), [os.path.abspath(o) for o in ovs], None, list(sets)), scenario.seed
    # Absolute paths: a worker of an executor may run in another directory (the files must be there too).
    return (os.path.abspath(os.fspath(scenario)), [os.path.abspath(os.fspath(o)) for o in overlays], None, []), None


def _run_chunk(source: Source, rows: List[List[str]], backend: str, first_row: int) -> Tuple[List[str], str]:
    """One task: the rows' runs as one ensemble; each member's ``summary.json`` text."""
    path, overlays, text, base = source
    return _native.run_points(path, overlays, text, [base + r for r in rows], backend, first_row)


def run_chunks(
    source: Source,
    rows: List[List[str]],
    backend: str,
    executor: Any,
    chunk_size: int,
) -> List[Dict[str, Any]]:
    """Every row's summary (as a dict), in row order: the rows checked first
    (nothing runs if one is refused), then run in chunks of ``chunk_size``,
    as tasks of ``executor`` when one is given."""
    path, overlays, text, base = source
    _native.check_points(path, overlays, text, [base + r for r in rows], 0)
    starts = range(0, len(rows), chunk_size)
    if executor is None:
        parts = [_run_chunk(source, rows[s : s + chunk_size], backend, s) for s in starts]
    else:
        futures = [executor.submit(_run_chunk, source, rows[s : s + chunk_size], backend, s) for s in starts]
        parts = [f.result() for f in futures]
    return [json.loads(t) for texts, _used in parts for t in texts]


def run_points(
    scenario: Any,
    keys: Sequence[Union[str, Sequence[str]]],
    X: Any,
    metrics: Optional[Sequence[str]] = None,
    backend: str = "auto",
    executor: Any = None,
    seeds: Optional[Sequence[int]] = None,
    chunk_size: int = DEFAULT_CHUNK,
    overlays: Sequence[Any] = (),
) -> Dict[str, np.ndarray]:
    """Runs the design ``X`` and returns its final metrics: metric name to a
    float64 array in row order (``ct`` NaN where a run never converged).

    ``scenario`` is a :class:`Scenario` (loaded with its overlays and
    overrides; each row is loaded again from the same file with the row's
    overrides after them) or a path (with ``overlays``). ``keys`` names the
    columns of ``X`` (shape ``(n, k)``): dotted keys as ``--set`` takes them
    (``"defense.v_max"``, ``"defense.c1a[2][2]"``), or a tuple of keys that
    take the column's value together (``("defense.c1a[0][0]",
    "defense.c1a[1][1]")``). Each row runs as ``skinswarm run SCENARIO --set
    KEY=VALUE ... --seed SEED`` would: integral values are written as integers
    (so integer keys take them), other floats in their shortest form; an
    object array may hold booleans and strings (``"model"``). ``metrics``:
    names from :data:`METRICS` (None: all). ``seeds``: one seed per row (None:
    the scenario's seed for every row, or a ``"seed"`` column).

    Every row is checked before anything runs: a value out of its key's range,
    an unknown key or a wrong type raises :class:`ScenarioError` naming the row
    (its ``row`` attribute) and the key. The rows run in chunks of at most
    ``chunk_size`` runs, each chunk one ensemble; with ``executor`` (any
    :class:`concurrent.futures.Executor`) each chunk is one task. Each run's
    values are bit for bit its run alone, so the result is the same whatever
    the executor and the chunking. All rows must have the same ``steps``.
    """
    from . import _check_backend

    _check_backend(backend)
    names = list(METRICS) if metrics is None else list(metrics)
    unknown = [m for m in names if m not in METRICS]
    if unknown:
        raise ValueError(f"metrics: unknown {', '.join(map(repr, unknown))}; allowed: {', '.join(METRICS)}")
    _chunks(0, chunk_size)  # checks it
    cols = _columns(keys)
    a = _design(X, len(cols))
    if seeds is not None:
        seeds = list(seeds)
        if len(seeds) != a.shape[0]:
            raise ValueError(f"seeds: {len(seeds)} seeds for {a.shape[0]} rows; expected one seed per row")
        if any(k == "seed" for g in cols for k in g):
            raise ValueError("seeds: `seed` is a column of X as well; give the seeds one way")
    source, own_seed = _source(scenario, overlays)
    if any(k == "seed" for g in cols for k in g):
        own_seed = None  # the column sets it
    row_seeds = seeds if seeds is not None else [own_seed] * a.shape[0]
    rows = [_row_sets(cols, a[r], row_seeds[r]) for r in range(a.shape[0])]
    summaries = run_chunks(source, rows, backend, executor, chunk_size)
    table = [finals(s) for s in summaries]
    return {m: np.array([t[m] for t in table], dtype=np.float64) for m in names}


def _sweep_chunk(
    token: str, path: str, overlays: List[str], sets: List[str], indices: List[int], backend: str
) -> Tuple[List[str], str]:
    """One task of a general sweep: the runs ``indices`` as ensembles; their lines of ``sweep.csv``."""
    return _native.sweep_lines(token, path, overlays, sets, indices, backend)


def _old_sweep_chunk(
    path: str, overlays: List[str], sets: List[str], indices: List[int], backend: str
) -> Dict[str, Any]:
    """One task of a robustness or fronts sweep: the points ``indices``' columns."""
    cols, _used = _native.sweep(path, backend, overlays, sets, indices)
    return {k: np.asarray(v) for k, v in cols.items()}


def _submit_all(executor: Any, fn: Any, chunks: List[List[int]], *args: Any) -> List[Any]:
    """``fn(*args[:-1], chunk, args[-1])`` for every chunk, in chunk order; as tasks of ``executor`` if given."""
    head, backend = list(args[:-1]), args[-1]
    if executor is None:
        return [fn(*head, c, backend) for c in chunks]
    futures = [executor.submit(fn, *head, c, backend) for c in chunks]
    return [f.result() for f in futures]


def sweep_csv(
    path: Any,
    backend: str = "auto",
    executor: Any = None,
    chunk_size: int = DEFAULT_CHUNK,
    overlays: Sequence[Any] = (),
    overrides: Sequence[str] = (),
) -> str:
    """The text of ``sweep.csv`` for the general sweep file ``path`` (``[grid]``,
    ``[points]`` or ``[sample]``): the whole sweep checked first (a bad key or
    value raises :class:`ScenarioError` naming the file, line and key, and
    nothing runs), then its runs in chunks of at most ``chunk_size``, each
    chunk a task of ``executor`` when one is given (each chunk's runs with one
    step count are one ensemble). On the CPU backend the text equals the CLI's
    ``skinswarm sweep`` file byte for byte, whatever the executor and chunking."""
    p, ovs, sets = _sweep_args(path, overlays, overrides)
    kind, n, header = _native.sweep_plan(p, ovs, sets)
    if kind != "general":
        raise ValueError(f"{p}: a {kind} sweep file; sweep_csv() takes [grid], [points] and [sample] sweeps (use sweep())")
    return _general_csv(p, ovs, sets, n, header, backend, executor, chunk_size)


def _sweep_args(path: Any, overlays: Sequence[Any], overrides: Sequence[str]) -> Tuple[str, List[str], List[str]]:
    """The sweep file and overlays as absolute paths (for workers elsewhere), the overrides as strings."""
    return os.path.abspath(os.fspath(path)), [os.path.abspath(os.fspath(o)) for o in overlays], [str(x) for x in overrides]


def _chunks(n: int, chunk_size: int) -> List[List[int]]:
    if not isinstance(chunk_size, int) or not 1 <= chunk_size <= 100_000:
        raise ValueError(f"chunk_size: {chunk_size!r}; allowed: an integer in 1..=100000 runs per task")
    return [list(range(s, min(s + chunk_size, n))) for s in range(0, n, chunk_size)]


def _general_csv(
    p: str, ovs: List[str], sets: List[str], n: int, header: str, backend: str, executor: Any, chunk_size: int
) -> str:
    import uuid

    # The token lets a worker that runs several chunks of this call load the plan once.
    parts = _submit_all(executor, _sweep_chunk, _chunks(n, chunk_size), uuid.uuid4().hex, p, ovs, sets, backend)
    return header + "\n" + "".join(line + "\n" for lines, _used in parts for line in lines)


#: The metrics that are counts (int64 columns); every other metric is float64.
COUNTS = ("n_perceived", "n_barrier", "core_intrusion")


def _metric_dtypes() -> Dict[str, Any]:
    return {m: (np.int64 if m in COUNTS else np.float64) for m in METRICS}


def _column(name: str, cells: List[str]) -> np.ndarray:
    """A column of ``sweep.csv``: a metric as float64 (``never`` in ``ct``: NaN;
    the counts int64); a key or the seed as ``pandas.read_csv`` types it: int64
    if every cell is an integer, float64 if every cell is a number, else the strings."""
    if name in METRICS:
        if name in COUNTS:
            return np.array([int(c) for c in cells], dtype=np.int64)
        return np.array([math.nan if c == "never" else float(c) for c in cells], dtype=np.float64)
    for dtype in (np.int64, np.float64):
        try:
            return np.array([int(c) if dtype is np.int64 else float(c) for c in cells], dtype=dtype)
        except ValueError:
            continue
    return np.array(cells)


def table(text: str, frame: bool) -> Any:
    """``sweep.csv``'s text as a DataFrame (``pandas.read_csv`` of it, ``never``
    in ``ct`` read as NaN, the metrics float64 but the counts int64) or, with
    ``frame=False``, a dict of arrays typed the same way."""
    import csv
    import io

    if frame:
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("sweep(frame=True) needs pandas: pip install pandas, or pass frame=False") from e
        return pd.read_csv(
            io.StringIO(text),
            na_values={"ct": ["never"], "alert_latency": ["never"]},
            keep_default_na=False,
            dtype=_metric_dtypes(),
        )
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    return {name: _column(name, [r[j] for r in body]) for j, name in enumerate(header)}


def sweep(
    path: Any,
    backend: str = "auto",
    executor: Any = None,
    frame: bool = True,
    chunk_size: int = DEFAULT_CHUNK,
    overlays: Sequence[Any] = (),
    overrides: Sequence[str] = (),
) -> Any:
    """Runs the sweep file ``path`` (``skinswarm sweep``) and returns its table,
    one row per run: a pandas DataFrame, or with ``frame=False`` a dict of
    NumPy arrays.

    A general sweep file (``[grid]``, ``[points]``, ``[sample]``): the table
    of the CLI's ``sweep.csv`` for the same file (``pandas.read_csv`` of the
    text :func:`sweep_csv` returns, in run order; ``ct`` NaN where the CLI
    writes ``never``): a column per key as written, ``seed``, then every final
    metric (:data:`METRICS`). A robustness sweep: ``delta_d, f_scale_factor,
    seed, lqi, ct``; a fronts sweep: ``angle, analysis, seed, dsr, caip, drur,
    drur_avg, first_detected_0, first_detected_1`` (-1: never detected),
    ``core_steps_0, core_steps_1``; both in the sweep's point order.

    The whole sweep is checked before anything runs. The runs go in chunks of
    at most ``chunk_size``, each chunk a task of ``executor`` (any
    :class:`concurrent.futures.Executor`) when one is given; the result is the
    same whatever the executor and chunking. ``overlays`` and ``overrides``
    (``"key=value"`` strings) apply as the CLI's ``--overlay`` and ``--set``.
    """
    from . import _check_backend, _frame

    _check_backend(backend)
    p, ovs, sets = _sweep_args(path, overlays, overrides)
    kind, n, header = _native.sweep_plan(p, ovs, sets)
    if kind == "general":
        return table(_general_csv(p, ovs, sets, n, header, backend, executor, chunk_size), frame)
    parts = _submit_all(executor, _old_sweep_chunk, _chunks(n, chunk_size), p, ovs, sets, backend)
    cols = {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}
    for k in COUNTS:
        if k in cols:
            cols[k] = cols[k].astype(np.int64)
    return _frame(cols) if frame else cols
