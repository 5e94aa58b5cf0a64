"""The part of a parameter sweep that runs on a Dask worker.

It imports only the standard library and numpy, because a remote worker may not have this project
installed: the sweep ships this module's functions by value (cloudpickle) together with the generated
module's text and sidecar bytes, and the worker materialises them in a private temporary folder.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import sys
import tempfile
import time
from typing import Any

import numpy as np

#: One collected column, resolved on the client:
#: (column, kind "output" or "state", name, index, reducer, at, shape of one output sample).
Resolved = tuple
#: Status of a point whose simulation a Ctrl-C cut short: the sweep driver stops on it.
INTERRUPTED = "interrupted"


def _scratch() -> str | None:
    """A Dask worker's own local directory (removed with the worker, which ends without running atexit);
    the system's temporary folder elsewhere."""
    try:
        from distributed import get_worker

        return get_worker().local_directory
    except (ImportError, ValueError, AttributeError):
        return None


def load_payload(payload: dict[str, Any]):
    """Import a shipped generated module once per process (cached in sys.modules by its content key)."""
    key = f"_bondgraph_sweep_{payload['key']}"
    module = sys.modules.get(key)
    if module is not None:
        return module
    folder = tempfile.mkdtemp(prefix="bondgraph-sweep-", dir=_scratch())
    atexit.register(shutil.rmtree, folder, True)
    path = os.path.join(folder, f"{payload['stem']}.py")
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(payload["source"])
    if payload.get("sidecar") is not None:  # the generated Model reads <module>.npz beside its own file
        with open(os.path.join(folder, f"{payload['stem']}.npz"), "wb") as handle:
            handle.write(payload["sidecar"])
    spec = importlib.util.spec_from_file_location(key, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules[key] = module
    return module


def _time_first(values: np.ndarray, n_t: int, sample_shape: tuple) -> np.ndarray:
    """An output sampled over time as (n_t, *sample_shape), whichever layout simulate() returned."""
    if values.shape == (n_t, *sample_shape):
        return values
    if values.shape == (*reversed(sample_shape), n_t):
        return values.T
    raise ValueError(f"output of shape {values.shape} does not match {n_t} samples of shape {sample_shape}")


def reduce_series(t: np.ndarray, series: np.ndarray, reducer: str, at: float | None) -> float:
    """One number from a sampled time series (see bondgraph.sweep for the spec)."""
    if series.size == 0:
        return float("nan")
    if reducer == "final":
        return float(series[-1])
    if reducer == "initial":
        return float(series[0])
    if reducer == "max":
        return float(np.max(series))
    if reducer == "min":
        return float(np.min(series))
    if reducer == "argmax":
        return float(t[int(np.argmax(series))])
    if reducer == "argmin":
        return float(t[int(np.argmin(series))])
    if reducer == "mean":  # time average (trapezoidal), independent of how the samples are spaced
        if t[-1] == t[0]:
            return float(series[0])
        return float(np.sum(0.5 * (series[1:] + series[:-1]) * np.diff(t)) / (t[-1] - t[0]))
    if reducer == "at":
        return float(np.interp(at, t, series))
    raise ValueError(f"unknown reducer {reducer!r}")


def collect(result, specs: list[Resolved]) -> dict[str, float]:
    """The collected values of one simulation result."""
    values = {}
    n_t = len(result.t)
    for column, kind, name, index, reducer, at, sample_shape in specs:
        if kind == "state":
            series = np.asarray(result.y[result.state_names.index(name)], dtype=float)
        else:
            data = _time_first(np.asarray(result.outputs[name], dtype=float), n_t, tuple(sample_shape))
            series = data[(slice(None), *index)]
        values[column] = reduce_series(np.asarray(result.t, dtype=float), series, reducer, at)
    return values


def run_point(payload: dict[str, Any], params: dict[str, Any], options: dict[str, Any],
              specs: list[Resolved]) -> dict[str, Any]:
    """Construct Model(**params), simulate and collect; any failure is returned, never raised."""
    row: dict[str, Any] = {"status": "ok", "error": "", "nfev": None}
    started = time.perf_counter()
    try:
        module = load_payload(payload)
        errors = (module.ParameterError, module.SimulationError)
        started = time.perf_counter()  # a point's wall time leaves out the once-per-worker import
        try:
            model = module.Model(**params)
            options = dict(options)
            t_end = options.pop("t_end")
            result = model.simulate(t_end, **options)
            if result.stats.get("stopped_by") == "interrupt":  # Ctrl-C: the sweep stops, this point is not run
                row.update(status=INTERRUPTED, error="interrupted")
                return row
            if not result.stats.get("complete", True):  # its time limit: a partial run is not a result
                why = (f"time limit of {options['time_limit']:g} s" if result.stats.get("stopped_by") == "time_limit"
                       else "interrupt")
                raise module.SimulationError(f"{why} reached at t = {result.stats['stopped_at']:.6g} of {t_end:g} s")
            row.update(collect(result, specs))
            row["nfev"] = int(result.stats.get("nfev", 0))
        except errors as exc:
            row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # anything else (an import failure, a collect error) fails this point only
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    row["error"] = " ".join(str(row["error"]).split())
    row["wall_time"] = time.perf_counter() - started
    return row
