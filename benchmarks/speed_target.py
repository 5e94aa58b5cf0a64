"""Case 1's speed target: the generated simulator, on its numpy rhs and on its C kernel, against the best
scipy method and the best SUNDIALS CVODE variant on a hand-written rhs of the same equations
(benchmarks/sphere_reference.py), over the first second (impact, rebound, bounces) and over the whole 3 s.

Costs are CPU seconds of this process, one run after another. CVODE needs the optional extra ``bench``
(scikit-sundae); without it its rows are skipped with the reason printed and written. The report opens with
every goal of issue 16 measured in the same run: the two above, and in subprocesses the paper's main job
(``./run.sh``), the compile, the rhs per call and the finer block (benchmarks/scaling.py's C part). Writes
speed_target.md (``./run.sh bench speed_target [--docs]``, about 45 minutes; ``--quick`` a few minutes).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bondgraph.paper_bounds import BOUNDS, check

from . import cvode, scaling
from .common import ROOT, compile_model, out_dir, scratch_dir, shown, write_atomically
from .scaling import _children_cpu
from .timing import interleaved_cpu
from .work_precision import Run, _OverBudget, merge_repeats, simulate


BASELINE_METHODS = {"RK45": [1e-4], "RK23": [1e-3, 1e-4], "DOP853": [1e-5], "LSODA": [1e-4], "BDF": [1e-4],
                    "Radau": [1e-4]}
BASELINE_BUDGETS = {"LSODA": 120.0, "BDF": 120.0, "Radau": 120.0}
QUICK_METHODS = {"RK23": [1e-3]}
# CVODE's BDF, at most order 2 and at its default (5), with GMRES (30 Krylov vectors, no preconditioner) and
# with SuperLU_MT given the coloured difference Jacobian; atol = rtol x each state's typical size
# (benchmarks/cvode.py), and for comparison one scalar atol, rtol x 1e-3 as for the scipy rows
SOLVERS = {"gmres": "GMRES(30)", "sparse": "SuperLU_MT"}
CVODE_VARIANTS = [cvode.Variant(f"BDF{'<=2' if order == 2 else ''} {SOLVERS[solver]}", solver, order, rtol, atol)
                  for solver, order, rtol, atol in (
                      ("gmres", 2, 1e-3, "per state"), ("gmres", 2, 1e-4, "per state"), ("gmres", 2, 1e-3, "scalar"),
                      ("gmres", 5, 1e-3, "per state"), ("gmres", 5, 1e-4, "per state"), ("gmres", 5, 1e-3, "scalar"),
                      # the sparse direct solver's runs take 4-5x GMRES's (SuperLU_MT's factorizations): fewer
                      ("sparse", 2, 1e-3, "per state"), ("sparse", 2, 3e-4, "per state"),
                      ("sparse", 2, 1e-3, "scalar"), ("sparse", 5, 1e-3, "per state"))]
QUICK_VARIANTS = [v for v in CVODE_VARIANTS if v.rtol == 1e-3 and v.max_order == 2
                  and (v.linsolver == "gmres" or v.atol == "per state")]
CVODE_BUDGET = 120.0
SCALAR_ATOL_RATIO = 1e-3
OURS_ROSENBROCK = (1e-3, 3e-4, 1e-4)
# RKC on the C kernel: atol = rtol x 1e-3 in physical units (simulate's scale_atol=True), 0.2 ms step bound
OURS_RKC = (3e-2, 1e-2, 3e-3)
HORIZON_RKC = (3e-2, 1e-2)
HORIZON_AUTORKC = (1e-2, 5e-3)  # the mirrored half: RKC through the bounces, RosenbrockW at rest
RKC_ATOL_RATIO, RKC_MAX_STEP = 1e-3, 2e-4
RKC_ATOL_TEXT = f"{RKC_ATOL_RATIO:.0e}".replace("e-0", "e-")  # "1e-3", as the other rows write it
KERNEL_BUDGET = 120.0  # simulate's time_limit: wall seconds
RHS_HAND, RHS_NUMPY, RHS_C = "hand-written, numpy", "generated, numpy", "generated, C kernel"
RHS_PROSE = {RHS_HAND: "the hand-written numpy rhs", RHS_NUMPY: "the generated module's numpy rhs",
             RHS_C: "the generated module's C kernel"}
GOAL = {"ratio": 10.0, "cpu": 2.0}  # issue 16: >= 10x the best of scipy and of CVODE, at most 2 CPU s
# the C-kernel runs are short and the shared machine's noise large: each is repeated, its median reported
REPEATS = 3
# issue 16's other goals: the paper's main job (wall s), the compile (CPU s), generated / hand-written rhs,
# Case 1 over 3 s on the finer block (CPU s)
GOALS = {"main_job_wall": 30.0, "compile_cpu": 5.0, "rhs_ratio": 0.5, "block_cpu": 600.0}
# where issue 16 quotes a figure this run cannot measure again (the code it was measured on has changed)
ISSUE_FIGURES = {"compile": "16.7 s when the issue was filed",
                 "block": "RK45 on the numpy rhs, projected in the issue: about 3 CPU-hours"}
MAIN_JOB = ["-m", "bondgraph.paper", "--case", "1"]  # what ./run.sh runs (run.sh's demo)
COMPILE_JOB = ["-m", "bondgraph.cli", "compile", "models/sphere_drop.py"]
QUICK_PAPER_T_END = 0.4  # s: the first impact and two bounce apexes, no rest
RHS_AT = 0.09  # s: a state in the first impact, as benchmarks/sphere.py and fmu.py take it
BLOCK, QUICK_BLOCK = (70, 8, 6), (16, 4, 4)
BLOCK_SPAN, QUICK_BLOCK_SPAN = 3.0, 0.1
CHILD_TIMEOUT = 900.0  # s of wall time for a paper or compile subprocess


def on_c_kernel(name: str, module) -> tuple[object | None, str | None]:
    """A fresh Model of ``module`` (compiled from models/<name>.py) whose rhs is its C kernel, built as
    tests/test_compiled_rhs.py builds it; or (None, why not) when no C compiler builds it."""
    from bondgraph.language.loader import load_model
    from bondgraph.passes import derive
    from bondgraph_runtime import use_compiled_rhs
    from codegen.cbuild import BuildError, find_compiler
    from codegen.generator import source_hash
    from codegen.pykernel import SUFFIX, kernel_library

    from .common import ROOT

    try:
        find_compiler()
        loaded = load_model(ROOT / "models" / f"{name}.py", {})
        library = scratch_dir() / f"{name}{SUFFIX}"
        library.write_bytes(kernel_library(derive(loaded.graph), source_name=f"models/{name}.py",
                                           source_hash=source_hash(loaded.source, loaded.overrides)))
    except BuildError as exc:
        return None, f"no C kernel for {name}: {exc}"
    model = module.Model()
    use_compiled_rhs(model, library)
    return model, None


def simulate_on_kernel(model, method: str, rtol: float, t_end: float, t_eval: np.ndarray, atol: float,
                       budget: float, options: dict) -> Run:
    """One run on a compiled rhs, its rhs not wrapped (a wrapper would hide the kernel's native stepping),
    stopped by simulate's own time_limit (``budget`` wall seconds); costed in CPU seconds of this process.
    The status says whether simulate really stepped on the kernel (stats["compiled_rhs"])."""
    started = time.process_time()
    try:
        result = model.simulate(t_end, method=method, rtol=rtol, atol=atol, t_eval=t_eval, outputs=[],
                                time_limit=budget, **{"scale_atol": True, **options})
    except Exception as exc:  # a failed run is a result too
        return Run(method, rtol, f"failed: {exc}", cpu=time.process_time() - started)
    cpu = time.process_time() - started
    s = result.stats
    if not s["complete"]:
        return Run(method, rtol, f"over budget ({budget:.0f} s wall) at t = {s['stopped_at']:.3g} s", cpu=cpu,
                   nfev=s["nfev"])
    if not s["compiled_rhs"]:
        return Run(method, rtol, "failed: not run on the C kernel", cpu=cpu)
    return Run(method, rtol, "ok", cpu=cpu, nfev=s["nfev"], njev=s["njev"], nlu=s["nlu"],
               steps=s.get("n_steps", 0), y=result.y)


class Rounds:
    """C-kernel rows whose repeats run in rounds after the first run of every row of their section, so that a
    slow spell of the shared machine meets one repeat of a row rather than all of them (merge_repeats then
    takes the median). ``first`` runs a row once; ``finish`` runs the repeats and updates the rows."""

    def __init__(self):
        self.rows: list[tuple[dict, tuple, list[Run]]] = []

    def first(self, *args) -> Run:
        run = simulate_on_kernel(*args)
        self.rows.append(({}, args, [run]))
        return run

    def keep(self, row: dict) -> dict:
        """The row (a report dict) the last ``first`` run belongs to; returned for appending."""
        self.rows[-1][0].update(row)
        self.rows[-1] = (row, *self.rows[-1][1:])
        return row

    def finish(self) -> None:
        for _ in range(REPEATS - 1):
            for _, args, done in self.rows:
                if done[-1].status == "ok":
                    done.append(simulate_on_kernel(*args))
        for row, _, done in self.rows:
            merged, spread = merge_repeats(done)
            row.update(status=merged.status, cpu=merged.cpu, cpu_spread=spread)
            if merged.status != "ok":
                row["error_mm"] = float("nan")
            print(f"  {row['method']} {row['rtol']:g} ({row['rhs']}), repeated: {row['status']} "
                  f"{row['cpu']:.2f} s ({_spread(spread)})", flush=True)
        self.rows = []


def speed_target(window: float = 1.0, horizon: float | None = 3.0, budget: float = 600.0,
                 quick: bool = False) -> dict:
    """Case 1 over its first ``window`` seconds (the impact, the rebound and the bounces after it): the scipy
    methods (implicit ones given the Jacobian's sparsity, so their differences are coloured too) and CVODE's
    variants on the hand-written rhs, against the generated module's RosenbrockW and its default settings
    (RK45) on its numpy rhs, and its RKC and default settings on its C kernel (skipped, with the reason, without
    a C compiler), all measured against one reference. Then, unless ``horizon`` is None, Case 1 over ``horizon``
    seconds against the scipy baseline scaled from the window (see ``_over_the_horizon``). Then the other goals
    of issue 16 (rhs_costs, main_job, compile_job, block_job). Each C-kernel row is run REPEATS times (Rounds)."""
    from scipy.integrate import solve_ivp
    import scipy.sparse as sps

    from .sphere_reference import HandWrittenScene

    module, _ = compile_model("sphere_drop", scratch_dir())
    model = module.Model()
    hand = HandWrittenScene(module.STATE_LAYOUT)
    rows, cols, _ = model._structure
    n = model.x0.size
    sparsity = sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    t = np.linspace(0.0, window, int(round(1000 * window)) + 1)
    z = model.state_names.index("ball.position.x[2]")
    reference = simulate(model, "DOP853", 1e-9, window, t, 1e-3, 10 * budget, {"max_step": 1e-4})
    refined = simulate(model, "DOP853", 1e-10, window, t, 1e-3, 10 * budget, {"max_step": 1e-4})
    if reference.status != "ok" or refined.status != "ok":
        raise RuntimeError(f"the reference failed: {reference.status} / {refined.status}")
    refinement = 1e3 * np.abs(reference.y[z] - refined.y[z]).max()
    print(f"  reference: DOP853 at 1e-10 ({refined.cpu:.0f} s); from 1e-9 the CM moved {refinement:.2g} mm",
          flush=True)

    def error_mm(y):
        return 1e3 * np.abs(y[z] - refined.y[z]).max() if y is not None else float("nan")
    runs = []
    limits = {m: (20.0 if quick else BASELINE_BUDGETS.get(m, budget)) for m in BASELINE_METHODS}
    for method, rtols in (QUICK_METHODS if quick else BASELINE_METHODS).items():
        for rtol in rtols:
            started = time.process_time()
            limit = limits[method]

            def watched(tt, x):
                if time.process_time() - started > limit:
                    raise _OverBudget
                return hand.rhs(tt, x)
            options = {"jac_sparsity": sparsity} if method in ("BDF", "Radau") else {}
            try:
                sol = solve_ivp(watched, (0.0, window), model.x0, method=method, rtol=rtol, atol=rtol * 1e-3,
                                t_eval=t, max_step=2e-4 if method in ("RK45", "RK23", "DOP853") else np.inf,
                                **options)
                cpu = time.process_time() - started
                error = error_mm(sol.y) if sol.success else float("nan")
                status = "ok" if sol.success else f"failed: {sol.message}"
                nfev, njev = int(sol.nfev), int(sol.njev)
            except _OverBudget:
                cpu, error, status, nfev, njev = time.process_time() - started, float("nan"), \
                    f"over budget ({limit:.0f} s)", 0, 0
            runs.append({"side": "scipy", "rhs": RHS_HAND, "method": method, "rtol": rtol, "atol": "rtol x 1e-3",
                         "status": status, "cpu": cpu, "nfev": nfev, "njev": njev, "error_mm": error})
            print(f"  scipy {method} {rtol:g}: {status} {cpu:.1f} s {error:.3g} mm", flush=True)
    skipped = cvode.unavailable()
    jacobian = None
    if skipped:
        print(f"  CVODE skipped: {skipped}", flush=True)
    else:
        typical = cvode.typical_sizes(hand.slices, hand.m, hand.M, hand.J)
        jacobian = cvode.ContactJacobian(hand.rhs, sparsity, hand.slices, hand.dofs, typical)
        for variant in QUICK_VARIANTS if quick else CVODE_VARIANTS:
            row = cvode.run(variant, hand.rhs, model.x0, t, typical=typical,
                            scalar_atol=variant.rtol * SCALAR_ATOL_RATIO, budget=20.0 if quick else CVODE_BUDGET,
                            jacobian=jacobian)
            row["error_mm"] = error_mm(row.pop("y"))
            row.update(side="CVODE", rhs=RHS_HAND)
            row["atol"] = "rtol x typical size" if variant.atol == "per state" else \
                f"{variant.rtol * SCALAR_ATOL_RATIO:g}"
            runs.append(row)
            print(f"  CVODE {variant.label} {variant.rtol:g} atol {row['atol']}: {row['status']} {row['cpu']:.1f} s "
                  f"{row['error_mm']:.3g} mm", flush=True)
    for rtol in OURS_ROSENBROCK[:1] if quick else OURS_ROSENBROCK:
        run = simulate(model, "RosenbrockW", rtol, window, t, 1e-3, budget, {})
        runs.append({"side": "ours", "rhs": RHS_NUMPY, "method": "RosenbrockW", "rtol": rtol, "atol": "rtol x 1e-3",
                     "status": run.status, "cpu": run.cpu, "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu,
                     "error_mm": error_mm(run.y if run.status == "ok" else None)})
        print(f"  ours RosenbrockW {rtol:g}: {run.status} {run.cpu:.1f} s {runs[-1]['error_mm']:.3g} mm", flush=True)
    scene = module.SCENE  # the scene's default settings: what `bondgraph run` uses
    defaults = {key: scene[key] for key in ("max_step", "scale_atol") if key in scene}
    defaults.setdefault("scale_atol", True)
    run = simulate(model, scene["method"], scene["rtol"], window, t, scene["atol"] / scene["rtol"], budget, defaults)
    scene_atol = f"{scene['atol']:g}{' physical' if defaults['scale_atol'] else ''}"
    runs.append({"side": "ours, defaults", "rhs": RHS_NUMPY, "method": scene["method"], "rtol": scene["rtol"],
                 "atol": scene_atol, "status": run.status, "cpu": run.cpu, "nfev": run.nfev,
                 "njev": run.njev, "nlu": run.nlu, "error_mm": error_mm(run.y if run.status == "ok" else None)})
    print(f"  ours {scene['method']} defaults: {run.status} {run.cpu:.1f} s {runs[-1]['error_mm']:.3g} mm", flush=True)
    # the same module with its C kernel: simulate steps RKC and RK45 in C (bondgraph_runtime/native.py)
    kernel_model, kernel_skipped = on_c_kernel("sphere_drop", module)
    if kernel_skipped:
        print(f"  C kernel rows skipped: {kernel_skipped}", flush=True)
    else:
        limit = 20.0 if quick else KERNEL_BUDGET
        rounds = Rounds()
        for rtol in OURS_RKC:
            run = rounds.first(kernel_model, "RKC", rtol, window, t, rtol * RKC_ATOL_RATIO, limit,
                               {"max_step": RKC_MAX_STEP})
            runs.append(rounds.keep({"side": "ours", "rhs": RHS_C, "method": "RKC", "rtol": rtol,
                                     "atol": f"rtol x {RKC_ATOL_TEXT} physical", "status": run.status,
                                     "cpu": run.cpu, "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu,
                                     "error_mm": error_mm(run.y if run.status == "ok" else None)}))
            print(f"  ours RKC {rtol:g} (C kernel): {run.status} {run.cpu:.2f} s {runs[-1]['error_mm']:.3g} mm",
                  flush=True)
        run = rounds.first(kernel_model, scene["method"], scene["rtol"], window, t, scene["atol"], limit, defaults)
        runs.append(rounds.keep({"side": "ours, defaults", "rhs": RHS_C, "method": scene["method"],
                                 "rtol": scene["rtol"], "atol": scene_atol, "status": run.status, "cpu": run.cpu,
                                 "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu,
                                 "error_mm": error_mm(run.y if run.status == "ok" else None)}))
        print(f"  ours {scene['method']} defaults (C kernel): {run.status} {run.cpu:.2f} s "
              f"{runs[-1]['error_mm']:.3g} mm", flush=True)
        rounds.finish()

    def best(*sides):
        good = [r for r in runs if r["side"] in sides and r["status"] == "ok" and r["error_mm"] <= 0.1]
        return min(good, key=lambda r: r["cpu"]) if good else None
    base, sundials = best("scipy"), best("CVODE")
    ours = best("ours", "ours, defaults")
    good_numpy = [r for r in runs if r["side"].startswith("ours") and r["rhs"] == RHS_NUMPY and r["status"] == "ok"
                  and r["error_mm"] <= 0.1]
    ours_numpy = min(good_numpy, key=lambda r: r["cpu"]) if good_numpy else None
    result = {"window": window, "quick": quick, "reference_cpu": refined.cpu, "reference_refinement_mm": refinement,
              "runs": runs, "baseline": base, "cvode": sundials, "cvode_skipped": skipped, "ours": ours,
              "kernel_skipped": kernel_skipped,
              "ours_numpy": ours_numpy,
              "ratio": (base["cpu"] / ours["cpu"]) if base and ours else None,
              "cvode_ratio": (sundials["cpu"] / ours["cpu"]) if sundials and ours else None,
              "jacobian": None if jacobian is None else
              {"groups": len(jacobian.groups) + len(jacobian.ball_columns), "nnz": int(jacobian.sparsity.nnz)}}
    result["horizon"] = None if horizon is None else \
        _over_the_horizon(model, kernel_model, horizon, base["cpu"] * horizon / window if base else None, budget)
    # issue 16's other goals, in this same run
    result["rhs"] = _attempt(rhs_costs, hand, model, kernel_model, t, refined.y, 10 if quick else 30)
    result["main_job"] = _attempt(main_job, QUICK_PAPER_T_END if quick else None)
    result["compile"] = _attempt(compile_job)
    result["block"] = _attempt(block_job, quick)
    return result


def _over_the_horizon(model, kernel_model, horizon: float, baseline_cpu: float | None, budget: float) -> dict:
    """Case 1 over the whole horizon, measured against the whole scene's reference (DOP853 at 1e-10,
    confirmed at 1e-9): the whole scene's and the mirrored half scene's (models/sphere_drop_mirror.py, which
    holds the symmetric trajectory the reference is on: docs/benchmarks/rest_stability.md) RosenbrockW on
    their numpy rhs, and their RKC on their C kernels (``kernel_model``: the whole scene's, or None), the
    half's AutoRKC too (a whole scene's RosenbrockW stretches would leave the symmetric rest). Each row
    also gives how far the CM went sideways off the reference: whether the run stayed on the symmetric rest."""
    t = np.linspace(0.0, horizon, int(round(1000 * horizon)) + 1)
    cm = [model.state_names.index(f"ball.position.x[{k}]") for k in range(3)]
    reference = simulate(model, "DOP853", 1e-9, horizon, t, 1e-3, 10 * budget, {"max_step": 2e-4})
    refined = simulate(model, "DOP853", 1e-10, horizon, t, 1e-3, 10 * budget, {"max_step": 2e-4})
    refinement = 1e3 * np.abs(reference.y[cm[2]] - refined.y[cm[2]]).max()
    half_module, _ = compile_model("sphere_drop_mirror", scratch_dir())
    half = half_module.Model()
    half_kernel, half_skipped = on_c_kernel("sphere_drop_mirror", half_module)
    if half_skipped:
        print(f"  C kernel rows of the mirrored half skipped: {half_skipped}", flush=True)
    plans = [("whole scene", model, RHS_NUMPY, "RosenbrockW", (1e-3,)),
             ("whole scene", kernel_model, RHS_C, "RKC", HORIZON_RKC),
             ("mirrored half", half, RHS_NUMPY, "RosenbrockW", (1e-3, 7e-4, 5e-4, 3e-4)),
             ("mirrored half", half_kernel, RHS_C, "RKC", HORIZON_RKC),
             ("mirrored half", half_kernel, RHS_C, "AutoRKC", HORIZON_AUTORKC)]
    runs, rounds = [], Rounds()
    for label, sim, rhs, method, rtols in plans:
        if sim is None:
            continue
        at = [sim.state_names.index(f"ball.position.x[{k}]") for k in range(3)]
        for rtol in rtols:
            if rhs == RHS_C:
                run = rounds.first(sim, method, rtol, horizon, t, rtol * RKC_ATOL_RATIO, KERNEL_BUDGET,
                                   {"max_step": RKC_MAX_STEP})
                atol = f"rtol x {RKC_ATOL_TEXT} physical"
            else:
                run = simulate(sim, method, rtol, horizon, t, 1e-3, budget, {})
                atol = "rtol x 1e-3"
            ok = run.status == "ok"
            error = 1e3 * np.abs(run.y[at[2]] - refined.y[cm[2]]).max() if ok else float("nan")
            sideways = 1e3 * max(np.abs(run.y[at[k]] - refined.y[cm[k]]).max() for k in (0, 1)) if ok \
                else float("nan")
            runs.append({"model": label, "rhs": rhs, "method": method, "rtol": rtol, "atol": atol,
                         "status": run.status, "cpu": run.cpu, "cpu_spread": None, "nfev": run.nfev,
                         "njev": run.njev, "nlu": run.nlu, "error_mm": error, "sideways_mm": sideways})
            if rhs == RHS_C:
                rounds.keep(runs[-1])
            print(f"  {horizon:g} s, {label}, {method} {rtol:g} ({rhs}): {run.status} {run.cpu:.1f} s "
                  f"{error:.3g} mm, sideways {sideways:.3g} mm", flush=True)
    rounds.finish()
    good = [r for r in runs if r["status"] == "ok" and r["error_mm"] <= 0.1]
    ours = min(good, key=lambda r: r["cpu"]) if good else None
    return {"horizon": horizon, "reference_refinement_mm": refinement, "runs": runs,
            "baseline_cpu": baseline_cpu, "ours": ours, "half_kernel_skipped": half_skipped,
            "ratio": baseline_cpu / ours["cpu"] if ours and baseline_cpu else None}


def run_child(args: list[str], env: dict[str, str], timeout: float = CHILD_TIMEOUT) -> dict:
    """``python args`` in a fresh interpreter at the repository root, MPLBACKEND=Agg and ``env`` added: its
    status, wall seconds and CPU seconds (its own and those of its children, a C compiler's included)."""
    cpu, started = _children_cpu(), time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                              env={**os.environ, "MPLBACKEND": "Agg", **env})
        status = "ok" if proc.returncode == 0 else \
            f"exit {proc.returncode}: {(proc.stderr.strip().splitlines() or ['no output'])[-1]}"
    except subprocess.TimeoutExpired:
        status = f"did not finish within {timeout:g} s"
    return {"status": status, "wall": time.perf_counter() - started, "cpu": _children_cpu() - cpu}


def main_job(t_end: float | None = None) -> dict:
    """What ``./run.sh`` runs (MAIN_JOB), with a fresh compile cache and its outputs in a temporary folder:
    cold (the first run after install), warm (the module reused), and cold on the numpy rhs (``--kernel
    python``, its own cache entry) as the baseline. Each: run_child's figures and the case1.json it wrote."""
    runs = {}
    with tempfile.TemporaryDirectory(prefix="bondgraph-bench-paper-") as tmp:
        env = {"BONDGRAPH_CACHE_DIR": str(Path(tmp) / "cache")}
        horizon = ["--t-end", f"{t_end:g}"] if t_end else []
        for label, extra in (("cold", []), ("warm", []), ("numpy", ["--kernel", "python"])):
            out = Path(tmp) / label
            run = run_child([*MAIN_JOB, "--out", str(out), *horizon, *extra], env)
            summary = out / "case1.json"
            run["numbers"] = json.loads(summary.read_text()) if run["status"] == "ok" else None
            runs[label] = run
            print(f"  main job, {label}: {run['status']} {run['wall']:.1f} s wall, {run['cpu']:.1f} CPU s",
                  flush=True)
    return {"t_end": t_end, "runs": runs}


def paper_checks(numbers: dict) -> list[dict]:
    """Case 1's bounds (bondgraph/paper_bounds.py) against ``numbers`` (a case1.json)."""
    return check(1, numbers)


def compile_job() -> dict:
    """``bondgraph compile models/sphere_drop.py -o <tmp>`` in a fresh interpreter, with a fresh cache."""
    with tempfile.TemporaryDirectory(prefix="bondgraph-bench-compile-") as tmp:
        run = run_child([*COMPILE_JOB, "-o", str(Path(tmp) / "m.py")],
                        {"BONDGRAPH_CACHE_DIR": str(Path(tmp) / "cache")})
    print(f"  compile: {run['status']} {run['cpu']:.1f} CPU s, {run['wall']:.1f} s wall", flush=True)
    return run


def rhs_costs(hand, model, kernel_model, t: np.ndarray, y: np.ndarray, rounds: int) -> dict:
    """The hand-written numpy rhs, the generated numpy rhs and (with ``kernel_model``) the generated C kernel's
    at the sampled state nearest RHS_AT: median CPU per call over interleaved batches, each one's median
    ratio to the hand-written one, and the largest difference of each from the hand-written (relative)."""
    k = int(np.argmin(np.abs(t - RHS_AT)))
    x = np.ascontiguousarray(y[:, k])
    sides = {"hand": hand.rhs, "numpy": model.rhs}
    if kernel_model is not None:
        sides["c"] = kernel_model.rhs
    costs = interleaved_cpu([lambda f=f: f(0.0, x) for f in sides.values()], rounds=rounds)
    reference = hand.rhs(0.0, x)
    gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
    out = {"t": float(t[k]), "touching": int((x[gaps] > 0).sum())}
    for (name, f), cost in zip(sides.items(), costs):
        out[name] = {"cpu": cost["cpu_median"], "ratio": cost["ratio"],
                     "difference": float(np.abs(f(0.0, x) - reference).max() / np.abs(reference).max())}
    print(f"  rhs at t = {out['t']:g} s: " + ", ".join(f"{name} {v['cpu'] * 1e6:.1f} us ({v['ratio']:.2f}x)"
                                                     for name, v in out.items() if isinstance(v, dict)), flush=True)
    return out


def block_job(quick: bool) -> dict:
    """Case 1 on the finer block with the scene's integrator on its C kernel, as benchmarks/scaling.py's C part
    measures it in a subprocess of its own (``--child --part c``), over BLOCK_SPAN (quick: a tiny mesh, a
    short span)."""
    divisions, span = (QUICK_BLOCK, QUICK_BLOCK_SPAN) if quick else (BLOCK, BLOCK_SPAN)
    mesh = "x".join(map(str, divisions))
    got = scaling._run_child(divisions, "RK45", scaling.WINDOW, scaling.SIM_BUDGET, "c",
                             scaling.LONG_BUDGETS.get(mesh, 900.0), (span,))
    got["span"] = span
    run = got.get("runs", {}).get(f"{span:g}", {})
    print(f"  block {mesh}, {span:g} s: {got.get('error') or scaling._run_note(run)} "
          f"{run.get('cpu_s', float('nan')):.1f} CPU s", flush=True)
    return got


def _attempt(fn, *args) -> dict:
    """fn(*args), or what went wrong: a goal that cannot be measured is a result too."""
    try:
        return fn(*args)
    except Exception as exc:
        print(f"  {fn.__name__} failed: {exc}", flush=True)
        return {"error": f"{type(exc).__name__}: {exc}"}


def _seconds(cpu: float) -> str:
    return f"{cpu:.2f}" if cpu < 10 else f"{cpu:.1f}"


def _spread(spread) -> str:
    """A repeated row's CPU spread as the tables show it ("-": run once)."""
    return f"{_seconds(spread[0])}-{_seconds(spread[1])}" if spread else "-"


def goal_verdict(ours: dict | None, base: dict | None, sundials: dict | None, cvode_skipped: str | None) -> str:
    """Whether the measured rows meet GOAL: ours within 0.1 mm, at least GOAL["ratio"] x the best of scipy
    and of CVODE, in at most GOAL["cpu"] CPU s. Each part as measured."""
    if ours is None:
        return "not met: no run of ours within 0.1 mm"
    parts, met = [], True
    for label, other in (("scipy", base), ("CVODE", sundials)):
        if other is None:
            met = False
            parts.append(f"no {label} row to compare with"
                         + (" (CVODE skipped)" if label == "CVODE" and cvode_skipped else " within 0.1 mm"))
            continue
        ratio = other["cpu"] / ours["cpu"]
        met &= ratio >= GOAL["ratio"]
        parts.append(f"{ratio:.3g}x {label} ({'>=' if ratio >= GOAL['ratio'] else '<'} {GOAL['ratio']:g}x)")
    fast = ours["cpu"] <= GOAL["cpu"]
    met &= fast
    parts.append(f"{_seconds(ours['cpu'])} CPU s ({'<=' if fast else '>'} {GOAL['cpu']:g} s)")
    return ("**met**" if met else "**not met**") + ": " + ", ".join(parts)


def _named(r: dict) -> str:
    """A row as the prose names it: method, rtol (CVODE's atol), CPU (a repeated row's: its median) and error."""
    return f"{r['method']} at {r['rtol']:g}" + (f", atol {r['atol']}" if r.get("side") == "CVODE" else "") \
        + f" ({_seconds(r['cpu'])} s, {r['error_mm']:.2g} mm)"


def _cpu_text(r: dict) -> str:
    spread = r.get("cpu_spread")
    return f"{_seconds(r['cpu'])} CPU s" + (f" (median of {REPEATS}, {_spread(spread)})" if spread else "")


def _best(runs: list[dict], **match) -> dict | None:
    """The cheapest ok row within 0.1 mm among ``runs`` whose fields equal ``match``."""
    good = [r for r in runs if r["status"] == "ok" and r["error_mm"] <= 0.1
            and all(r.get(k) == v for k, v in match.items())]
    return min(good, key=lambda r: r["cpu"]) if good else None


def _goal(goal: str, target: str, measured: str, baseline: str = "-", ratio: str = "-", met: bool | None = None,
          note: str = "") -> dict:
    return {"goal": goal, "target": target, "measured": measured, "baseline": baseline, "ratio": ratio,
            "met": met, "note": note}


def _first_second_goal(result: dict) -> dict:
    o, b, c = result["ours"], result["baseline"], result["cvode"]
    goal, target = "Case 1, first 1 s within 0.1 mm", \
        f">= {GOAL['ratio']:g}x the best scipy and CVODE on the hand-written rhs, <= {GOAL['cpu']:g} CPU s"
    if o is None:
        return _goal(goal, target, f"no run of ours within 0.1 mm over {result['window']:g} s", met=False)
    baselines = [f"{label} {_named(r)}" for label, r in (("scipy", b), ("CVODE", c)) if r]
    ratios = [f"{r['cpu'] / o['cpu']:.3g}x {label}" for label, r in (("scipy", b), ("CVODE", c)) if r]
    return _goal(goal, target, f"first {result['window']:g} s: {o['method']} at {o['rtol']:g} on "
                 f"{RHS_PROSE[o['rhs']]}, {_cpu_text(o)}, {o['error_mm']:.2g} mm",
                 "; ".join(baselines) + " (hand-written numpy rhs)" if baselines else "none within 0.1 mm",
                 ", ".join(ratios) or "-",
                 goal_verdict(o, b, c, result["cvode_skipped"]).startswith("**met**"))


def _half_goal(result: dict) -> dict:
    goal, target = "mirrored half, 3 s within 0.1 mm", f"<= {GOAL['cpu']:g} CPU s"
    h = result["horizon"]
    if h is None:
        return _goal(goal, target, "not measured: this run has no 3 s horizon")
    ours, numpy = _best(h["runs"], model="mirrored half"), _best(h["runs"], model="mirrored half", rhs=RHS_NUMPY)
    if ours is None:
        return _goal(goal, target, f"no run within 0.1 mm over {h['horizon']:g} s", met=False)
    return _goal(goal, target, f"{ours['method']} at {ours['rtol']:g} on {RHS_PROSE[ours['rhs']]}, "
                 f"{_cpu_text(ours)}, {ours['error_mm']:.2g} mm",
                 f"on its numpy rhs: {_named(numpy)}" if numpy else "no numpy run within 0.1 mm",
                 f"{numpy['cpu'] / ours['cpu']:.3g}x" if numpy else "-", ours["cpu"] <= GOAL["cpu"])


def _failed(job: dict | None) -> str | None:
    """Why a job's figures are missing (None: they are there)."""
    if job is None:
        return "not measured"
    return f"failed: {job['error']}" if "error" in job else None


def _main_job_goal(result: dict) -> dict:
    goal = "`./run.sh` main job: whole scene, 3 s, default settings"
    target = f"<= {GOALS['main_job_wall']:g} s wall after install, every paper number within its bound"
    job = result.get("main_job")
    if _failed(job):
        return _goal(goal, target, _failed(job), met=False)
    cold, warm, numpy = (job["runs"][k] for k in ("cold", "warm", "numpy"))
    if cold["status"] != "ok":
        return _goal(goal, target, f"fresh cache: {cold['status']}", met=False)
    checks = [paper_checks(r["numbers"]) if r["numbers"] else [] for r in (cold, warm)]
    within = [sum(c["status"] == "within" for c in group) for group in checks]
    measured = (f"{cold['numbers']['t_end']:g} s: {cold['wall']:.1f} s wall ({cold['cpu']:.1f} CPU s) with a "
                "fresh cache; reused: " + (f"{warm['wall']:.1f} s wall" if warm["status"] == "ok" else warm["status"])
                + f"; paper numbers within their bounds: {within[0]} of {len(BOUNDS[1])}")
    baseline = (f"on the numpy rhs (`--kernel python`), fresh cache: {numpy['wall']:.1f} s wall"
                if numpy["status"] == "ok" else f"on the numpy rhs: {numpy['status']}")
    ratio = f"{numpy['wall'] / cold['wall']:.3g}x" if numpy["status"] == "ok" else "-"
    met = cold["wall"] <= GOALS["main_job_wall"] and all(n == len(BOUNDS[1]) for n in within)
    return _goal(goal, target, measured, baseline, ratio, met)


def _compile_goal(result: dict) -> dict:
    goal, target = "compile of models/sphere_drop.py", \
        f"<= {GOALS['compile_cpu']:g} s; `run` reuses the generated module"
    job = result.get("compile")
    if _failed(job) or job["status"] != "ok":
        return _goal(goal, target, _failed(job) or job["status"], ISSUE_FIGURES["compile"], met=False)
    runs = (result.get("main_job") or {}).get("runs", {})
    numbers = runs.get("warm", {}).get("numbers") or {}
    reused = bool(numbers.get("compiled_module_reused"))
    return _goal(goal, target, f"`bondgraph compile`: {job['cpu']:.1f} CPU s ({job['wall']:.1f} s wall); the "
                 f"second main job reused the module: {'yes' if reused else 'no'}"
                 + (f" ({runs['warm']['wall']:.1f} s wall)" if numbers else ""),
                 ISSUE_FIGURES["compile"], "-", job["cpu"] <= GOALS["compile_cpu"] and reused)


def _rhs_goal(result: dict) -> dict:
    goal, target = "generated rhs against the hand-written numpy rhs", f"<= {GOALS['rhs_ratio']:g}x"
    got = result.get("rhs")
    if _failed(got):
        return _goal(goal, target, _failed(got), met=False)
    sides = {"numpy": "generated numpy", "c": "generated C kernel"}
    ours = {k: got[k] for k in sides if k in got}
    best = min(ours, key=lambda k: ours[k]["ratio"])
    return _goal(goal, target, f"at t = {got['t']:g} s ({got['touching']} nodes in contact): "
                 + ", ".join(f"{sides[k]} {v['cpu'] * 1e6:.1f} us" for k, v in ours.items()),
                 f"hand-written numpy rhs: {got['hand']['cpu'] * 1e6:.1f} us",
                 ", ".join(f"{sides[k]} {v['ratio']:.2f}x" for k, v in ours.items()),
                 ours[best]["ratio"] <= GOALS["rhs_ratio"], f"by the {sides[best]}")


def _block_goal(result: dict) -> dict:
    goal, target = "Case 1 on the 70x8x6 block, 3 s", f"<= {GOALS['block_cpu'] / 60:g} minutes"
    job = result.get("block")
    if _failed(job):
        return _goal(goal, target, _failed(job), ISSUE_FIGURES["block"], met=False)
    run = job["runs"][f"{job['span']:g}"]
    per_call = f"numpy rhs {job['numpy_rhs_s'] / job['c_rhs_s']:.2g}x the C kernel's per call"
    return _goal(goal, target, f"{job['mesh']}, {job['span']:g} s: {job['scene']['method']} on its C kernel, "
                 f"{run['cpu_s']:.1f} CPU s ({run['wall_s']:.1f} s wall), {scaling._run_note(run)}",
                 ISSUE_FIGURES["block"] + " (not measured)", per_call,
                 run.get("complete", False) and run["cpu_s"] <= GOALS["block_cpu"])


def goal_rows(result: dict) -> list[dict]:
    """One row per goal of issue 16, from this run's figures."""
    return [_first_second_goal(result), _half_goal(result), _main_job_goal(result), _compile_goal(result),
            _rhs_goal(result), _block_goal(result)]


def goals_section(result: dict) -> list[str]:
    """The report's first section: goal_rows as a table, the main job's paper numbers, and how each was taken."""
    smoke = " (smoke run)" if result["quick"] else ""
    lines = ["## Every goal of issue 16, side by side", "",
             ("**Quick run: every figure below is a smoke run on shortened spans and a tiny mesh, not a "
              "measurement.** " if result["quick"] else "")
             + "Each row measured in this one run. Case 1's first second and the mirrored half: the sections "
             f"below (their C-kernel rows run {REPEATS} times, judged on the median CPU). The main job: "
             f"`python {' '.join(MAIN_JOB)}` (what `./run.sh` runs) in a subprocess with a fresh, empty compile "
             "cache (BONDGRAPH_CACHE_DIR) and its outputs in a temporary folder, then again with that cache "
             "warm, and once on the numpy rhs (`--kernel python`, its own cache entry); wall time of the "
             "command, CPU of it and its children (the C compiler's included); its paper numbers against the "
             "bounds of tests/test_scenes.py's test_paper_case. The compile: `bondgraph compile "
             "models/sphere_drop.py -o <tmp>` in a subprocess, fresh cache, judged on CPU. The rhs: median CPU "
             "per call over interleaved batches (benchmarks/timing.py) at the reference's state nearest "
             f"{RHS_AT:g} s, ratios the median over rounds. The block: benchmarks/scaling.py's C part "
             "(`--child --part c`) in its own subprocess, the scene's integrator on the C kernel; the issue's "
             "RK45 projection is quoted, not re-run.", "",
             "| goal | measured now | baseline | ratio | the goal | met? |", "|---|---|---|---|---|---|"]
    for g in goal_rows(result):
        met = "-" if g["met"] is None else ("**yes**" if g["met"] else "**no**")
        note = f" {g['note']}" if g["note"] and g["met"] is not None else ""
        lines.append(f"| {g['goal']} | {g['measured']} | {g['baseline']} | {g['ratio']} | {g['target']} | "
                     f"{met}{note}{smoke if g['met'] is not None else ''} |")
    job = result.get("main_job") or {}
    runs = job.get("runs", {})
    numbers = [runs.get(k, {}).get("numbers") for k in ("cold", "warm")]
    if numbers[0]:
        warm = {c["name"]: c for c in paper_checks(numbers[1])} if numbers[1] else {}
        lines += ["", "The main job's paper numbers (fresh cache; the reused run's where they differ):", ""]
        left_out: dict[str, list[str]] = {}  # one line per reason
        for c in paper_checks(numbers[0]):
            if c["value"] is None:
                left_out.setdefault(c["status"], []).append(c["name"])
                continue
            other = warm.get(c["name"])
            differs = other is not None and other["value"] != c["value"]
            lines.append(f"- {c['name']}: {_number(c['value'])} (bound {c['bound']}): {c['status']}"
                         + (f"; reused: {_number(other['value'])}, {other['status']}" if differs else ""))
        lines += [f"- {', '.join(names)}: {status}" for status, names in left_out.items()]
    return lines + [""]


def _number(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
    return "-" if value is None else f"{value:.6g}"


def write_speed_target(result: dict) -> None:
    window = result["window"]
    jac = result["jacobian"]
    smallest = min((r["error_mm"] for r in result["runs"] if r["status"] == "ok"), default=float("nan"))
    load = result.get("load")
    lines = ["# Case 1 speed target", "", *goals_section(result), f"## Case 1's first {window:g} s", "",
             ("**A quick run (`--quick`): a smoke test on a shortened window with a few methods, not a "
              "measurement.**\n\n" if result["quick"] else "")
             + f"Case 1's first {window:g} s"
             + (" (the impact, the rebound and the bounces after it)" if window >= 0.5 else "")
             + ", the CM height within 0.1 mm of a reference: the generated module with DOP853 at rtol 1e-10 (max "
             f"step 0.1 ms; {result['reference_cpu']:.0f} CPU s); refining it from rtol 1e-9 moved the CM height "
             f"by at most {result['reference_refinement_mm']:.2g} mm (the smallest error reported below: "
             f"{smallest:.2g} mm). Errors are the "
             "largest over a 1 ms grid. Costs are CPU seconds of one process, one run after another, on a "
             "shared 2-core machine"
             + (f" (load average {load[0]:.1f} when this run started, {load[1]:.1f} when it ended)" if load else "")
             + ": ratios of runs in one report are what to read. Regenerate with "
             "`./run.sh bench speed_target --docs` (about 45 minutes; `--quick` for a smoke run). The rhs column "
             "says which rhs a row ran on: the hand-written numpy rhs, the generated module's numpy rhs, or the "
             "generated module's C kernel.", "",
             "- **scipy** (`solve_ivp`) on the hand-written rhs (`benchmarks/sphere_reference.py`), atol = rtol x "
             "1e-3; explicit methods with a 0.2 ms step bound (a free fall must not step over the contact), BDF "
             "and Radau given the Jacobian's sparsity (their differences are coloured).",
             "- **CVODE** (SUNDIALS, through scikit-sundae, the optional extra `bench`) on the same rhs: BDF at "
             "most order 2 (`BDF<=2`) or up to its default 5, with GMRES (SPGMR, 30 Krylov vectors, no "
             "preconditioner; CVODE's own difference quotients for the Jacobian-vector products) or with the "
             "sparse direct SuperLU_MT (the one sparse direct solver scikit-sundae wraps; KLU is not there) "
             "given a forward-difference Jacobian of the hand-written rhs"
             + (f" over the generated module's recorded sparsity ({jac['nnz']} entries), coloured so that one "
                f"Jacobian costs about {jac['groups']} rhs calls plus one per state of a lane in contact "
                "(`benchmarks/cvode.py`: the sphere's rows are dense over the lanes, but a lane out of contact "
                "adds exact zeros there)" if jac else "")
             + ". atol = rtol x each state's typical size (a block node's mass x 0.1 m/s for its momentum, "
             "1 mm for its displacement, the sphere's mass x 0.5 m/s, a lane's gap 1 mm and its stretches "
             "0.1 mm, ...: `SCALES` in `benchmarks/cvode.py`, read off the first second), or one scalar atol "
             "for comparison (rtol x 1e-3, as the scipy rows). The rhs column counts every call: CVODE's, its "
             "Krylov difference quotients' and the Jacobian's.",
             "- **ours**: the generated module (`models/sphere_drop.py`). On its numpy rhs: RosenbrockW, atol = "
             "rtol x 1e-3 on the states as they are (scale_atol False), and the scene's default settings "
             "(`SCENE`: RK45, atol in physical units). On its C kernel (the rhs compiled to C, built as "
             "`tests/test_compiled_rhs.py` builds it; simulate then takes RKC's and RK45's steps in C, "
             f"`bondgraph_runtime/native.py`): RKC, atol = rtol x {RKC_ATOL_TEXT} in physical units "
             f"(simulate's scale_atol=True), max step {1e3 * RKC_MAX_STEP:g} ms, and `SCENE`'s RK45 again. A "
             "numpy run is stopped past its CPU budget by a wrapper around rhs; a C-kernel run, whose rhs a "
             f"wrapper would take off the kernel, by simulate's `time_limit` ({KERNEL_BUDGET:g} wall s). The "
             "rhs column counts the rhs calls of the steps (RKC's spectral-radius estimates included), not "
             f"those of RosenbrockW's Jacobians (counted in their column). Each C-kernel row is run {REPEATS} "
             "times, the repeats in rounds after the first run of every C-kernel row of its section, so that a slow "
             "spell of the shared machine meets one repeat of a row rather than all (the same trajectory: their "
             "counters are checked equal, the samples are the first's); its CPU column is the median, the spread (min-max) beside it, and the goal is "
             "judged on the median. The numpy rows, long, run once.", ""]
    if result["cvode_skipped"]:
        lines += [f"CVODE rows skipped: {result['cvode_skipped']}.", ""]
    if result.get("kernel_skipped"):
        lines += [f"C-kernel rows skipped: {result['kernel_skipped']}.", ""]
    lines += ["| side | rhs | method | rtol | atol | status | CPU (s) | CPU min-max (s) | rhs calls | Jacobians | "
              "CM error (mm) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["runs"]:
        lines.append(f"| {r['side']} | {r['rhs']} | {r['method']} | {r['rtol']:g} | {r['atol']} | {r['status']} | "
                     f"{_seconds(r['cpu'])} | {_spread(r.get('cpu_spread'))} | {r['nfev']} | {r.get('njev', 0)} | "
                     f"{r['error_mm']:.3g} |")
    b, c, o = result["baseline"], result["cvode"], result["ours"]
    lines += ["", f"Fastest within 0.1 mm over {window:g} s (goal: ours at least {GOAL['ratio']:g}x the best of "
                  f"scipy and of CVODE, in at most {GOAL['cpu']:g} CPU s):", ""]
    defaults_note = " (the scene's defaults)" if o and o["side"] == "ours, defaults" else ""
    lines.append(f"- ours: {_named(o)}{defaults_note}, on {RHS_PROSE[o['rhs']]}" if o else
                 "- ours: no run within 0.1 mm")
    for label, other, ratio in (("scipy", b, result["ratio"]), ("CVODE", c, result["cvode_ratio"])):
        if other is None:
            lines.append(f"- {label}: no run within 0.1 mm" if not (label == "CVODE" and result["cvode_skipped"])
                         else f"- {label}: skipped")
        else:
            lines.append(f"- {label}: {_named(other)}, on {RHS_PROSE[other['rhs']]}"
                         + (f"; ours is **{ratio:.3g}x** as fast" if ratio else ""))
    on_numpy = result.get("ours_numpy")
    if on_numpy and o and on_numpy is not o:
        against = [f"{other['cpu'] / on_numpy['cpu']:.2g}x {label}" for label, other in (("scipy", b), ("CVODE", c))
                   if other]
        lines.append(f"- ours on a numpy rhs, as the baselines: {_named(on_numpy)}"
                     + (f"; {' and '.join(against)}" if against else ""))
    lines.append(f"- goal {goal_verdict(o, b, c, result['cvode_skipped'])}")
    h = result["horizon"]
    if h is None:
        write_atomically(out_dir() / "speed_target.md", "\n".join(lines) + "\n")
        return
    lines += ["", f"## Case 1 over {h['horizon']:g} s", "",
              f"The issue's target: the CM height within 0.1 mm over {h['horizon']:g} s, against the baseline "
              f"of scipy above scaled from {result['window']:g} s to {h['horizon']:g} s"
              + (f" ({h['baseline_cpu']:.0f} s)." if h["baseline_cpu"] else " (none was within 0.1 mm).")
              + f" Reference: the whole scene, DOP853 at rtol 1e-10 (1e-9 differs by "
                f"{h['reference_refinement_mm']:.2g} mm). Past about 1 s the reference sits on a rest that is "
                "unstable to rolling sideways (rest_stability.md); the mirrored half scene "
                "(`models/sphere_drop_mirror.py`, the same equations on the symmetric motion) cannot leave it. "
                "RosenbrockW runs on the numpy rhs (atol = rtol x 1e-3 on the states as they are), RKC on the "
                f"model's C kernel (atol = rtol x {RKC_ATOL_TEXT} in physical units, max step "
                f"{1e3 * RKC_MAX_STEP:g} ms), and on the mirrored half's AutoRKC with the same settings (RKC "
                "through the bounces, RosenbrockW at rest: the max step bounds its RKC steps). Sideways: the largest distance of the CM from the reference's "
                "across the block (either horizontal axis); a run counts as on the symmetric rest while that "
                f"stays within 0.1 mm. C-kernel rows: the median of {REPEATS} runs, as above.", ""]
    if h.get("half_kernel_skipped"):
        lines += [f"C-kernel rows of the mirrored half skipped: {h['half_kernel_skipped']}.", ""]
    lines += ["| model | rhs | method | rtol | status | CPU (s) | CPU min-max (s) | rhs calls | Jacobians | LU | "
              "CM error (mm) | sideways (mm) | on the symmetric rest |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in h["runs"]:
        rest = "-" if r["status"] != "ok" else ("yes" if r["sideways_mm"] <= 0.1 else "no")
        lines.append(f"| {r['model']} | {r['rhs']} | {r['method']} | {r['rtol']:g} | {r['status']} | "
                     f"{_seconds(r['cpu'])} | {_spread(r.get('cpu_spread'))} | {r['nfev']} | {r['njev']} | "
                     f"{r['nlu']} | {r['error_mm']:.3g} | {r['sideways_mm']:.3g} | {rest} |")
    o = h["ours"]
    lines += ["", f"Fastest within 0.1 mm over {h['horizon']:g} s: the {o['model']} with {o['method']} at "
                  f"{o['rtol']:g} on {RHS_PROSE[o['rhs']]} ({_seconds(o['cpu'])} s, {o['error_mm']:.2g} mm): "
                  f"**{h['ratio']:.3g}x** the scaled baseline."
              if o and h["ratio"] else f"No run within 0.1 mm over {h['horizon']:g} s."]
    if o and o["model"] != "whole scene":
        w = _best(h["runs"], model="whole scene")
        lines.append("")
        lines.append(f"The whole scene's fastest within 0.1 mm: {w['method']} at {w['rtol']:g} on "
                     f"{RHS_PROSE[w['rhs']]} ({_seconds(w['cpu'])} s, {w['error_mm']:.2g} mm)"
                     + (f": {h['baseline_cpu'] / w['cpu']:.3g}x the scaled baseline." if h["baseline_cpu"] else ".")
                     if w else "No run of the whole scene within 0.1 mm.")
    write_atomically(out_dir() / "speed_target.md", "\n".join(lines) + "\n")


def main(quick: bool = False) -> None:
    """--quick: the first 0.1 s with a few methods of each side, no 3 s horizon, and the other goals on short
    spans and a tiny mesh (a few minutes)."""
    load = os.getloadavg()[0]
    result = speed_target(window=0.1, horizon=None, quick=True) if quick else speed_target()
    result["load"] = (load, os.getloadavg()[0])
    write_speed_target(result)
    print(f"wrote {shown(out_dir() / 'speed_target.md')}")
