"""Scaling of Case 1 (models/sphere_drop.py) with the mesh: compile time, module and sidecar size, states, rhs
and jac time, simulation cost over the first milliseconds of the impact, peak memory, and growth exponents.

Each mesh is measured in its own subprocess (``--child``), so peak memory (the process's maxrss) and caches
of one mesh do not pollute the next. Costs that would not finish in a budget are cut short and the report
says how far they got. Writes scaling.md (and the raw figures to scaling.json) into out/benchmarks/, or with
--docs into docs/benchmarks/.

    python -m benchmarks scaling [--docs]              # the default meshes with RK45
    python -m benchmarks.scaling --method DOP853       # any name the generated module's simulate() accepts
    python -m benchmarks.scaling --meshes 8x2x2 16x4x4 --no-write   # a smoke run
    python -m benchmarks.scaling --docs --parts c --previous docs/benchmarks/scaling.json   # the C part only

First, per mesh, Case 1 as its scene runs it (RKC and the scene's tolerances) on the module's C kernel: the
kernel's build, its rhs per call, and runs over 0.1 s and 3 s bounded by simulate's time_limit. Then the
numpy-rhs sections with --method (RK45 by default).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .common import DOCS, ROOT, markdown_table, out_dir, set_out_dir, write_atomically, write_report
from .timing import median_cpu

MESHES = ((35, 4, 3), (70, 8, 6), (140, 16, 12))
QUICK_MESHES = ((8, 2, 2), (16, 4, 4))
MODEL = ROOT / "models" / "sphere_drop.py"
WINDOW = 10e-3  # s of simulated impact
CHUNK = 0.25e-3  # s per simulate() call, so a budget can stop the run between calls
SIM_BUDGET = 400.0  # s of wall time for the simulation window per mesh
FREE_WINDOW = 1e-3  # s simulated without contact, for the block's own step limit
FREE_CHUNK = 0.1e-3
FREE_BUDGET = 150.0
JAC_BUDGET = 120.0  # s of wall time for the first jac call
CHILD_TIMEOUT = 1800.0  # s: a mesh whose measurement hangs is reported as such


class OverBudget(Exception):
    """Raised by :func:`budget` when a measurement runs past its wall-time allowance."""


@contextmanager
def budget(seconds: float):
    """Interrupt the block after ``seconds`` of wall time (SIGALRM: between bytecodes, main thread only)."""
    def expire(signum, frame):
        raise OverBudget(f"over {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def peak_mb() -> float:
    """Peak resident memory of this process so far (MB; Linux reports maxrss in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class Laps:
    """Wall and CPU (this thread) time between successive calls of :meth:`lap`."""

    def __init__(self):
        self.wall, self.cpu = time.perf_counter(), time.thread_time()

    def lap(self) -> tuple[float, float]:
        wall, cpu = time.perf_counter(), time.thread_time()
        out = (wall - self.wall, cpu - self.cpu)
        self.wall, self.cpu = wall, cpu
        return out


def highest_frequency(graph) -> float:
    """The block's highest natural frequency omega_max (rad/s) with the lumped mass: it sets the explicit
    step limit, together with the stiffness-proportional damping beta omega_max^2."""
    import scipy.sparse as sps
    from scipy.sparse.linalg import eigsh

    K1 = graph.matrices["block_K1"].value
    m1 = graph.parameters["block_m1"].value
    scale = sps.diags(1 / np.sqrt(m1))
    top = eigsh(scale @ sps.csr_matrix(K1) @ scale, k=1, which="LA", tol=1e-4, return_eigenvectors=False)[0]
    E, rho = graph.parameters["E"].value, graph.parameters["rho"].value
    return float(np.sqrt(top * E / rho))


def _compile(divisions: tuple[int, int, int], out_dir: Path, keep: dict | None = None
             ) -> tuple[object, object, dict]:
    """Load, derive, generate and write the mesh's module; return (module, graph, timings and sizes).
    ``keep``, if given, receives the loaded model and the derived system (for the C kernel)."""
    from sympy.core.cache import clear_cache

    from bondgraph.cli import import_generated
    from bondgraph.passes import derive
    from bondgraph.language.loader import load_model
    from codegen import compile_loaded

    nx, ny, nz = divisions
    clear_cache()
    laps = Laps()
    loaded = load_model(MODEL, {"nx": str(nx), "ny": str(ny), "nz": str(nz)})
    build = laps.lap()
    system = derive(loaded.graph)
    derivation = laps.lap()
    generated = compile_loaded(loaded, system)
    generation = laps.lap()
    target = out_dir / f"sphere_drop_{nx}x{ny}x{nz}.py"
    written = generated.write(target)
    writing = laps.lap()
    module = import_generated(target)
    importing = laps.lap()
    sidecar = target.with_suffix(".npz")
    if keep is not None:
        keep.update(loaded=loaded, system=system)
    phases = {"build": build, "derive": derivation, "generate": generation, "write": writing}
    info = {f"{name}_s": cpu for name, (_, cpu) in phases.items()}  # CPU seconds: the machine is shared
    info.update(compile_s=sum(cpu for _, cpu in phases.values()),
                compile_wall_s=sum(wall for wall, _ in phases.values()), import_s=importing[1],
                module_bytes=target.stat().st_size,
                sidecar_bytes=sidecar.stat().st_size if sidecar in written else 0, peak_compile_mb=peak_mb())
    return module, loaded.graph, info


def _simulate(model, x, method: str, scene: dict, window: float, sim_budget: float, chunk: float = CHUNK
              ) -> dict:
    """Integrate the window in chunks until it is done or the budget is spent; cumulative figures per chunk
    (simulated ms, steps, rhs calls, integration wall time, CPU time of the whole simulate call)."""
    chunks, steps, nfev, wall, total, cpu = [], 0, 0, 0.0, 0.0, 0.0
    options = {k: scene[k] for k in ("rtol", "atol", "max_step") if k in scene}
    note = ""
    simulated = 0.0
    started = time.perf_counter()
    try:
        with budget(sim_budget):
            while simulated < window - 1e-12:
                span = min(chunk, window - simulated)
                laps = Laps()
                result = model.simulate(span, method=method, x0=x, **options)
                elapsed, used = laps.lap()
                total += elapsed
                cpu += used
                x = result.y[:, -1]
                simulated += span
                steps += result.y.shape[1] - 1
                nfev += int(result.stats.get("nfev", 0))
                wall += float(result.stats.get("wall_time", np.nan))
                chunks.append({"t_ms": simulated * 1e3, "steps": steps, "nfev": nfev, "wall_s": wall,
                               "cpu_s": cpu})
    except OverBudget:
        note = f"stopped by the {sim_budget:g} s budget at {simulated * 1e3:g} ms"
    touching = int((x[[i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]] > 0).sum())
    return {"chunks": chunks, "simulated_ms": simulated * 1e3, "steps": steps, "nfev": nfev,
            "integrate_s": wall, "output_sampling_s": total - wall, "cpu_s": cpu,
            "elapsed_s": time.perf_counter() - started,
            "touching_at_end": touching, "note": note}


def measure(divisions: tuple[int, int, int], method: str, window: float = WINDOW,
            sim_budget: float = SIM_BUDGET, jac_budget: float = JAC_BUDGET) -> dict:
    """Every figure of one mesh, in this process."""
    import tempfile

    from .sphere_states import just_above_contact, pressed

    out: dict = {"mesh": "x".join(map(str, divisions)), "method": method}
    with tempfile.TemporaryDirectory(prefix="bondgraph-scaling-") as tmp:
        module, graph, info = _compile(divisions, Path(tmp))
        out.update(info)
        laps = Laps()
        model = module.Model()
        out["construct_s"] = laps.lap()[1]
        nx, ny, nz = divisions
        out.update(nodes=(nx + 1) * (ny + 1) * (nz + 1), top_nodes=(nx + 1) * (ny + 1),
                   states=len(model.state_names))
        out["omega_max"] = highest_frequency(graph)
        out["beta"] = float(model.parameters["beta"])
        x = pressed(model, 1e-3)
        gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
        out["pressed_touching"] = int((x[gaps] > 0).sum())
        rhs = median_cpu(lambda: model.rhs(0.0, x))
        out.update(rhs_s=rhs["cpu"], rhs_wall_s=rhs["wall"], rhs_repeats=rhs["repeats"])
        out["outputs_s"] = median_cpu(lambda: model.outputs(0.0, x))["cpu"]
        out["peak_rhs_mb"] = peak_mb()
        try:
            with budget(jac_budget):
                laps = Laps()
                J = model.jac(0.0, x)
                first = laps.lap()[0]
            out["jac_nnz"] = int(J.nnz) if hasattr(J, "nnz") else int(np.count_nonzero(J))
            del J
            out["jac_first_s"] = first
            if first < 30.0:
                jac = median_cpu(lambda: model.jac(0.0, x), min_total=2 * first, min_repeats=3)
                out.update(jac_s=jac["cpu"], jac_wall_s=jac["wall"], jac_repeats=jac["repeats"])
            else:
                out["jac_s"], out["jac_repeats"] = first, 1
        except OverBudget:
            out["jac_note"] = f"first call did not finish within {jac_budget:g} s"
        out["peak_jac_mb"] = peak_mb()
        scene = dict(getattr(module, "SCENE", {}))
        out["tolerances"] = {k: scene.get(k) for k in ("rtol", "atol", "max_step")}
        out["sim"] = _simulate(model, just_above_contact(model), method, scene, window, sim_budget)
        # the block alone (the sphere at Case 1's start, 30 mm above): the FEM's own step limit
        out["free"] = _simulate(model, model.x0, method, scene, FREE_WINDOW, FREE_BUDGET, FREE_CHUNK)
        out["peak_mb"] = peak_mb()
    return out


# the C-kernel section: Case 1 as the scene runs it (its method, tolerances and max_step) on the C kernel
C_SPANS = (0.1, 3.0)  # s of Case 1 simulated from its own initial state
C_BUDGETS = {0.1: 300.0}  # s of wall time per run (simulate's time_limit), by span
LONG_BUDGETS = {"35x4x3": 900.0, "70x8x6": 900.0}  # the 3 s run's wall budget by mesh; others: not measured
NOT_RUN_BUDGET = 1800.0  # s: the budget a 3 s run of 140x16x12 would need, which this run did not have
IMPACT_END = 0.2  # s: the first impact is over by then (the sphere touches at about 0.078 s)
FINE = (0.07, 0.1e-3)  # from this time to IMPACT_END the CM height is sampled every 0.1 ms, before it every 1 ms
COARSE = 10e-3  # s between samples after IMPACT_END
CM = "ball.position.x[2]"


def _samples(span: float) -> np.ndarray:
    """Where a run samples its states: often through the first impact, sparsely after it (the states of every
    sample are kept, and 140x16x12 has 184582 of them)."""
    start, fine = FINE
    parts = [np.arange(0.0, min(start, span), 1e-3),
             np.arange(start, min(IMPACT_END, span), fine),
             np.arange(IMPACT_END, span, COARSE), [span]]
    grid = np.unique(np.round(np.concatenate([np.asarray(p, dtype=float) for p in parts]), 12))
    return grid[grid <= span]


def _c_run(model, span: float, scene: dict, time_limit: float) -> dict:
    """One run of Case 1 over ``span`` from the model's x0 with the scene's settings (the model's rhs compiled):
    CPU and wall time, the solver's counters, the CM height's lowest in the first impact and at the end."""
    options = {k: scene[k] for k in ("method", "rtol", "atol", "max_step") if k in scene}
    t_eval = _samples(span)
    laps = Laps()
    process = time.process_time()
    result = model.simulate(span, t_eval=t_eval, outputs=[], time_limit=time_limit, **options)
    wall, cpu = laps.lap()
    process = time.process_time() - process
    stats = result.stats
    height = result.y[model.state_names.index(CM)]
    first = result.t <= IMPACT_END + 1e-12
    out = {"span_s": span, "time_limit_s": time_limit, "cpu_s": cpu, "process_cpu_s": process, "wall_s": wall,
           "solver_wall_s": float(stats.get("wall_time", np.nan)), "complete": bool(stats.get("complete", True)),
           "stopped_at": stats.get("stopped_at"), "samples": int(result.t.size),
           "cm_lowest_first_mm": float(height[first].min() * 1e3) if first.any() else None,
           "cm_lowest_at_s": float(result.t[first][np.argmin(height[first])]) if first.any() else None,
           "cm_end_mm": float(height[-1] * 1e3) if height.size else None,
           "cm_end_at_s": float(result.t[-1]) if result.t.size else None}
    for key in ("nfev", "n_steps", "n_rejected", "most_stages", "n_spectral", "nfev_spectral"):
        if key in stats:
            out[key] = int(stats[key])
    return out


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure_c(divisions: tuple[int, int, int], long_budget: float | None, spans=C_SPANS) -> dict:
    """The C-kernel figures of one mesh, in this process: the kernel's build, its rhs per call at the pressed
    state, and Case 1 over each of C_SPANS with the scene's integrator (the 3 s run only with a budget)."""
    import tempfile

    from bondgraph_runtime import use_compiled_rhs
    from codegen.generator import source_hash
    from codegen.pykernel import SUFFIX, kernel_library

    from .sphere_states import pressed

    label = "x".join(map(str, divisions))
    out: dict = {"mesh": label}
    with tempfile.TemporaryDirectory(prefix="bondgraph-scaling-c-") as tmp:
        keep: dict = {}
        module, graph, info = _compile(divisions, Path(tmp), keep)
        out["compile_s"], out["compile_wall_s"] = info["compile_s"], info["compile_wall_s"]
        loaded = keep["loaded"]
        laps, children = Laps(), _children_cpu()
        library = kernel_library(keep["system"], source_name="models/sphere_drop.py",
                                 source_hash=source_hash(loaded.source, loaded.overrides))
        wall, cpu = laps.lap()
        out.update(c_build_wall_s=wall, c_build_s=cpu + _children_cpu() - children, c_library_bytes=len(library))
        path = Path(tmp) / f"sphere_drop{SUFFIX}"
        path.write_bytes(library)
        del keep, library
        model = module.Model()
        out["states"] = len(model.state_names)
        compiled = use_compiled_rhs(model, path)
        x = pressed(model, 1e-3)
        rhs = median_cpu(lambda: compiled(0.0, x))
        out.update(c_rhs_s=rhs["cpu"], c_rhs_wall_s=rhs["wall"], c_rhs_repeats=rhs["repeats"])
        numpy_rhs = median_cpu(lambda: compiled.python_rhs(0.0, x))
        out["numpy_rhs_s"] = numpy_rhs["cpu"]
        scene = dict(getattr(module, "SCENE", {}))
        out["scene"] = {k: scene.get(k) for k in ("method", "rtol", "atol", "max_step")}
        runs = {}
        for span in spans:
            limit = C_BUDGETS.get(span, long_budget)
            if limit is None:
                runs[f"{span:g}"] = {"span_s": span, "not_measured": True}
                continue
            print(f"    {label}: RKC on the C kernel over {span:g} s (budget {limit:g} s) ...", file=sys.stderr,
                  flush=True)
            runs[f"{span:g}"] = _c_run(model, span, scene, limit)
        out["runs"] = runs
        out["peak_mb"] = peak_mb()
    return out


def _run_child(divisions: tuple[int, int, int], method: str, window: float, sim_budget: float,
               part: str = "numpy", long_budget: float | None = None, spans=C_SPANS) -> dict:
    """Measure one mesh in a fresh interpreter; its last stdout line is the JSON of :func:`measure` (part
    "numpy") or :func:`measure_c` (part "c")."""
    label = "x".join(map(str, divisions))
    cmd = [sys.executable, "-m", "benchmarks.scaling", "--child", label, "--part", part]
    if part == "c":
        if long_budget is not None:
            cmd += ["--long-budget", f"{label}={long_budget:g}"]
        cmd += ["--spans", *(f"{span:g}" for span in spans)]
        timeout = 900.0 + sum(C_BUDGETS.values()) + (long_budget or 0.0)
    else:
        cmd += ["--method", method, "--window-ms", str(window * 1e3), "--sim-budget", str(sim_budget)]
        timeout = CHILD_TIMEOUT
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"mesh": label, "method": method, "error": f"did not finish within {timeout:g} s"}
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"mesh": label, "method": method, "error": f"exit {proc.returncode}: {tail}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def slope(xs: list[float], ys: list[float]) -> list[float]:
    """Log-log slopes between successive points (nan where a value is missing or not positive)."""
    out = []
    for (x0, y0), (x1, y1) in zip(zip(xs, ys), zip(xs[1:], ys[1:])):
        ok = all(v is not None and v > 0 for v in (x0, y0, x1, y1))
        out.append(float(np.log(y1 / y0) / np.log(x1 / x0)) if ok else float("nan"))
    return out


