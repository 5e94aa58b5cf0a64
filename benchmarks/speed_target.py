"""Case 1's speed target: the generated simulator, on its numpy rhs and on its C kernel, against the best
scipy method and the best SUNDIALS CVODE variant on a hand-written rhs of the same equations
(benchmarks/sphere_reference.py), over the first second (impact, rebound, bounces) and over the whole 3 s.

Costs are CPU seconds of this process, one run after another. CVODE needs the optional extra ``bench``
(scikit-sundae); without it its rows are skipped with the reason printed and written. Writes speed_target.md
(``./run.sh bench speed_target [--docs]``, about 40 minutes; ``--quick`` about a minute).
"""

from __future__ import annotations

import os
import time

import numpy as np

from . import cvode
from .common import compile_model, out_dir, scratch_dir, shown, write_atomically
from .work_precision import Run, _OverBudget, simulate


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
RKC_ATOL_RATIO, RKC_MAX_STEP = 1e-3, 2e-4
RKC_ATOL_TEXT = f"{RKC_ATOL_RATIO:.0e}".replace("e-0", "e-")  # "1e-3", as the other rows write it
KERNEL_BUDGET = 120.0  # simulate's time_limit: wall seconds
RHS_HAND, RHS_NUMPY, RHS_C = "hand-written, numpy", "generated, numpy", "generated, C kernel"
RHS_PROSE = {RHS_HAND: "the hand-written numpy rhs", RHS_NUMPY: "the generated module's numpy rhs",
             RHS_C: "the generated module's C kernel"}
GOAL = {"ratio": 10.0, "cpu": 2.0}  # issue 16: >= 10x the best of scipy and of CVODE, at most 2 CPU s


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


def speed_target(window: float = 1.0, horizon: float | None = 3.0, budget: float = 600.0,
                 quick: bool = False) -> dict:
    """Case 1 over its first ``window`` seconds (the impact, the rebound and the bounces after it): the scipy
    methods (implicit ones given the Jacobian's sparsity, so their differences are coloured too) and CVODE's
    variants on the hand-written rhs, against the generated module's RosenbrockW and its default settings
    (RK45) on its numpy rhs, and its RKC and default settings on its C kernel (skipped, with the reason, without
    a C compiler), all measured against one reference. Then, unless ``horizon`` is None, Case 1 over ``horizon``
    seconds against the scipy baseline scaled from the window (see ``_over_the_horizon``)."""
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
        for rtol in OURS_RKC:
            run = simulate_on_kernel(kernel_model, "RKC", rtol, window, t, rtol * RKC_ATOL_RATIO, limit,
                                     {"max_step": RKC_MAX_STEP})
            runs.append({"side": "ours", "rhs": RHS_C, "method": "RKC", "rtol": rtol,
                         "atol": f"rtol x {RKC_ATOL_TEXT} physical", "status": run.status, "cpu": run.cpu,
                         "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu,
                         "error_mm": error_mm(run.y if run.status == "ok" else None)})
            print(f"  ours RKC {rtol:g} (C kernel): {run.status} {run.cpu:.2f} s {runs[-1]['error_mm']:.3g} mm",
                  flush=True)
        run = simulate_on_kernel(kernel_model, scene["method"], scene["rtol"], window, t, scene["atol"], limit,
                                 defaults)
        runs.append({"side": "ours, defaults", "rhs": RHS_C, "method": scene["method"], "rtol": scene["rtol"],
                     "atol": scene_atol, "status": run.status, "cpu": run.cpu, "nfev": run.nfev,
                     "njev": run.njev, "nlu": run.nlu, "error_mm": error_mm(run.y if run.status == "ok" else None)})
        print(f"  ours {scene['method']} defaults (C kernel): {run.status} {run.cpu:.2f} s "
              f"{runs[-1]['error_mm']:.3g} mm", flush=True)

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
    return result


