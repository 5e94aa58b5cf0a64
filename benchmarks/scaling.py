"""Scaling of Case 1 (models/sphere_drop.py) with the mesh: compile time, module and sidecar size, states, rhs
and jac time, simulation cost over the first milliseconds of the impact, peak memory, and growth exponents.

Each mesh is measured in its own subprocess (``--child``), so peak memory (the process's maxrss) and caches
of one mesh do not pollute the next. Costs that would not finish in a budget are cut short and the report
says how far they got. Writes scaling.md (and the raw figures to scaling.json) into out/benchmarks/, or with
--docs into docs/benchmarks/.

    python -m benchmarks scaling [--docs]              # the default meshes with RK45
    python -m benchmarks.scaling --method DOP853       # any name the generated module's simulate() accepts
    python -m benchmarks.scaling --meshes 8x2x2 16x4x4 --no-write   # a smoke run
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


def _compile(divisions: tuple[int, int, int], out_dir: Path) -> tuple[object, object, dict]:
    """Load, derive, generate and write the mesh's module; return (module, graph, timings and sizes)."""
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


def _run_child(divisions: tuple[int, int, int], method: str, window: float, sim_budget: float) -> dict:
    """Measure one mesh in a fresh interpreter; its last stdout line is the JSON of :func:`measure`."""
    cmd = [sys.executable, "-m", "benchmarks.scaling", "--child", "x".join(map(str, divisions)),
           "--method", method, "--window-ms", str(window * 1e3), "--sim-budget", str(sim_budget)]
    label = "x".join(map(str, divisions))
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=CHILD_TIMEOUT)
    except subprocess.TimeoutExpired:
        return {"mesh": label, "method": method, "error": f"did not finish within {CHILD_TIMEOUT:g} s"}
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


def report(results: list[dict], method: str, window: float) -> str:
    """The Markdown report."""
    ok = [r for r in results if "error" not in r]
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
    notes = [f"- {r['mesh']}: jac {r['jac_note']}" for r in ok if "jac_note" in r]
    notes += [f"- {r['mesh']}: the impact simulation {r['sim']['note']}" for r in ok if r["sim"]["note"]]
    notes += [f"- {r['mesh']}: the block-alone run {r['free']['note']}" for r in ok if r["free"]["note"]]
    tol = ok[0]["tolerances"] if ok else {}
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
        f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}. "
        f"Method {method}, rtol {tol.get('rtol')}, atol {tol.get('atol')}, max_step {tol.get('max_step')} "
        "(the scene's).",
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


def run(meshes, method: str = "RK45", window: float = WINDOW, sim_budget: float = SIM_BUDGET) -> list[dict]:
    results = []
    for divisions in meshes:
        print(f"  mesh {'x'.join(map(str, divisions))} ...", flush=True)
        r = _run_child(divisions, method, window, sim_budget)
        print("   ", {k: v for k, v in r.items() if k not in ("sim",)}, flush=True)
        results.append(r)
    return results


def main(quick: bool = False, method: str = "RK45") -> None:
    """The suite as `python -m benchmarks scaling` runs it (``quick``: two tiny meshes, printed, not written)."""
    meshes = QUICK_MESHES if quick else MESHES
    window = 2e-3 if quick else WINDOW
    results = run(meshes, method, window)
    text = report(results, method, window)
    if quick:
        print(text)
        return
    write_atomically(out_dir() / "scaling.json", json.dumps(results, indent=1) + "\n")
    write_report("scaling", text)


def _mesh(text: str) -> tuple[int, int, int]:
    nx, ny, nz = (int(v) for v in text.lower().split("x"))
    return nx, ny, nz


def cli(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.scaling", description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="RK45", help="an integrator name simulate() accepts")
    parser.add_argument("--meshes", nargs="+", type=_mesh, default=None, help="e.g. 35x4x3 70x8x6")
    parser.add_argument("--window-ms", type=float, default=WINDOW * 1e3)
    parser.add_argument("--sim-budget", type=float, default=SIM_BUDGET, help="wall seconds per mesh")
    parser.add_argument("--no-write", action="store_true", help="print the report instead of writing it")
    parser.add_argument("--docs", action="store_true", help="write into docs/benchmarks/ (default: out/benchmarks/)")
    parser.add_argument("--from-json", type=Path, help="re-render the report from a saved scaling.json")
    parser.add_argument("--child", type=_mesh, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    window = args.window_ms * 1e-3
    if args.docs:
        set_out_dir(DOCS)
    if args.from_json:
        results = json.loads(args.from_json.read_text())
        write_report("scaling", report(results, results[0]["method"], window))
        return
    if args.child:
        print(json.dumps(measure(args.child, args.method, window, args.sim_budget)))
        return
    results = run(args.meshes or MESHES, args.method, window, args.sim_budget)
    text = report(results, args.method, window)
    if args.no_write:
        print(text)
    else:
        write_atomically(out_dir() / "scaling.json", json.dumps(results, indent=1) + "\n")
        write_report("scaling", text)


if __name__ == "__main__":
    cli()