def _fmt(value, spec: str = ".3g", missing: str = "-") -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return missing
    return format(value, spec)


def _common_prefix(results: list[dict]) -> float:
    """The simulated time (ms) that every mesh's run reached, on the chunk grid."""
    reached = [r["sim"]["simulated_ms"] for r in results if "sim" in r]
    return min(reached) if reached else 0.0


def _at(sim: dict, t_ms: float) -> dict | None:
    """Cumulative figures of the first chunk that ends at or after ``t_ms``."""
    return next((c for c in sim["chunks"] if c["t_ms"] >= t_ms - 1e-9), None)


def _rate(sim: dict | None) -> float | None:
    """Steps per simulated ms of a run (None if it did not get through one chunk)."""
    return sim["steps"] / sim["simulated_ms"] if sim and sim["simulated_ms"] > 0 else None


def _run_note(run: dict) -> str:
    later = " (measured in a later subprocess of its own, after the rest of this page)" if run.get("later") else ""
    if run.get("not_measured"):
        return "not measured"
    if run.get("complete", True):
        return "complete" + later
    return f"stopped by its {run['time_limit_s']:g} s budget at t = {run['stopped_at']:.4g} s" + later


def _previous_note(ok: list[dict]) -> str:
    """Which meshes' numpy-rhs figures were taken from a previous run, and with which tolerances."""
    old = [r for r in ok if r.get("numpy_from_previous")]
    if not old:
        return ""
    tol = old[0].get("tolerances", {})
    return (f" The figures of {', '.join(r['mesh'] for r in old)} in them are from the previous run (its "
            f"scaling.json, with the scene's tolerances then: rtol {tol.get('rtol')}, atol {tol.get('atol')}), "
            "not re-measured with the section above.")


