"""Parameter sweeps: run a generated simulator over a Cartesian grid on Dask and collect one table.

Grid names are run-time parameters of the generated module (each point is ``Model(**params)`` on a
worker). Given a model file, a grid name may also be an argument of ``build()`` that changes the graph
(such as the sphere scene's ``height``): the model is then compiled once per distinct value, on the client.

What goes in the table is chosen by collect specs, ``NAME[INDEX][:REDUCER]``:

* ``NAME`` is an output of the model (``result.outputs``) or a state name (``spring.q``,
  ``ball.position.x[2]``: a state name is matched whole, brackets included).
* ``[INDEX]`` picks a component of a vector or per-lane output: ``cm[2]``, ``contact_forces[12,2]``.
  A vector output given without an index is expanded into one column per component (up to 16).
* ``REDUCER`` turns the time series into one number: ``final`` (the default), ``initial``, ``min``,
  ``max``, ``mean`` (time average), ``argmin`` / ``argmax`` (the time of the extremum), ``at=T`` (the
  value at time T, sampled exactly there).

The default, without specs: the final values of the scalar outputs, or of the first four states when the
model has no outputs. The generated module is used through its public API only (``Model``, ``simulate``,
``ParameterError``, ``SimulationError``, ``SCENE``, ``PARAMETERS``, ``state_names``, ``outputs``).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import itertools
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TextIO

import numpy as np

from bondgraph_runtime import ModuleLoadError, load_module

from . import _sweep_worker as worker
from .language.errors import BondGraphError
from .language.files import atomic_write
from .language.names import one_line

REDUCERS = ("final", "initial", "min", "max", "mean", "argmin", "argmax", "at")
MAX_EXPANDED = 16
DEFAULT_STATES = 4
#: Exit status of ``bondgraph sweep`` when the table was written but some points failed.
EXIT_POINTS_FAILED = 1
#: Status of a point a Ctrl-C stopped before it finished (its row is in the table, marked so).
NOT_RUN = "not run"


class SweepError(BondGraphError):
    """Bad sweep input: a grid name, a value, a collect spec, an output path or a scheduler."""


# ----------------------------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class Collect:
    """One collect spec: ``name``, an optional component ``index``, a ``reducer`` (and its time ``at``)."""

    name: str
    index: tuple[int, ...] | None = None
    reducer: str = "final"
    at: float | None = None

    @property
    def column(self) -> str:
        index = "" if self.index is None else "[" + ",".join(map(str, self.index)) + "]"
        reducer = f"at={self.at:g}" if self.reducer == "at" else self.reducer
        return f"{self.name}{index}:{reducer}"


_SPEC = re.compile(r"^(?P<name>[^:\[\]]+?)(?:\[(?P<index>[^\]]*)\])?(?::(?P<reducer>.+))?$")


def parse_collect(text: str) -> Collect:
    """``"cm[2]:min"`` -> Collect("cm", (2,), "min"); a malformed spec is a SweepError naming it."""
    match = _SPEC.match(text.strip())
    if not match:
        raise SweepError(f"--collect '{text}': expected NAME[INDEX][:REDUCER], e.g. cm[2]:max")
    name, index_text, reducer = match["name"].strip(), match["index"], (match["reducer"] or "final").strip()
    index = None
    if index_text is not None:
        try:
            index = tuple(int(part) for part in index_text.split(","))
        except ValueError:
            raise SweepError(f"--collect '{text}': index '[{index_text}]' must be integers, e.g. [2] or [12,2]"
                             ) from None
    at = None
    if reducer.startswith("at="):
        try:
            at = float(reducer[3:])
        except ValueError:
            raise SweepError(f"--collect '{text}': 'at=' needs a time in seconds, e.g. at=0.5") from None
        if not math.isfinite(at) or at < 0:
            raise SweepError(f"--collect '{text}': time {reducer[3:]} must be finite and >= 0")
        reducer = "at"
    elif reducer not in REDUCERS:
        raise SweepError(f"--collect '{text}': unknown reducer '{reducer}' (known: "
                         f"{', '.join(r for r in REDUCERS if r != 'at')}, at=T)")
    return Collect(name, index, reducer, at)


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``["h=0.06,0.08", "mu=0:1:3"]`` -> {"h": ["0.06", "0.08"], "mu": ["0", "0.5", "1"]} (values as text;
    ``START:STOP:N`` is N evenly spaced values, both ends included)."""
    grid: dict[str, list[str]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name or not text.strip():
            raise SweepError(f"--grid '{item}': expected NAME=v1,v2,... or NAME=START:STOP:N")
        if name in grid:
            raise SweepError(f"--grid '{name}' given twice")
        if text.count(":") == 2 and "," not in text:
            start, stop, count = text.split(":")
            try:
                values = [repr(float(v)) for v in np.linspace(float(start), float(stop), int(count))]
            except ValueError:
                raise SweepError(f"--grid '{item}': START:STOP:N needs two numbers and a count") from None
            if not values:
                raise SweepError(f"--grid '{item}': N must be at least 1")
        else:
            values = [v.strip() for v in text.split(",")]
            if any(not v for v in values):
                raise SweepError(f"--grid '{item}': empty value")
        grid[name] = values
    return grid


# ----------------------------------------------------------------------------------------- the target
@dataclass
class Compiled:
    """One generated module: what is shipped to the workers, and its import on the client."""

    payload: dict[str, Any]
    module: Any
    specs: list[tuple] = field(default_factory=list)
    error: str = ""  # a structural combination that did not compile: its points fail with this


def _payload(stem: str, source: str, sidecar: bytes | None) -> dict[str, Any]:
    """What a worker gets: the module with the runtime inlined (a remote worker needs numpy, scipy and dask
    only, not this project), its sidecar, and a key naming both."""
    from codegen import StandaloneError, inline_runtime

    try:
        source = inline_runtime(source)
    except StandaloneError:
        pass  # standalone already, or not a module of ours: shipped as it is (the client imported it already)
    digest = hashlib.sha256(source.encode() + (sidecar or b"")).hexdigest()[:16]
    return {"stem": stem, "source": source, "sidecar": sidecar, "key": digest}


def _from_files(path: Path) -> Compiled:
    try:
        module = load_module(path)
    except ModuleLoadError as exc:
        raise SweepError(str(exc)) from None
    npz = path.with_suffix(".npz")
    payload = _payload(path.stem, path.read_text(), npz.read_bytes() if npz.exists() else None)
    return Compiled(payload, module)


def _from_obtained(obtained) -> Compiled:
    """A module from the compile cache (or a fresh compile): its verified text and its sidecar."""
    npz = obtained.path.with_suffix(".npz")
    payload = _payload(obtained.path.stem, obtained.source.decode(), npz.read_bytes() if npz.exists() else None)
    return Compiled(payload, worker.load_payload(payload))  # imported here the way a worker imports it


def is_model_file(path: Path) -> bool:
    """A model file defines build(); anything else is taken for a generated module."""
    try:
        return "def build(" in path.read_text(errors="replace")
    except OSError:
        raise SweepError(f"'{path}' not found") from None


@dataclass
class Plan:
    """The grid split into run-time and structural names, and one compiled module per structural value."""

    names: list[str]
    runtime: dict[str, list[float]]
    structural: dict[str, list[Any]]
    modules: dict[tuple, Compiled]

    def points(self) -> list[dict[str, Any]]:
        values = [self.runtime[n] if n in self.runtime else self.structural[n] for n in self.names]
        return [dict(zip(self.names, combo)) for combo in itertools.product(*values)]

    def module_for(self, point: dict[str, Any]) -> Compiled:
        return self.modules[tuple(point[n] for n in self.structural)]


def _numbers(name: str, values: list[str]) -> list[float]:
    out = []
    for text in values:
        try:
            out.append(float(text))
        except ValueError:
            raise SweepError(f"--grid {name}: '{text}' is not a number") from None
    return out


def _check_runtime(name: str, module, where: str) -> None:
    if name in getattr(module, "LANE_PARAMETERS", []):
        raise SweepError(f"--grid {name}: a per-instance (array) parameter of {where} cannot be swept")
    if name in getattr(module, "STRUCTURAL_PARAMETERS", {}):
        raise SweepError(f"--grid {name}: changes the graph of {where}; sweep the model file instead, "
                         f"which is compiled once per value")
    if name not in module.PARAMETERS:
        known = ", ".join(module.PARAMETERS) or "none"
        raise SweepError(f"--grid {name}: not a run-time parameter of {where} (known: {known})")


def plan(path: Path, grid: dict[str, list[str]], progress: TextIO | None = None, use_cache: bool = True) -> Plan:
    """Check the grid names against the model and compile what is needed (once per structural value, or
    reused from the compile cache unless ``use_cache`` is False: bondgraph/cache.py), saying so on
    ``progress``: a scene's compile takes seconds."""
    if not grid:
        raise SweepError("no --grid given: name at least one parameter, e.g. --grid k=50,100")
    if not is_model_file(path):
        compiled = _from_files(path)
        for name in grid:
            _check_runtime(name, compiled.module, f"'{path.name}'")
        return Plan(list(grid), {n: _numbers(n, v) for n, v in grid.items()}, {}, {(): compiled})

    from .language.loader import convert, load_model

    base = load_model(path)
    runtime_names = {p for p, spec in base.graph.parameters.items() if spec.lanes == 1}
    runtime, structural = {}, {}
    for name, values in grid.items():
        if name in runtime_names:
            runtime[name] = _numbers(name, values)
        elif name in base.defaults:
            structural[name] = [convert(name, v, base.defaults[name]) for v in values]
        elif name in base.graph.parameters:
            raise SweepError(f"--grid {name}: a per-instance (array) parameter of '{path.name}' cannot be swept")
        else:
            known = ", ".join(sorted(runtime_names | set(base.defaults))) or "none"
            raise SweepError(f"--grid {name}: not a parameter of '{path.name}' (known: {known})")
    from .cache import compiled_module

    modules: dict[tuple, Compiled] = {}
    for combo in itertools.product(*structural.values()):
        overrides = dict(zip(structural, combo))
        what = f"{path.name} ({_describe(overrides)})" if overrides else path.name
        started = time.perf_counter()
        try:
            with compiled_module(path, {k: str(v) for k, v in overrides.items()}, use_cache=use_cache,
                                 load=None if overrides else (lambda: base)) as obtained:
                modules[combo] = _from_obtained(obtained)
            note = (f"reused compiled module of {what} (source hash {obtained.source_hash})" if obtained.reused
                    else obtained.note(what))
        except BondGraphError as exc:
            modules[combo] = Compiled({}, None, error=f"{type(exc).__name__}: {exc}")
            note = f"failed {what} in {time.perf_counter() - started:.1f} s"
        if progress is not None:
            print(f"sweep: {note}", file=progress, flush=True)
    if all(c.module is None for c in modules.values()):
        raise SweepError(next(iter(modules.values())).error)
    return Plan(list(grid), runtime, structural, modules)


# ------------------------------------------------------------------------------------------- resolving
def _sample_shapes(module) -> tuple[dict[str, tuple], list[str]]:
    try:
        model = module.Model()
        sample = model.outputs(0.0, model.x0)
    except getattr(module, "SidecarError", ()) as exc:  # missing, corrupt or stale: names the file already
        raise SweepError(str(exc)) from None
    except Exception as exc:
        raise SweepError(f"cannot evaluate the outputs of Model() at its defaults: {type(exc).__name__}: {exc}"
                         ) from None
    return {k: np.shape(v) for k, v in sample.items()}, list(model.state_names)


def default_collect(module) -> list[Collect]:
    """Final values of the scalar outputs, or of the first few states when there are none."""
    shapes, states = _sample_shapes(module)
    scalars = [Collect(k) for k, shape in shapes.items() if shape == ()]
    return scalars or [Collect(s) for s in states[:DEFAULT_STATES]]


def resolve(specs: list[Collect], module, where: str) -> list[tuple]:
    """Check specs against a module's outputs and states; expand unindexed vector outputs."""
    shapes, states = _sample_shapes(module)
    resolved = []
    for spec in specs:
        whole = spec.name + ("" if spec.index is None else "[" + ",".join(map(str, spec.index)) + "]")
        if whole in states and whole not in shapes:
            resolved.append((spec.column, "state", whole, (), spec.reducer, spec.at, ()))
            continue
        if spec.name not in shapes:
            raise SweepError(f"--collect {spec.column}: '{spec.name}' is neither an output nor a state of "
                             f"{where} (outputs: {', '.join(shapes) or 'none'}; states: "
                             f"{', '.join(states[:6])}{' ...' if len(states) > 6 else ''})")
        shape = shapes[spec.name]
        if spec.index is None:
            indices = list(np.ndindex(*shape)) if shape else [()]
            if len(indices) > MAX_EXPANDED:
                raise SweepError(f"--collect {spec.column}: output '{spec.name}' has {len(indices)} components "
                                 f"{shape}; pick one with an index, e.g. {spec.name}[{','.join('0' * len(shape))}]")
        else:
            if len(spec.index) != len(shape) or any(not 0 <= i < n for i, n in zip(spec.index, shape)):
                raise SweepError(f"--collect {spec.column}: index {list(spec.index)} does not fit output "
                                 f"'{spec.name}' of shape {shape}")
            indices = [spec.index]
        for index in indices:
            column = Collect(spec.name, index if shape else None, spec.reducer, spec.at).column
            resolved.append((column, "output", spec.name, tuple(index), spec.reducer, spec.at, shape))
    return resolved


# ---------------------------------------------------------------------------------------------- running
@dataclass
class SweepResult:
    """One row per grid point (in grid order) and the table's column order."""

    rows: list[dict[str, Any]]
    columns: list[str]
    grid: list[str]
    collected: list[str]
    wall_time: float
    workers: int
    #: True when Ctrl-C stopped the sweep: the points it did not finish have status NOT_RUN.
    interrupted: bool = False

    @property
    def failed(self) -> int:
        """Points that did not give a result: failed or not run."""
        return sum(row["status"] != "ok" for row in self.rows)

    @property
    def not_run(self) -> int:
        return sum(row["status"] == NOT_RUN for row in self.rows)

    @property
    def complete(self) -> bool:
        return not self.not_run

    def to_dataframe(self, index: bool = False):
        """The table as a pandas DataFrame: one row per grid point in grid order, the columns of the CSV (grid
        names, collected values, status, error, wall_time, nfev). Collected values and wall_time are float64,
        NaN where a point failed or did not run; nfev is a nullable integer (``<NA>`` there); status and error
        are strings (error None for a point that ran). ``attrs`` holds ``grid``, ``collected`` and
        ``complete``. ``index=True`` puts the grid names in a (Multi)Index, so that ``df.to_xarray()`` gives
        one array per column over the grid (xarray installed). Needs pandas (``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            raise SweepError("SweepResult.to_dataframe needs pandas (pip install pandas); or use table_csv or "
                             "write_table") from None
        data = {}
        for c in self.columns:
            values = [row[c] for row in self.rows]
            if c in self.collected or c == "wall_time":
                data[c] = pd.array([math.nan if v is None else float(v) for v in values], dtype="float64")
            elif c == "nfev":
                data[c] = pd.array([None if v is None else int(v) for v in values], dtype="Int64")
            elif c in ("status", "error"):
                data[c] = pd.Series(values, dtype="object")
            else:
                data[c] = values
        frame = pd.DataFrame(data, columns=self.columns)
        if index and self.grid:
            frame = frame.set_index(self.grid)
        frame.attrs.update(grid=list(self.grid), collected=list(self.collected), complete=self.complete)
        return frame


def check_flags(t_end=None, samples=None, at_times=(), time_limit=None) -> None:
    """What simulation_options checks of the command line alone: done once more before the model is
    compiled (which may take many seconds), so that a bad flag is refused at once."""
    if time_limit is not None and not time_limit > 0:
        raise SweepError(f"--time-limit {time_limit:g}: must be positive seconds")
    if samples is not None and int(samples) < 2:
        raise SweepError(f"--samples {int(samples)}: need at least 2")
    late = [t for t in at_times if t_end is not None and t > t_end]
    if late:
        raise SweepError(f"--collect ...:at={late[0]:g} is after --t-end {t_end:g}")


def simulation_options(module, t_end=None, method=None, rtol=None, atol=None, samples=None,
                       at_times=(), time_limit=None, unscaled_atol=False) -> dict[str, Any]:
    """simulate() keywords: the command line over the module's SCENE, like ``bondgraph run``."""
    check_flags(t_end, samples, at_times, time_limit)
    from bondgraph_runtime.settings import SettingsError, check_integration_settings

    scene = dict(getattr(module, "SCENE", {}) or {})
    t_end = t_end if t_end is not None else scene.get("t_end", 1.0)
    rtol = rtol if rtol is not None else scene.get("rtol", 1e-6)
    atol = atol if atol is not None else scene.get("atol", 1e-9)
    try:  # the checks simulate() makes, here once for the whole grid rather than as a failure per point
        checked = check_integration_settings(t_end=t_end, rtol=rtol, atol=atol, flags=True)
    except SettingsError as exc:
        raise SweepError(str(exc)) from None
    t_end = checked["t_end"]
    late = [t for t in at_times if t > t_end]
    if late:
        raise SweepError(f"--collect ...:at={late[0]:g} is after --t-end {t_end:g}")
    n = int(samples if samples is not None else scene.get("n_eval", 1001))
    if n < 2:
        raise SweepError(f"--samples {n}: need at least 2")
    t_eval = np.union1d(np.linspace(0.0, t_end, n), np.asarray(at_times, dtype=float))
    options = {"t_end": t_end, "method": method or scene.get("method", "RK45"),
               "rtol": rtol, "atol": atol, "t_eval": t_eval}
    if "max_step" in scene:
        options["max_step"] = scene["max_step"]
    options["scale_atol"] = not unscaled_atol and scene.get("scale_atol", True)
    if time_limit is not None:
        options["time_limit"] = float(time_limit)
    return options


def _describe(point: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items())


def _client(scheduler: str | None, workers: int):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("the sweep needs dask.distributed: pip install 'dask[distributed]'") from None
    import logging

    import cloudpickle

    cloudpickle.register_pickle_by_value(worker)  # workers need not have this project installed
    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({type(exc).__name__}: {exc})") from None
    with _workers_ignore_ctrl_c():
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """Start the local cluster's worker processes with SIGINT ignored (an ignored signal stays ignored in a
    spawned child): a Ctrl-C at the terminal reaches the whole process group, and only this driver should
    act on it (cancel the points, write the partial table), not every worker with a traceback of its own.
    A Ctrl-C during the cluster's start (a second or two) is ignored as well."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_sweep(plan_: Plan, specs: list[Collect] | None, options_fn: Callable[[Any], dict[str, Any]], *,
              scheduler: str | None = None, workers: int | None = None, client=None,
              progress: TextIO | bool = True) -> SweepResult:
    """Run every grid point; ``workers=0`` runs them one by one in this process (no Dask), ``client`` uses
    an existing dask.distributed Client. A failed point is a row with status 'failed', never an exception.
    Progress goes to ``progress`` (True: stderr; False: nowhere).

    Ctrl-C (KeyboardInterrupt) stops the whole sweep: pending points are cancelled, the cluster is stopped,
    and the result (``interrupted`` True) keeps the rows of the points done; the others have status
    NOT_RUN."""
    stream = sys.stderr if progress is True else (progress or None)
    started = time.perf_counter()
    points = plan_.points()
    columns: list[str] = []
    for key, compiled in plan_.modules.items():
        if compiled.module is None:
            continue
        where = f"'{compiled.payload['stem']}'" + (f" ({_describe(dict(zip(plan_.structural, key)))})"
                                                   if key else "")
        compiled.specs = resolve(specs if specs else default_collect(compiled.module), compiled.module, where)
        columns += [s[0] for s in compiled.specs if s[0] not in columns]
    first = next(c for c in plan_.modules.values() if c.module is not None)
    options = options_fn(first.module)
    tasks = [(i, p, plan_.module_for(p)) for i, p in enumerate(points)]
    rows: list[dict[str, Any] | None] = [None] * len(points)

    def done(i: int, row: dict[str, Any]) -> None:
        rows[i] = {**points[i], **row}
        n_done = sum(r is not None for r in rows)
        n_failed = sum(r is not None and r["status"] != "ok" for r in rows)
        if stream is not None:
            if row["status"] != "ok":
                print(f"sweep: point {i + 1} ({_describe(points[i])}) failed: {one_line(row['error'])}", file=stream)
            print(f"sweep: {n_done}/{len(points)} points done, {n_failed} failed "
                  f"({time.perf_counter() - started:.1f} s)", file=stream, flush=True)

    pending = []
    for i, point, compiled in tasks:
        if compiled.module is None:
            done(i, {"status": "failed", "error": compiled.error, "nfev": None, "wall_time": 0.0})
        else:
            pending.append((i, point, compiled))
    n_workers = 0
    interrupted = False
    if workers == 0 and client is None and not scheduler:
        try:
            for i, point, compiled in pending:
                runtime = {k: v for k, v in point.items() if k in plan_.runtime}
                row = worker.run_point(compiled.payload, runtime, options, compiled.specs)
                if row["status"] == worker.INTERRUPTED:  # simulate() caught the Ctrl-C and returned early
                    raise KeyboardInterrupt
                done(i, row)
        except KeyboardInterrupt:
            interrupted = True
    elif pending:
        cluster = None
        owned = client is None
        futures: dict[Any, int] = {}
        try:
            if owned:
                count = workers or os.cpu_count() or 2
                client, cluster = _client(scheduler, min(count, len(pending)))
            else:
                import cloudpickle

                cloudpickle.register_pickle_by_value(worker)
            from distributed import as_completed

            n_workers = len(client.scheduler_info().get("workers", {}))
            shipped = {id(c): client.scatter([c.payload], broadcast=True)[0] for _, _, c in pending}
            futures = {}
            for i, point, compiled in pending:
                runtime = {k: v for k, v in point.items() if k in plan_.runtime}
                future = client.submit(worker.run_point, shipped[id(compiled)], runtime, options, compiled.specs,
                                       pure=False)
                futures[future] = i
            for future in as_completed(futures):
                try:
                    row = future.result()
                except Exception as exc:  # the worker died or the task could not run
                    row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "nfev": None,
                           "wall_time": float("nan")}
                if row["status"] != worker.INTERRUPTED:  # a worker that got the Ctrl-C: its point is not run
                    done(futures[future], row)
        except KeyboardInterrupt:
            interrupted = True
            if client is not None and futures:
                try:
                    client.cancel(list(futures))
                except Exception:  # noqa: BLE001 - closing the client below cancels them as well
                    pass
        finally:
            if owned and client is not None:
                client.close()
                if cluster is not None:
                    cluster.close()
    if interrupted and stream is not None:
        print(f"sweep: interrupted; {sum(r is None for r in rows)} of {len(points)} points not run", file=stream,
              flush=True)
    for i, row in enumerate(rows):
        if row is None:
            rows[i] = {**points[i], "status": NOT_RUN, "error": "the sweep was interrupted before this point ran"}
    table_columns = list(plan_.names) + columns + ["status", "error", "wall_time", "nfev"]
    full = [{c: r.get(c) for c in table_columns} for r in rows]  # failed points have no collected values
    return SweepResult(full, table_columns, list(plan_.names), columns, time.perf_counter() - started, n_workers,
                       interrupted)


# ----------------------------------------------------------------------------------------------- output
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def table_csv(result: SweepResult) -> str:
    """The table as CSV text (floats in full precision, so it loads back exactly; empty cells for none)."""
    import csv

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(result.columns)
    for row in result.rows:
        writer.writerow([_cell(row[c]) for c in result.columns])
    return buffer.getvalue()


def check_output(path: Path) -> None:
    """Refuse an output the sweep could not write, before running it."""
    if path.suffix.lower() == ".csv":
        return
    if path.suffix.lower() == ".parquet":
        try:
            import pyarrow  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except ImportError:
            raise SweepError(f"--out {path}: writing Parquet needs pyarrow (pip install pyarrow); "
                             f"or write .csv") from None
        return
    raise SweepError(f"--out {path}: the table must be .csv or .parquet")


def write_table(path: Path, result: SweepResult) -> None:
    """CSV or Parquet by the suffix, written atomically."""
    check_output(path)
    if path.suffix.lower() == ".csv":
        atomic_write(path, table_csv(result).encode())
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = {c: [row[c] for row in result.rows] for c in result.columns}
    for c in result.collected + ["wall_time"]:
        columns[c] = pa.array([math.nan if v is None else float(v) for v in columns[c]], type=pa.float64())
    table = pa.table(columns).replace_schema_metadata({"bondgraph.sweep.complete": str(result.complete).lower()})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write(path, sink.getvalue().to_pybytes())


def _legend(units, name: str, value: Any) -> str:
    """``name=value`` for a legend, the value in the name's shown unit (``height=60 mm``)."""
    unit = units[name]
    number = _as_float(value)
    if unit is None or math.isnan(number):
        return f"{name}={_cell(value)}"
    shown = float(unit.show(number))
    return f"{name}={shown:g}{' ' + unit.label if unit.label else ''}"


def _as_float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def plot_units(plan_: Plan):
    """The units of a sweep's grid names and collected values (bondgraph.outputs.units_of), from the first of
    its modules that compiled."""
    from .outputs import Units, units_of

    module = next((c.module for c in plan_.modules.values() if c.module is not None), None)
    return units_of(module) if module is not None else Units()


def _collected_unit(units, column: str):
    """The unit of a collected column NAME[INDEX]:REDUCER: the value's own, seconds for argmin/argmax."""
    from .outputs import SECOND

    name, _, reducer = column.rpartition(":")
    return SECOND if reducer in ("argmin", "argmax") else units[name or column]


def plot_sweep(path: Path, result: SweepResult, title: str = "", units=None) -> None:
    """One panel per collected value against the first grid parameter; one line per value of the others.
    ``units`` (bondgraph.outputs.Units, e.g. from :func:`plot_units`): the axes show each quantity in its
    unit, lengths in mm where the scene's table says so."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_name, others = result.grid[0], result.grid[1:]
    series: dict[tuple, list[dict[str, Any]]] = {}
    for row in result.rows:
        series.setdefault(tuple(row[n] for n in others), []).append(row)
    n = max(len(result.collected), 1)
    cols = 1 if n == 1 else 2
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 2.0 + 2.4 * nrows), squeeze=False)
    from .outputs import Units

    units = units if units is not None else Units()
    x_unit = units[x_name]
    for ax, column in zip(axes.flat, result.collected):
        y_unit = _collected_unit(units, column)
        for key, rows in series.items():
            xs = [_as_float(r[x_name]) for r in rows]
            ys = [_as_float(r[column]) if r["status"] == "ok" else math.nan for r in rows]
            if x_unit:
                xs = list(x_unit.show(xs))
            if y_unit:
                ys = list(y_unit.show(ys))
            label = ", ".join(_legend(units, k, v) for k, v in zip(others, key)) or None
            ax.plot(xs, ys, "o-", lw=1.2, ms=4, label=label)
        ax.set_xlabel(x_unit.axis(x_name) if x_unit else x_name)
        ax.set_ylabel(y_unit.axis(column) if y_unit else column)
        ax.grid(alpha=0.3)
        if others:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(result.collected):]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=110)
    plt.close(fig)
    atomic_write(path, buffer.getvalue())
