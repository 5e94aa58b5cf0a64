"""Case 1's speed target: the generated simulator against the best scipy method on a hand-written rhs of the
same equations (benchmarks/sphere_reference.py), over the first impact and over the whole 3 s.

Costs are CPU seconds of this process, one run after another. Writes speed_target.md
(``./run.sh bench speed_target [--docs]``, about 25 minutes).
"""

from __future__ import annotations

import time

import numpy as np

from .common import compile_model, out_dir, scratch_dir, shown, write_atomically
from .work_precision import _OverBudget, simulate


BASELINE_METHODS = {"RK45": [1e-4], "RK23": [1e-3, 1e-4], "DOP853": [1e-5], "LSODA": [1e-4], "BDF": [1e-4],
                    "Radau": [1e-4]}
BASELINE_BUDGETS = {"LSODA": 120.0, "BDF": 120.0, "Radau": 120.0}


def speed_target(window: float = 0.5, horizon: float = 3.0, budget: float = 600.0) -> dict:
    """Case 1 over its first ``window`` seconds (the first impact and rebound): the best scipy method on the
    hand-written rhs (implicit ones given the Jacobian's sparsity, so their differences are coloured too)
    against the generated module's RosenbrockW, both measured against one reference. Then the issue's
    target: Case 1 over ``horizon`` seconds, against the baseline scaled from the window (see
    ``_over_the_horizon``)."""
    from scipy.integrate import solve_ivp

    from .sphere_reference import HandWrittenScene

    module, _ = compile_model("sphere_drop", scratch_dir())
    model = module.Model()
    hand = HandWrittenScene(module.STATE_LAYOUT)
    rows, cols, _ = model._structure
    n = model.x0.size
    import scipy.sparse as sps

    sparsity = sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    t = np.linspace(0.0, window, 501)
    z = model.state_names.index("ball.position.x[2]")
    reference = simulate(model, "DOP853", 1e-9, window, t, 1e-3, 10 * budget, {"max_step": 1e-4})
    refined = simulate(model, "DOP853", 1e-10, window, t, 1e-3, 10 * budget, {"max_step": 1e-4})
    refinement = 1e3 * np.abs(reference.y[z] - refined.y[z]).max()
    runs = []
    for method, rtols in BASELINE_METHODS.items():
        for rtol in rtols:
            started = time.process_time()

            limit = BASELINE_BUDGETS.get(method, budget)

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
                error = 1e3 * np.abs(sol.y[z] - refined.y[z]).max() if sol.success else float("nan")
                status = "ok" if sol.success else f"failed: {sol.message}"
                nfev = int(sol.nfev)
            except _OverBudget:
                cpu, error, status, nfev = time.process_time() - started, float("nan"), \
                    f"over budget ({limit:.0f} s)", 0
            runs.append({"side": "hand-written rhs, scipy", "method": method, "rtol": rtol, "status": status,
                         "cpu": cpu, "nfev": nfev, "error_mm": error})
            print(f"  baseline {method} {rtol:g}: {status} {cpu:.1f} s {error:.3g} mm", flush=True)
    for rtol in (1e-3, 3e-4, 1e-4):
        run = simulate(model, "RosenbrockW", rtol, window, t, 1e-3, budget, {})
        error = 1e3 * np.abs(run.y[z] - refined.y[z]).max() if run.status == "ok" else float("nan")
        runs.append({"side": "generated module", "method": "RosenbrockW", "rtol": rtol, "status": run.status,
                     "cpu": run.cpu, "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu, "error_mm": error})
        print(f"  ours RosenbrockW {rtol:g}: {run.status} {run.cpu:.1f} s {error:.3g} mm", flush=True)

    def best(side):
        good = [r for r in runs if r["side"] == side and r["status"] == "ok" and r["error_mm"] <= 0.1]
        return min(good, key=lambda r: r["cpu"]) if good else None
    base, ours = best("hand-written rhs, scipy"), best("generated module")
    result = {"window": window, "reference_refinement_mm": refinement, "runs": runs, "baseline": base,
              "ours": ours, "ratio": (base["cpu"] / ours["cpu"]) if base and ours else None}
    result["horizon"] = _over_the_horizon(model, horizon, base["cpu"] * horizon / window if base else None, budget)
    return result


def _over_the_horizon(model, horizon: float, baseline_cpu: float | None, budget: float) -> dict:
    """Case 1 over the whole horizon, measured against the whole scene's reference (DOP853 at 1e-10,
    confirmed at 1e-9): the whole scene's RosenbrockW, and the mirrored half scene's
    (models/sphere_drop_mirror.py), which holds the symmetric trajectory the reference is on
    (docs/benchmarks/rest_stability.md)."""
    t = np.linspace(0.0, horizon, int(round(1000 * horizon)) + 1)
    z = model.state_names.index("ball.position.x[2]")
    reference = simulate(model, "DOP853", 1e-9, horizon, t, 1e-3, 10 * budget, {"max_step": 2e-4})
    refined = simulate(model, "DOP853", 1e-10, horizon, t, 1e-3, 10 * budget, {"max_step": 2e-4})
    refinement = 1e3 * np.abs(reference.y[z] - refined.y[z]).max()
    half_module, _ = compile_model("sphere_drop_mirror", scratch_dir())
    half = half_module.Model()
    runs = []
    for label, sim, rtols in (("whole scene", model, (1e-3,)), ("mirrored half", half, (1e-3, 7e-4, 5e-4, 3e-4))):
        height = sim.state_names.index("ball.position.x[2]")
        for rtol in rtols:
            run = simulate(sim, "RosenbrockW", rtol, horizon, t, 1e-3, budget, {})
            error = 1e3 * np.abs(run.y[height] - refined.y[z]).max() if run.status == "ok" else float("nan")
            runs.append({"model": label, "method": "RosenbrockW", "rtol": rtol, "status": run.status,
                         "cpu": run.cpu, "nfev": run.nfev, "njev": run.njev, "nlu": run.nlu, "error_mm": error})
            print(f"  {horizon:g} s, {label}, RosenbrockW {rtol:g}: {run.status} {run.cpu:.1f} s {error:.3g} mm",
                  flush=True)
    good = [r for r in runs if r["status"] == "ok" and r["error_mm"] <= 0.1]
    ours = min(good, key=lambda r: r["cpu"]) if good else None
    return {"horizon": horizon, "reference_refinement_mm": refinement, "runs": runs,
            "baseline_cpu": baseline_cpu, "ours": ours,
            "ratio": baseline_cpu / ours["cpu"] if ours and baseline_cpu else None}


def write_speed_target(result: dict) -> None:
    lines = ["# Case 1 speed target", "",
             f"Case 1's first {result['window']:g} s (the first impact and rebound), CM height within 0.1 mm of a "
             f"reference (DOP853 at rtol 1e-10; refining it from 1e-9 changed the CM by "
             f"{result['reference_refinement_mm']:.2g} mm). Scipy methods run on the hand-written rhs "
             "(`benchmarks/sphere_reference.py`), BDF and Radau given the Jacobian's sparsity; ours is the "
             "generated module's RosenbrockW. Regenerate with `./run.sh bench speed_target --docs`.", "",
             "| side | method | rtol | status | CPU (s) | rhs | CM error (mm) |", "|---|---|---|---|---|---|---|"]
    for r in result["runs"]:
        lines.append(f"| {r['side']} | {r['method']} | {r['rtol']:g} | {r['status']} | {r['cpu']:.1f} | "
                     f"{r['nfev']} | {r['error_mm']:.3g} |")
    b, o = result["baseline"], result["ours"]
    lines += ["", f"Fastest within 0.1 mm: scipy {b['method']} at {b['rtol']:g} ({b['cpu']:.1f} s) against "
                  f"RosenbrockW at {o['rtol']:g} ({o['cpu']:.1f} s): **{result['ratio']:.1f}x**."
              if b and o else "No pair of runs within 0.1 mm on both sides."]
    h = result["horizon"]
    lines += ["", f"## Case 1 over {h['horizon']:g} s", "",
              f"The issue's target: the CM height within 0.1 mm over {h['horizon']:g} s, against the baseline "
              f"above scaled from {result['window']:g} s to {h['horizon']:g} s"
              + (f" ({h['baseline_cpu']:.0f} s)." if h["baseline_cpu"] else " (none was within 0.1 mm).")
              + f" Reference: the whole scene, DOP853 at rtol 1e-10 (1e-9 differs by "
                f"{h['reference_refinement_mm']:.2g} mm). Past about 1 s the reference sits on a rest that is "
                "unstable to rolling sideways (rest_stability.md): the whole scene's RosenbrockW leaves it, the "
                "mirrored half scene (`models/sphere_drop_mirror.py`, the same equations on the symmetric "
                "motion) cannot.", "",
              "| model | method | rtol | status | CPU (s) | rhs | Jacobians | LU | CM error (mm) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in h["runs"]:
        lines.append(f"| {r['model']} | {r['method']} | {r['rtol']:g} | {r['status']} | {r['cpu']:.1f} | "
                     f"{r['nfev']} | {r['njev']} | {r['nlu']} | {r['error_mm']:.3g} |")
    o = h["ours"]
    lines += ["", f"Fastest within 0.1 mm over {h['horizon']:g} s: the {o['model']} with RosenbrockW at "
                  f"{o['rtol']:g} ({o['cpu']:.1f} s): **{h['ratio']:.1f}x** the scaled baseline."
              if o and h["ratio"] else f"No run within 0.1 mm over {h['horizon']:g} s."]
    write_atomically(out_dir() / "speed_target.md", "\n".join(lines) + "\n")


def main(quick: bool = False) -> None:
    write_speed_target(speed_target(window=0.1, horizon=0.3) if quick else speed_target())
    print(f"wrote {shown(out_dir() / 'speed_target.md')}")