def c_section(results: list[dict]) -> list[str]:
    """The C-kernel section: the scene's integrator on the module's C kernel, per mesh."""
    done = [r for r in results if "c" in r and "error" not in r["c"]]
    if not done:
        return []
    scene = done[0]["c"].get("scene", {})
    build_rows, run_rows = [], []
    for r in done:
        c = r["c"]
        build_rows.append([r["mesh"], str(c["states"]), _fmt(c["compile_s"], ".1f"), _fmt(c["c_build_s"], ".1f"),
                           _fmt(c["c_build_wall_s"], ".1f"), _fmt(c["c_library_bytes"] / 1024, ".0f"),
                           _fmt(c["c_rhs_s"] * 1e3, ".3g"), _fmt(c["numpy_rhs_s"] * 1e3, ".3g"),
                           _fmt(c["numpy_rhs_s"] / c["c_rhs_s"], ".2g"), _fmt(c["peak_mb"], ".0f")])
        for span, run in c["runs"].items():
            if run.get("not_measured"):
                why = (f"not measured: its budget ({NOT_RUN_BUDGET:g} s wall) did not fit in the time this run "
                       "had")
                run_rows.append([r["mesh"], span, "-", *["-"] * 9, why])
                continue
            run_rows.append([r["mesh"], span, _fmt(run["time_limit_s"], ".0f"), _fmt(run["cpu_s"], ".4g"), _fmt(run["wall_s"], ".4g"),
                             str(run.get("nfev", "-")), str(run.get("n_steps", "-")),
                             str(run.get("n_rejected", "-")), str(run.get("most_stages", "-")),
                             str(run.get("n_spectral", "-")),
                             _fmt(run["cm_lowest_first_mm"], ".3f") + (f" (t = {run['cm_lowest_at_s']:.4f} s)"
                                                                      if run.get("cm_lowest_at_s") else ""),
                             _fmt(run["cm_end_mm"], ".3f") + (f" (t = {run['cm_end_at_s']:.4g} s)"
                                                              if not run.get("complete", True) else ""),
                             _run_note(run)])
    with_long = [r for r in done if r["c"]["runs"].get("3", {}).get("complete")]
    states = [r["c"]["states"] for r in done]
    metrics = {
        "C build (CPU, compiler included)": [r["c"]["c_build_s"] for r in done],
        "C rhs per call (CPU)": [r["c"]["c_rhs_s"] for r in done],
    }
    for span in ("0.1", "3"):
        runs = [r["c"]["runs"].get(span, {}) for r in done]
        full = [run if run.get("complete") else {} for run in runs]
        metrics[f"RKC {span} s: CPU"] = [run.get("cpu_s") for run in full]
        metrics[f"RKC {span} s: rhs calls"] = [run.get("nfev") for run in full]
        metrics[f"RKC {span} s: steps"] = [run.get("n_steps") for run in full]
        metrics[f"RKC {span} s: most stages"] = [run.get("most_stages") for run in full]
        metrics[f"RKC {span} s: CPU per rhs call"] = [
            run["cpu_s"] / run["nfev"] if run.get("nfev") else None for run in full]
    pairs = [f"{a['mesh']} -> {b['mesh']}" for a, b in zip(done, done[1:])]
    growth_rows = [[name, *[_fmt(v, ".2f") for v in slope(states, values)]] for name, values in metrics.items()]
    prose = []
    if len(with_long) >= 2:
        a, b = with_long[0]["c"], with_long[-1]["c"]
        ra, rb = a["runs"]["3"], b["runs"]["3"]
        k = lambda key: np.log(rb[key] / ra[key]) / np.log(b["states"] / a["states"])
        prose.append(f"Over 3 s, from {with_long[0]['mesh']} to {with_long[-1]['mesh']} ({b['states'] / a['states']:.1f}x "
                     f"the states), CPU grew {rb['cpu_s'] / ra['cpu_s']:.1f}x (states^{k('cpu_s'):.2f}): rhs calls "
                     f"{rb['nfev'] / ra['nfev']:.1f}x (states^{k('nfev'):.2f}), steps {rb['n_steps'] / ra['n_steps']:.2f}x, "
                     f"most stages {ra['most_stages']} -> {rb['most_stages']}, and CPU per rhs call "
                     f"{(rb['cpu_s'] / rb['nfev']) / (ra['cpu_s'] / ra['nfev']):.1f}x; rejected steps per "
                     f"accepted step {ra['n_rejected'] / ra['n_steps']:.2f} -> {rb['n_rejected'] / rb['n_steps']:.2f}.")
    short = [r for r in done if r["c"]["runs"].get("0.1", {}).get("complete")]
    if len(short) >= 2:
        runs = [r["c"]["runs"]["0.1"] for r in short]
        slopes = slope([r["c"]["states"] for r in short], [run["cpu_s"] for run in runs])
        prose.append(f"Over 0.1 s ({', '.join(r['mesh'] for r in short)}): CPU "
                     + " -> ".join(f"{run['cpu_s']:.3g}" for run in runs) + " s (slopes "
                     + ", ".join(f"{v:.2f}" for v in slopes) + "), rhs calls "
                     + " -> ".join(str(run["nfev"]) for run in runs) + ", most stages "
                     + " -> ".join(str(run["most_stages"]) for run in runs) + ".")
    for r in done:
        run = r["c"]["runs"].get("3", {})
        if run and not run.get("not_measured") and not run.get("complete", True):
            prose.append(f"{r['mesh']}'s 3 s run reached t = {run['stopped_at']:.3g} s in its {run['time_limit_s']:g} s "
                         f"budget ({run['cpu_s']:.0f} CPU s, {run['nfev']} rhs calls, {run['n_steps']} steps).")
    return [
        "## Case 1 on the C kernel with the scene's integrator",
        "",
        f"Case 1 as its scene runs it: method {scene.get('method')}, rtol {scene.get('rtol')}, atol "
        f"{scene.get('atol')} (physical units), max_step {scene.get('max_step')}, with the module's C kernel "
        "(the rhs and the integrator's steps in C), from the scene's own initial state (the sphere at rest, "
        "CM 0.08 m high). Compile: the module's compile (CPU), as in the section below; C build: the C "
        "kernel's library from the derived system (CPU of this process and of the compiler; and wall). C rhs "
        "and numpy rhs: median CPU per call at the pressed state (the sphere 1 mm into the undeformed top "
        "face). Runs: one `simulate` call each, its `time_limit` (wall seconds) the budget. CPU: the simulate "
        "call (this thread); rhs calls include the spectral-radius estimates'. CM height: the sphere's, lowest "
        f"up to {IMPACT_END:g} s (the first impact; up to the end in a shorter run; sampled every "
        f"{FINE[1] * 1e3:g} ms from {FINE[0]:g} s), and at the end.",
        "",
        markdown_table(["mesh", "states", "compile [s]", "C build [s]", "C build wall [s]", "library [kB]",
                        "C rhs [ms]", "numpy rhs [ms]", "numpy / C", "peak RSS [MB]"], build_rows),
        markdown_table(["mesh", "simulated [s]", "budget [s]", "CPU [s]", "wall [s]", "rhs calls", "steps", "rejected",
                        "most stages", "spectral estimates", f"CM lowest, to {IMPACT_END:g} s [mm]",
                        "CM at end [mm]", "note"], run_rows),
        *(["Growth exponents (log-log slope against the number of states; runs cut short are left out):", "",
            markdown_table(["cost", *pairs], growth_rows)] if pairs else []),
        *([" ".join(prose), ""] if prose else []),
    ]