def _over_the_horizon(model, kernel_model, horizon: float, baseline_cpu: float | None, budget: float) -> dict:
    """Case 1 over the whole horizon, measured against the whole scene's reference (DOP853 at 1e-10,
    confirmed at 1e-9): the whole scene's and the mirrored half scene's (models/sphere_drop_mirror.py, which
    holds the symmetric trajectory the reference is on: docs/benchmarks/rest_stability.md) RosenbrockW on
    their numpy rhs, and their RKC on their C kernels (``kernel_model``: the whole scene's, or None). Each row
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
             ("mirrored half", half_kernel, RHS_C, "RKC", HORIZON_RKC)]
    runs = []
    for label, sim, rhs, method, rtols in plans:
        if sim is None:
            continue
        at = [sim.state_names.index(f"ball.position.x[{k}]") for k in range(3)]
        for rtol in rtols:
            if rhs == RHS_C:
                run = simulate_on_kernel(sim, method, rtol, horizon, t, rtol * RKC_ATOL_RATIO, KERNEL_BUDGET,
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
                         "status": run.status, "cpu": run.cpu, "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu,
                         "error_mm": error, "sideways_mm": sideways})
            print(f"  {horizon:g} s, {label}, {method} {rtol:g} ({rhs}): {run.status} {run.cpu:.1f} s "
                  f"{error:.3g} mm, sideways {sideways:.3g} mm", flush=True)
    good = [r for r in runs if r["status"] == "ok" and r["error_mm"] <= 0.1]
    ours = min(good, key=lambda r: r["cpu"]) if good else None
    return {"horizon": horizon, "reference_refinement_mm": refinement, "runs": runs,
            "baseline_cpu": baseline_cpu, "ours": ours, "half_kernel_skipped": half_skipped,
            "ratio": baseline_cpu / ours["cpu"] if ours and baseline_cpu else None}


def _seconds(cpu: float) -> str:
    return f"{cpu:.2f}" if cpu < 10 else f"{cpu:.1f}"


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


def write_speed_target(result: dict) -> None:
    window = result["window"]
    jac = result["jacobian"]
    smallest = min((r["error_mm"] for r in result["runs"] if r["status"] == "ok"), default=float("nan"))
    load = result.get("load")
    lines = ["# Case 1 speed target", "",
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
             "`./run.sh bench speed_target --docs` (about 40 minutes; `--quick` for a smoke run). The rhs column "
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
             "those of RosenbrockW's Jacobians (counted in their column).", ""]
    if result["cvode_skipped"]:
        lines += [f"CVODE rows skipped: {result['cvode_skipped']}.", ""]
    if result.get("kernel_skipped"):
        lines += [f"C-kernel rows skipped: {result['kernel_skipped']}.", ""]
    lines += ["| side | rhs | method | rtol | atol | status | CPU (s) | rhs calls | Jacobians | CM error (mm) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["runs"]:
        lines.append(f"| {r['side']} | {r['rhs']} | {r['method']} | {r['rtol']:g} | {r['atol']} | {r['status']} | "
                     f"{_seconds(r['cpu'])} | {r['nfev']} | {r.get('njev', 0)} | {r['error_mm']:.3g} |")
    b, c, o = result["baseline"], result["cvode"], result["ours"]

    def named(r):
        return f"{r['method']} at {r['rtol']:g}" + (f", atol {r['atol']}" if r["side"] == "CVODE" else "") \
            + f" ({_seconds(r['cpu'])} s, {r['error_mm']:.2g} mm)"
    lines += ["", f"Fastest within 0.1 mm over {window:g} s (goal: ours at least {GOAL['ratio']:g}x the best of "
                  f"scipy and of CVODE, in at most {GOAL['cpu']:g} CPU s):", ""]
    defaults_note = " (the scene's defaults)" if o and o["side"] == "ours, defaults" else ""
    lines.append(f"- ours: {named(o)}{defaults_note}, on {RHS_PROSE[o['rhs']]}" if o else
                 "- ours: no run within 0.1 mm")
    for label, other, ratio in (("scipy", b, result["ratio"]), ("CVODE", c, result["cvode_ratio"])):
        if other is None:
            lines.append(f"- {label}: no run within 0.1 mm" if not (label == "CVODE" and result["cvode_skipped"])
                         else f"- {label}: skipped")
        else:
            lines.append(f"- {label}: {named(other)}, on {RHS_PROSE[other['rhs']]}"
                         + (f"; ours is **{ratio:.3g}x** as fast" if ratio else ""))
    on_numpy = result.get("ours_numpy")
    if on_numpy and o and on_numpy is not o:
        against = [f"{other['cpu'] / on_numpy['cpu']:.2g}x {label}" for label, other in (("scipy", b), ("CVODE", c))
                   if other]
        lines.append(f"- ours on a numpy rhs, as the baselines: {named(on_numpy)}"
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
                f"{1e3 * RKC_MAX_STEP:g} ms). Sideways: the largest distance of the CM from the reference's "
                "across the block (either horizontal axis); a run counts as on the symmetric rest while that "
                "stays within 0.1 mm.", ""]
    if h.get("half_kernel_skipped"):
        lines += [f"C-kernel rows of the mirrored half skipped: {h['half_kernel_skipped']}.", ""]
    lines += ["| model | rhs | method | rtol | status | CPU (s) | rhs calls | Jacobians | LU | CM error (mm) | "
              "sideways (mm) | on the symmetric rest |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in h["runs"]:
        rest = "-" if r["status"] != "ok" else ("yes" if r["sideways_mm"] <= 0.1 else "no")
        lines.append(f"| {r['model']} | {r['rhs']} | {r['method']} | {r['rtol']:g} | {r['status']} | "
                     f"{_seconds(r['cpu'])} | {r['nfev']} | {r['njev']} | {r['nlu']} | {r['error_mm']:.3g} | "
                     f"{r['sideways_mm']:.3g} | {rest} |")
    o = h["ours"]
    lines += ["", f"Fastest within 0.1 mm over {h['horizon']:g} s: the {o['model']} with {o['method']} at "
                  f"{o['rtol']:g} on {RHS_PROSE[o['rhs']]} ({_seconds(o['cpu'])} s, {o['error_mm']:.2g} mm): "
                  f"**{h['ratio']:.3g}x** the scaled baseline."
              if o and h["ratio"] else f"No run within 0.1 mm over {h['horizon']:g} s."]
    whole = [r for r in h["runs"] if r["model"] == "whole scene" and r["status"] == "ok" and r["error_mm"] <= 0.1]
    if o and o["model"] != "whole scene":
        w = min(whole, key=lambda r: r["cpu"]) if whole else None
        lines.append("")
        lines.append(f"The whole scene's fastest within 0.1 mm: {w['method']} at {w['rtol']:g} on "
                     f"{RHS_PROSE[w['rhs']]} ({_seconds(w['cpu'])} s, {w['error_mm']:.2g} mm)"
                     + (f": {h['baseline_cpu'] / w['cpu']:.3g}x the scaled baseline." if h["baseline_cpu"] else ".")
                     if w else "No run of the whole scene within 0.1 mm.")
    write_atomically(out_dir() / "speed_target.md", "\n".join(lines) + "\n")


def main(quick: bool = False) -> None:
    """--quick: the first 0.1 s with a few methods of each side and no 3 s horizon (about a minute)."""
    load = os.getloadavg()[0]
    result = speed_target(window=0.1, horizon=None, quick=True) if quick else speed_target()
    result["load"] = (load, os.getloadavg()[0])
    write_speed_target(result)
    print(f"wrote {shown(out_dir() / 'speed_target.md')}")