def report(results: list[dict], method: str, window: float) -> str:
    """The Markdown report."""
    ok = [r for r in results if "error" not in r and "states" in r]
    mb = 1024 * 1024
    compile_rows = [[r["mesh"], str(r["nodes"]), str(r["states"]), _fmt(r["build_s"], ".2f"),
                     _fmt(r["derive_s"], ".2f"), _fmt(r["generate_s"], ".2f"), _fmt(r["write_s"], ".2f"),
                     _fmt(r["compile_s"], ".1f"), _fmt(r.get("compile_wall_s"), ".1f"),
                     _fmt(r["module_bytes"] / 1024, ".0f"), _fmt(r["sidecar_bytes"] / mb, ".2f"),
                     _fmt(r["construct_s"], ".2f"), _fmt(r["peak_compile_mb"], ".0f")] for r in ok]
    cost_rows = []
    for r in ok:
        jac = _fmt(r["jac_s"] * 1e3, ".4g") if "jac_s" in r else "not measured"
        cost_rows.append([r["mesh"], str(r["states"]), str(r["pressed_touching"]), _fmt(r["rhs_s"] * 1e3, ".3g"),
                          _fmt(r.get("rhs_wall_s", float("nan")) * 1e3, ".3g"), _fmt(r["outputs_s"] * 1e3, ".3g"),
                          jac, _fmt(r.get("jac_nnz"), "d"), _fmt(r["omega_max"], ".3g"),
                          _fmt(r["beta"] * r["omega_max"] ** 2, ".3g"), _fmt(r["peak_mb"], ".0f")])
    sim_rows = []
    prefix = _common_prefix(ok)
    for r in ok:
        s = r["sim"]
        ms = s["simulated_ms"]
        head = _at(s, prefix) if prefix > 0 else None
        limit = r["beta"] * r["omega_max"] ** 2 / 3.3e3  # RK45's real stability interval is about 3.3
        sim_rows.append([r["mesh"], _fmt(ms, ".3g"), _fmt(s.get("cpu_s"), ".3g"), _fmt(s["integrate_s"], ".3g"),
                         str(s["steps"]), str(s["nfev"]), _fmt(s["steps"] / ms if ms else None, ".0f"),
                         _fmt(head["steps"] / head["t_ms"] if head else None, ".0f"),
                         _fmt(_rate(r.get("free")), ".0f"), _fmt(limit, ".0f"),
                         _fmt(s.get("cpu_s", 0) / ms if ms else None, ".3g"),
                         str(s["touching_at_end"]), s["note"] or "complete"])

    states = [r["states"] for r in ok]
    metrics = {
        "compile (CPU)": [r["compile_s"] for r in ok],
        "derive (CPU)": [r["derive_s"] for r in ok],
        "generate (CPU)": [r["generate_s"] for r in ok],
        "build: FEM assembly + graph (CPU)": [r["build_s"] for r in ok],
        "module size": [r["module_bytes"] for r in ok],
        "sidecar size": [r["sidecar_bytes"] for r in ok],
        "rhs per call (CPU)": [r["rhs_s"] for r in ok],
        "outputs per sample (CPU)": [r["outputs_s"] for r in ok],
        "jac per call (CPU)": [r.get("jac_s") for r in ok],
        "omega_max": [r["omega_max"] for r in ok],
        f"impact steps, first {prefix:g} ms": [(_at(r["sim"], prefix) or {}).get("steps") for r in ok],
        "steps per ms, block alone": [_rate(r.get("free")) for r in ok],
        f"impact simulation CPU, first {prefix:g} ms": [(_at(r["sim"], prefix) or {}).get("cpu_s") for r in ok],
        "peak memory": [r["peak_mb"] for r in ok],
    }
    pairs = [f"{a['mesh']} -> {b['mesh']}" for a, b in zip(ok, ok[1:])]
    growth_rows = [[name, *[_fmt(v, ".2f") for v in slope(states, values)]] for name, values in metrics.items()]

    failures = [f"- {r['mesh']}: {r['error']}" for r in results if "error" in r]
    failures += [f"- {r['mesh']}, C kernel: {r['c']['error']}" for r in results if "error" in r.get("c", {})]
    notes = [f"- {r['mesh']}: jac {r['jac_note']}" for r in ok if "jac_note" in r]
    notes += [f"- {r['mesh']}: the impact simulation {r['sim']['note']}" for r in ok if r["sim"]["note"]]
    notes += [f"- {r['mesh']}: the block-alone run {r['free']['note']}" for r in ok if r["free"]["note"]]
    for r in results:
        for span, run in r.get("c", {}).get("runs", {}).items():
            if run.get("not_measured"):
                notes.append(f"- {r['mesh']}: the {span} s run on the C kernel was not measured: its budget "
                             f"({NOT_RUN_BUDGET:g} s wall) did not fit in the time this run had")
            elif not run.get("complete", True):
                notes.append(f"- {r['mesh']}: the {span} s run on the C kernel {_run_note(run)}")
    fresh = [r for r in ok if not r.get("numpy_from_previous")] or ok
    tol = fresh[0]["tolerances"] if fresh else {}
    text = [
        "# Scaling of Case 1 with the mesh",
        "",
        "Regenerate with `./run.sh bench scaling --docs` (or `python -m benchmarks.scaling --docs --method NAME` "
        "for another integrator; `--from-json docs/benchmarks/scaling.json` re-renders this page). Each mesh is "
        "measured in its own subprocess. The timings were taken on a shared, loaded 2-core machine, so the "
        "costs are CPU times of the measuring thread (everything here runs in one thread), which waiting for "
        "a core does not inflate; wall times are given beside them where they differ. Steps and rhs calls do "
        "not depend on the load.",
        "",
        f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}.",
        "",
        *c_section(results),
        f"The sections below use the module's numpy rhs and method {method}"
        + (f", with the scene's rtol {tol.get('rtol')}, atol {tol.get('atol')} and max_step {tol.get('max_step')}."
           if any(not r.get("numpy_from_previous") for r in ok) else ".")
        + _previous_note(ok),
        "",
        "## Compile",
        "",
        "build: load the model file and assemble the graph (FEM matrices included); derive: causality and "
        "state equations (sympy); generate: the module's source and sidecar; write: both files (CPU seconds; "
        "compile wall: the four phases' wall time). Construct: `Model()` (loads the sidecar).",
        "",
        markdown_table(["mesh", "nodes", "states", "build [s]", "derive [s]", "generate [s]", "write [s]",
                        "compile [s]", "compile wall [s]", "module [kB]", "sidecar [MB]", "construct [s]",
                        "peak RSS [MB]"], compile_rows),
        "## Per-call cost",
        "",
        "At a pressed state: the sphere 1 mm into the undeformed top face, at rest. rhs: median CPU time of "
        "repeated calls (and median wall); outputs: `Model.outputs`, what `simulate` computes per sample; "
        "jac: the exact sparse Jacobian. omega_max: the block's highest natural frequency (lumped mass); "
        "beta omega_max^2 is the fastest decay rate of its stiffness-proportional damping. Peak RSS: the whole "
        "subprocess, simulation included.",
        "",
        markdown_table(["mesh", "states", "nodes touching", "rhs [ms]", "rhs wall [ms]", "outputs [ms]",
                        "jac [ms]", "jac nnz", "omega_max [rad/s]", "beta omega_max^2 [1/s]", "peak RSS [MB]"],
                       cost_rows),
        "## Simulation of the impact, and the explicit step limit",
        "",
        f"From the sphere 0.1 mm above touching, falling at Case 1's impact speed (free fall from 0.08 m), the "
        f"block undeformed, over {window * 1e3:g} ms of the impact, in {CHUNK * 1e3:g} ms calls of `simulate` "
        f"(each restarts the integrator; a wall budget of {SIM_BUDGET:g} s stops a mesh between calls). CPU: "
        "the simulate calls, outputs sampled at every step included; wall: the solver's own "
        "(`stats['wall_time']`). Steps/ms over the prefix every mesh reached compare like with like. Block "
        f"alone: the first {FREE_WINDOW * 1e3:g} ms of Case 1 itself (the sphere 30 mm up, the block starting "
        f"to sag under gravity; {FREE_CHUNK * 1e3:g} ms calls, budget {FREE_BUDGET:g} s), no contact: the "
        "FEM's own step limit. Predicted: beta omega_max^2 / 3.3 steps per second, the step at which RK45's "
        "stability interval on the negative real axis (about 3.3) meets the fastest damped mode.",
        "",
        markdown_table(["mesh", "simulated [ms]", "CPU [s]", "integration wall [s]", "steps", "rhs calls",
                        "steps/ms", f"steps/ms (first {prefix:g} ms)", "steps/ms, block alone",
                        "predicted steps/ms", "CPU per simulated ms [s]", "touching at end", "note"], sim_rows),
        "## Growth exponents",
        "",
        "Log-log slope of each cost against the number of states between successive meshes (1 is linear; "
        "the states are 5.8-5.9 per node on every mesh, so the slopes against nodes are within 1 % of these). "
        "For reference, the node spacing h goes as states^(-1/3): a cost growing as h^-2 has slope 0.67.",
        "",
        markdown_table(["cost", *pairs], growth_rows),
    ]
    if failures or notes:
        text += ["## Not measured, or cut short", "", *failures, *notes, ""]
    return "\n".join(text)


def run(meshes, method: str = "RK45", window: float = WINDOW, sim_budget: float = SIM_BUDGET,
        parts=("c", "numpy"), long_budgets: dict | None = None, previous: list[dict] | None = None,
        save=None, spans=C_SPANS) -> list[dict]:
    """Every mesh's C-kernel part first (all meshes), then its numpy part; one subprocess each. A part not
    measured is taken from ``previous`` (a saved scaling.json) where it has the mesh, and marked so.
    ``save(results)`` is called after each subprocess, so a run cut short keeps what it measured."""
    long_budgets = LONG_BUDGETS if long_budgets is None else long_budgets
    labels = ["x".join(map(str, d)) for d in meshes]
    old = {r["mesh"]: r for r in previous or []}
    results = {label: {"mesh": label} for label in labels}
    for part in ("c", "numpy"):
        for divisions, label in zip(meshes, labels):
            if part not in parts:
                before = old.get(label, {})
                if part == "numpy" and "states" in before:
                    results[label].update({k: v for k, v in before.items() if k != "c"},
                                          numpy_from_previous=True)
                elif part == "c" and "c" in before:
                    results[label]["c"] = dict(before["c"], from_previous=True)
                continue
            print(f"  mesh {label}, {part} ...", flush=True)
            r = _run_child(divisions, method, window, sim_budget, part, long_budgets.get(label), spans)
            print("   ", {k: v for k, v in r.items() if k not in ("sim", "free", "runs")}, flush=True)
            if part == "c":
                results[label]["c"] = r
            else:
                results[label].update(r)
            if save is not None:
                save([results[label] for label in labels])
    return [results[label] for label in labels]


def main(quick: bool = False, method: str = "RK45") -> None:
    """The suite as `python -m benchmarks scaling` runs it (``quick``: two tiny meshes, printed, not written)."""
    meshes = QUICK_MESHES if quick else MESHES
    window = 2e-3 if quick else WINDOW
    results = run(meshes, method, window, long_budgets={"x".join(map(str, m)): 900.0 for m in meshes} if quick
                  else None)
    text = report(results, method, window)
    if quick:
        print(text)
        return
    write_atomically(out_dir() / "scaling.json", json.dumps(results, indent=1) + "\n")
    write_report("scaling", text)


def _mesh(text: str) -> tuple[int, int, int]:
    nx, ny, nz = (int(v) for v in text.lower().split("x"))
    return nx, ny, nz


def _budget(text: str) -> tuple[str, float]:
    mesh, seconds = text.split("=")
    return "x".join(map(str, _mesh(mesh))), float(seconds)


def cli(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.scaling", description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="RK45", help="an integrator name simulate() accepts (numpy part)")
    parser.add_argument("--meshes", nargs="+", type=_mesh, default=None, help="e.g. 35x4x3 70x8x6")
    parser.add_argument("--window-ms", type=float, default=WINDOW * 1e3)
    parser.add_argument("--sim-budget", type=float, default=SIM_BUDGET, help="wall seconds per mesh")
    parser.add_argument("--parts", nargs="+", choices=["c", "numpy"], default=["c", "numpy"],
                        help="what to measure (c: the scene's integrator on the C kernel; numpy: the rest)")
    parser.add_argument("--long-budget", nargs="+", type=_budget, default=None, metavar="MESH=SECONDS",
                        help="wall budget of the 3 s C-kernel run per mesh (default: 35x4x3=900 70x8x6=900; "
                             "a mesh not named is not run over 3 s)")
    parser.add_argument("--spans", nargs="+", type=float, default=list(C_SPANS),
                        help="the C-kernel runs' simulated seconds (default: 0.1 3)")
    parser.add_argument("--previous", type=Path,
                        help="a saved scaling.json: the parts not measured (see --parts) are taken from it")
    parser.add_argument("--no-write", action="store_true", help="print the report instead of writing it")
    parser.add_argument("--docs", action="store_true", help="write into docs/benchmarks/ (default: out/benchmarks/)")
    parser.add_argument("--from-json", type=Path, help="re-render the report from a saved scaling.json")
    parser.add_argument("--child", type=_mesh, help=argparse.SUPPRESS)
    parser.add_argument("--part", choices=["c", "numpy"], default="numpy", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    window = args.window_ms * 1e-3
    long_budgets = dict(args.long_budget) if args.long_budget is not None else None
    if args.docs:
        set_out_dir(DOCS)
    if args.from_json:
        results = json.loads(args.from_json.read_text())
        if args.previous:  # fill the parts a cut-short run did not reach
            old = {r["mesh"]: r for r in json.loads(args.previous.read_text())}
            for r in results:
                before = old.get(r["mesh"], {})
                if "states" not in r and "states" in before:
                    r.update({k: v for k, v in before.items() if k != "c"}, numpy_from_previous=True)
        write_report("scaling", report(results, _method(results), window))
        return
    if args.child:
        if args.part == "c":
            label = "x".join(map(str, args.child))
            budgets = LONG_BUDGETS if long_budgets is None else long_budgets
            print(json.dumps(measure_c(args.child, budgets.get(label), tuple(args.spans))))
        else:
            print(json.dumps(measure(args.child, args.method, window, args.sim_budget)))
        return
    previous = json.loads(args.previous.read_text()) if args.previous else None
    save = None
    if not args.no_write:
        def save(results):
            write_atomically(out_dir() / "scaling.json", json.dumps(results, indent=1) + "\n")
    results = run(args.meshes or MESHES, args.method, window, args.sim_budget, tuple(args.parts), long_budgets,
                  previous, save, tuple(args.spans))
    text = report(results, _method(results, args.method), window)
    if args.no_write:
        print(text)
    else:
        save(results)
        write_report("scaling", text)


def _method(results: list[dict], default: str = "RK45") -> str:
    return next((r["method"] for r in results if "method" in r), default)


if __name__ == "__main__":
    cli()
