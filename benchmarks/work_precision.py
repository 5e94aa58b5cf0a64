"""Work-precision: error against cost for every scene and integrator, and the defaults chosen from it.

For each scene a reference solution comes from the tightest run, confirmed by a refinement; every other
run is measured against it (errors named per scene: the sphere's CM for the paper's scenes) and costed
(CPU time, rhs and Jacobian evaluations, factorizations). The fastest run within the scene's bound is its
recommended default. Writes work_precision.md, work_precision.json and one log-log plot per scene (into
out/benchmarks/, or docs/benchmarks/ with --docs). Costs are CPU seconds of this process, one run after another.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .common import DOCS, compile_model, out_dir, scratch_dir, shown, write_atomically
from .rest_stability import push_growth


class _OverBudget(Exception):
    pass


# A scene's default is the fastest run within this part of its bound: an error measured at one tolerance
# scatters between neighbouring tolerances (it is not monotone in rtol for RosenbrockW and on Case 2)
MARGIN = 0.5
# C-kernel runs shorter than this (CPU s) are repeated: their cost is the median of C_REPEATS runs, which
# take the same steps (this shared machine's timings of one run scatter by up to 1.8x)
C_REPEAT_BELOW, C_REPEATS = 15.0, 3


@dataclass
class Run:
    method: str
    rtol: float
    status: str  # "ok", "failed: ...", "over budget at t = ..."
    cpu: float = float("nan")
    nfev: int = 0
    njev: int = 0
    nlu: int = 0
    steps: int = 0
    atol: float = float("nan")  # as given to simulate
    scale_atol: bool = False  # True: atol in each state's physical unit (simulate multiplies by its scale)
    y: np.ndarray | None = None  # sampled states, (n_states, n_samples)
    errors: dict[str, float] = field(default_factory=dict)
    cpu_runs: list[float] = field(default_factory=list)  # a repeated run's CPU seconds; cpu is their median


@dataclass
class Scene:
    name: str
    t_end: float
    samples: int
    methods: dict[str, list[float]]  # method -> rtols
    reference: tuple[str, float]  # (method, rtol); refined at rtol / 10
    errors: Callable[[object, np.ndarray, np.ndarray, np.ndarray], dict[str, float]]
    headline: str  # the error that decides the default, and its bound
    bound: float
    unit: str
    atol_ratio: float = 1e-3
    explicit_options: dict = field(default_factory=dict)  # for RK45, RK23, DOP853, RKC (and the reference)
    budget: float = 600.0  # CPU seconds per run
    budgets: dict = field(default_factory=dict)  # per method, where it differs
    physical_atol: tuple = ("RKC", "AutoRKC")  # methods whose atol is in physical units (scale_atol=True)
    c_methods: dict = field(default_factory=dict)  # method -> rtols on the C kernel (none: not measured there)


HEADLINE_STATES = "states, max error relative to their block's range"


def _cm_height_errors(model, t, y, ref):
    x, lateral, z = (model.state_names.index(f"ball.position.x[{k}]") for k in range(3))
    first = t <= min(0.2, t[-1])
    early = t <= STABLE_WINDOW
    return {"CM height, max over time (mm)": 1e3 * np.abs(y[z] - ref[z]).max(),
            "first-impact lowest CM (mm)": 1e3 * abs(y[z][first].min() - ref[z][first].min()),
            "final CM height (mm)": 1e3 * abs(y[z][-1] - ref[z][-1]),
            f"CM height, first {STABLE_WINDOW:g} s (mm)": 1e3 * np.abs(y[z][early] - ref[z][early]).max(),
            "CM sideways, max (mm)": 1e3 * max(np.abs(y[x] - ref[x]).max(), np.abs(y[lateral] - ref[lateral]).max())}


# Case 1's resting sphere is unstable to rolling sideways (rest_stability.py measures it): a method that does
# not keep the scene's mirror symmetry to the last bit leaves the reference's symmetric rest once round-off has
# grown, as a drop 1 nm off the middle line does. The CM height over this first window is reported beside.
STABLE_WINDOW = 2.0


def _cm_position_errors(model, t, y, ref):
    cm = [model.state_names.index(f"ball.position.x[{k}]") for k in range(3)]
    gap = np.linalg.norm(y[cm] - ref[cm], axis=0)
    at = np.searchsorted(t, 1.5)
    return {"CM position, max over time (mm)": 1e3 * gap.max(),
            "rolled distance at 1.5 s (mm)": 1e3 * abs(y[cm[0]][at] - ref[cm[0]][at]),
            "final CM position (mm)": 1e3 * gap[-1]}


def _state_errors(model, t, y, ref):
    """The largest error of any state, relative to the range of its element's block of states (a momentum
    that symmetry keeps at 1e-19 is measured against its block, not against itself)."""
    worst = 0.0
    for _, _, offset, size in model.state_layout:
        block = slice(offset, offset + size)
        scale = np.abs(ref[block]).max() + 1e-300
        worst = max(worst, float(np.abs(y[block] - ref[block]).max() / scale))
    return {HEADLINE_STATES: worst}



SPHERE_METHODS = {"RosenbrockW": [1e-3, 3e-4, 1e-4], "RK45": [1e-5], "DOP853": [1e-6], "LSODA": [1e-4], "BDF": [1e-4],
                  "Radau": [1e-4]}
# RKC (explicit Runge-Kutta-Chebyshev) for the drop, whose stiffness (the FEM block's stiffness-proportional
# damping) lies along the negative real axis; it runs with atol in physical units (Scene.physical_atol)
SPHERE_RKC = [3e-2, 1e-2, 3e-3]
# scipy's implicit methods on the contact scenes (and on the consistent-mass block, whose exact Jacobian holds
# the dense inverse of its mass matrix) are stopped early: each step refactorises the exact
# Jacobian of a 4153-state system (BDF needed 159 s for the first 0.12 s when measured)
SPHERE_BUDGETS = {"LSODA": 120.0, "BDF": 120.0, "Radau": 120.0}
# On the C kernel: the methods that were within reach on the numpy rhs (scipy's implicit ones are over their
# budgets there for their Jacobians and factorizations, which the C kernel does not speed up); RK45 and RKC
# step in C, the others step in Python on the compiled rhs
SPHERE_C = {"RK45": [1e-5], "DOP853": [1e-6], "RKC": SPHERE_RKC}
# AutoRKC (RKC handing the rest over to RosenbrockW) on the mirrored half, which holds the symmetry by
# construction; on the whole scene RosenbrockW's round-off would leave the unstable symmetric rest
SPHERE_AUTORKC = [1e-2, 5e-3, 3e-3]
SCENES = {
    "sphere_drop": Scene("sphere_drop", 3.0, 3001, {**SPHERE_METHODS, "RKC": SPHERE_RKC}, ("DOP853", 1e-9),
                         _cm_height_errors,
                         "CM height, max over time (mm)", 0.1, "mm", budget=900.0,
                         budgets=SPHERE_BUDGETS, explicit_options={"max_step": 2e-4},
                         c_methods={**SPHERE_C, "RosenbrockW": [1e-3, 3e-4]}),
    # Case 1 as half a scene (models/sphere_drop_mirror.py): the symmetric trajectory, held exactly
    # (RosenbrockW's error near 0.1 mm is not monotone in rtol at single runs: the sweep is finer there)
    "sphere_drop_mirror": Scene("sphere_drop_mirror", 3.0, 3001,
                                {**SPHERE_METHODS, "RosenbrockW": [1e-3, 7e-4, 5e-4, 3e-4, 1e-4], "RKC": SPHERE_RKC},
                                ("DOP853", 1e-9), _cm_height_errors,
                                "CM height, max over time (mm)", 0.1, "mm", budget=900.0,
                                budgets=SPHERE_BUDGETS, explicit_options={"max_step": 2e-4},
                                c_methods={**SPHERE_C, "RosenbrockW": [7e-4, 5e-4], "AutoRKC": SPHERE_AUTORKC}),
    # Case 2's RosenbrockW converges with its tolerance (2.5, 0.46, 0.10 mm at 1e-3, 3e-4, 1e-4): one more;
    # the rolling needs RKC at tighter tolerances than the drop
    "sphere_roll": Scene("sphere_roll", 4.0, 4001, {**SPHERE_METHODS, "RosenbrockW": [1e-3, 3e-4, 1e-4, 3e-5],
                                                    "RKC": [1e-3, 3e-4, 1e-4]},
                         ("DOP853", 1e-9), _cm_position_errors,
                         "CM position, max over time (mm)", 0.1, "mm", budget=900.0,
                         budgets=SPHERE_BUDGETS, explicit_options={"max_step": 2e-4},
                         c_methods={**SPHERE_C, "RKC": [1e-3, 3e-4, 1e-4], "RosenbrockW": [1e-4]}),
    # RKC on soft_block and chain shows where it does not pay: the block's stiffness is oscillatory (eigenvalues
    # off the real axis, where RKC's stability region is thin), the chain is not stiff. DOP853's cost on the
    # block is set by its stability, not its tolerance: it goes on to 1e-9, where its error meets the bound
    "soft_block": Scene("soft_block", 0.1, 501,
                        {**{m: [1e-3, 1e-4, 1e-5, 1e-6] for m in ("RosenbrockW", "RK45")},
                         "DOP853": [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9],
                         **{m: [1e-4] for m in ("LSODA", "BDF", "Radau")}, "RKC": [1e-4, 1e-6]},
                        ("DOP853", 1e-11), _state_errors, HEADLINE_STATES, 1e-4, "",
                        atol_ratio=1e-4, budgets={"LSODA": 60.0, "BDF": 60.0, "Radau": 60.0}),
    "chain": Scene("chain", 20.0, 2001,
                   {m: [1e-3, 1e-4, 1e-5, 1e-6, 1e-7] for m in ("RosenbrockW", "RK45", "DOP853", "LSODA", "BDF",
                                                              "Radau")} | {"RKC": [1e-4, 1e-6]},
                   ("DOP853", 1e-12), _state_errors, HEADLINE_STATES, 1e-4, "",
                   atol_ratio=1e-4),
}


def simulate(model, method: str, rtol: float, t_end: float, t_eval: np.ndarray, atol_ratio: float,
             budget: float, options: dict) -> Run:
    """One run, costed in CPU seconds of this process (the machine may be shared: CPU time is what a run
    costs, wall time also counts the others), and stopped when it exceeds its budget of CPU seconds."""
    started = time.process_time()
    latest = [0.0]
    rhs = type(model).rhs.__get__(model)

    def watched(t, x, *terms):  # terms: the structured Jacobian's lane terms (rhs's optional argument)
        latest[0] = t
        if time.process_time() - started > budget:
            raise _OverBudget
        return rhs(t, x, *terms)
    # a Python rhs: simulate takes no compiled kernel's steps (a module's numpy rhs, as every run has)
    model.rhs = watched
    # atol on the states as they are (scale_atol False), as the scenes' defaults were chosen, unless the
    # options say otherwise (RKC's atol is in physical units: _options)
    options = {"scale_atol": False, **options}
    atol = rtol * atol_ratio
    tolerances = {"atol": atol, "scale_atol": bool(options["scale_atol"])}
    try:
        # outputs=[]: the errors are taken from the states, and the baseline computes no outputs either
        result = model.simulate(t_end, method=method, rtol=rtol, atol=atol, t_eval=t_eval, outputs=[], **options)
    except _OverBudget:
        return Run(method, rtol, f"over budget ({budget:.0f} s) at t = {latest[0]:.3g} s",
                   cpu=time.process_time() - started, **tolerances)
    except Exception as exc:  # a failed run is a result too
        return Run(method, rtol, f"failed: {exc}", cpu=time.process_time() - started, **tolerances)
    finally:
        del model.rhs
    s = result.stats
    return Run(method, rtol, "ok", cpu=time.process_time() - started, nfev=s["nfev"], njev=s["njev"], nlu=s["nlu"],
               steps=s.get("n_steps", 0), y=result.y, **tolerances)


def simulate_c(model, method: str, rtol: float, t_end: float, t_eval: np.ndarray, atol_ratio: float,
               budget: float, options: dict) -> Run:
    """As :func:`simulate`, on a model whose rhs is its C kernel: not wrapped (a wrapper would take the
    kernel's steps in C away), stopped by simulate's own time_limit (``budget`` wall seconds)."""
    from .speed_target import simulate_on_kernel

    options = {"scale_atol": False, **options}
    run = simulate_on_kernel(model, method, rtol, t_end, t_eval, rtol * atol_ratio, budget, options)
    run.atol, run.scale_atol = rtol * atol_ratio, bool(options["scale_atol"])
    return run


def measure(scene: Scene, quick: bool = False, kernel: str = "python") -> dict:
    """All runs of one scene on ``kernel`` (the module's numpy rhs, "python", or its C kernel, "c"), the
    reference and its refinement on the same rhs, and the default chosen."""
    module, compile_seconds = compile_model(scene.name, scratch_dir())
    model, run, methods = module.Model(), simulate, scene.methods
    if kernel == "c":
        from .speed_target import on_c_kernel

        model, skipped = on_c_kernel(scene.name, module)
        if model is None:
            raise RuntimeError(skipped)
        run, methods = simulate_c, scene.c_methods
    t_end = scene.t_end * (0.1 if quick else 1.0)
    t = np.linspace(0.0, t_end, scene.samples)
    ref_method, ref_rtol = scene.reference
    reference = run(model, ref_method, ref_rtol, t_end, t, scene.atol_ratio, 10 * scene.budget,
                    _options(scene, ref_method))
    refined = run(model, ref_method, ref_rtol / 10, t_end, t, scene.atol_ratio, 10 * scene.budget,
                  _options(scene, ref_method))
    if reference.status != "ok" or refined.status != "ok":
        raise RuntimeError(f"{scene.name}: the reference failed: {reference.status} / {refined.status}")
    refinement = scene.errors(model, t, reference.y, refined.y)
    runs = []
    for method, rtols in methods.items():
        for rtol in rtols:
            args = (model, method, rtol, t_end, t, scene.atol_ratio, scene.budgets.get(method, scene.budget),
                    _options(scene, method))
            done = run(*args)
            if kernel == "c" and done.status == "ok" and done.cpu < C_REPEAT_BELOW:
                done = _median_of_repeats(done, [run(*args) for _ in range(C_REPEATS - 1)])
            if done.status == "ok":
                done.errors = scene.errors(model, t, done.y, refined.y)
            print(f"  {scene.name} ({kernel}) {method} rtol={rtol:g}: {done.status}, {done.cpu:.1f} s, "
                  f"{done.errors.get(scene.headline, float('nan')):.3g} {scene.unit}", flush=True)
            runs.append(done)
    default = choose_default([vars(r) for r in runs], scene.headline, scene.bound)
    smallest = min((r.errors[scene.headline] for r in runs if r.status == "ok"), default=float("nan"))
    return {"scene": scene.name, "kernel": kernel, "t_end": t_end, "compile_seconds": compile_seconds,
            "n_states": int(model.x0.size), "atol_ratio": scene.atol_ratio, "headline": scene.headline, "bound": scene.bound, "unit": scene.unit,
            "reference": {"method": ref_method, "rtol": ref_rtol, "cpu": reference.cpu,
                          "refinement_change": refinement[scene.headline],
                          "smallest_reported_error": smallest},
            "rest_stability": (push_growth(model, t, refined.y)
                               if scene.name == "sphere_drop" and t_end > 1.5 and kernel == "python" else None),
            "runs": [{k: v for k, v in vars(r).items() if k != "y"} for r in runs], "default": default}


def merge_repeats(runs: list[Run]) -> tuple[Run, tuple[float, float]]:
    """One row from repeats of a deterministic run: the first's counters and samples with the median CPU, and
    the CPU's spread (min, max). A repeat that is not ok gives the row its status; repeats whose counters
    differ (the trajectory was not the same) make it a failure."""
    cpus = [r.cpu for r in runs]
    spread = (min(cpus), max(cpus))
    bad = next((r for r in runs if r.status != "ok"), None)
    if bad is not None:
        return bad, spread
    merged = dataclasses.replace(runs[0], cpu=statistics.median(cpus))
    if len({(r.nfev, r.njev, r.nlu, r.steps) for r in runs}) > 1:
        counts = ", ".join(str(r.nfev) for r in runs)
        merged = dataclasses.replace(merged, status=f"failed: repeats differ (rhs calls {counts})", y=None)
    return merged, spread


def _median_of_repeats(first: Run, more: list[Run]) -> Run:
    """merge_repeats of ``first`` and ``more``, keeping every run's CPU seconds (cpu_runs)."""
    merged, _ = merge_repeats([first, *more])
    merged.cpu_runs = [r.cpu for r in (first, *more)]
    return merged


def choose_default(runs: list[dict], headline: str, bound: float) -> dict | None:
    """The fastest run whose headline error is within MARGIN x ``bound``: method, rtol and CPU. A run of the
    same method whose repeats' CPU overlaps the fastest's (the machine's noise cannot tell them apart) and
    that takes fewer rhs calls (the same steps cost the same) is taken instead.

    >>> runs = [{"method": "A", "rtol": 1e-2, "status": "ok", "cpu": 1.0, "nfev": 90, "errors": {"e": 0.08}},
    ...         {"method": "A", "rtol": 1e-3, "status": "ok", "cpu": 2.0, "nfev": 100, "errors": {"e": 0.04},
    ...          "cpu_runs": [1.9, 2.0, 2.6]},
    ...         {"method": "A", "rtol": 1e-4, "status": "ok", "cpu": 1.8, "nfev": 120, "errors": {"e": 0.01},
    ...          "cpu_runs": [1.7, 1.8, 2.1]},
    ...         {"method": "B", "rtol": 1e-3, "status": "over budget", "cpu": 0.5, "nfev": 0, "errors": {}}]
    >>> choose_default(runs, "e", 0.1)
    {'method': 'A', 'rtol': 0.001, 'cpu': 2.0, 'instead_of': {'rtol': 0.0001, 'cpu': 1.8}}
    """
    within = [r for r in runs if r["status"] == "ok" and r["errors"][headline] <= MARGIN * bound]
    if not within:
        return None
    best = min(within, key=lambda r: r["cpu"])

    def spread(r):
        return min(r.get("cpu_runs") or [r["cpu"]]), max(r.get("cpu_runs") or [r["cpu"]])
    ties = [r for r in within if r["method"] == best["method"] and spread(r)[0] <= spread(best)[1]
            and spread(best)[0] <= spread(r)[1]]
    chosen = min(ties, key=lambda r: (r["nfev"], r["cpu"]))
    return {"method": chosen["method"], "rtol": chosen["rtol"], "cpu": chosen["cpu"],
            **({"instead_of": {"rtol": best["rtol"], "cpu": best["cpu"]}} if chosen is not best else {})}


def _options(scene: Scene, method: str) -> dict:
    """Explicit methods keep the scene's step bound (it stops a free fall from stepping over a contact; AutoRKC's
    RKC stretches keep it, its RosenbrockW ones do not); the scene's physical_atol methods (RKC, AutoRKC) take
    atol in each state's physical unit (scale_atol=True)."""
    options = dict(scene.explicit_options) if method in ("RK45", "RK23", "DOP853", "RKC", "AutoRKC") else {}
    if method in scene.physical_atol:
        options["scale_atol"] = True
    return options


def write_report(results: list[dict]) -> None:
    out_dir().mkdir(parents=True, exist_ok=True)
    lines = ["# Work-precision: error against cost", "",
             "Regenerate with `./run.sh bench work_precision --docs` (about an hour and three quarters on this 2-core machine, the C-kernel sections a quarter of an hour; "
             "`--quick` for a smoke run on a tenth of each horizon). Every run is measured against a reference "
             "from the tightest run, refined at a tenth of its tolerance. atol = rtol x the scene's ratio (1e-3 on "
             "the sphere scenes, 1e-4 on soft_block and chain). Every method but RKC and AutoRKC applies it to the "
             "states as they are (simulate's scale_atol=False), as the scenes' defaults were chosen; those two take it in each "
             "state's physical unit (scale_atol=True, simulate's default): the atol column says which, per row. "
             "The explicit methods (RK45, DOP853, RKC, AutoRKC's RKC stretches and the reference) keep the scene's "
             "step bound (max_step 2e-4 on the sphere scenes). A scene's first section runs on the generated module's numpy rhs, "
             "wrapped to keep the run's CPU budget: with a Python rhs simulate steps in Python, so RKC takes "
             "rkc.py's steps there. A section \"on the C kernel\" runs on the module's C kernel (its reference "
             "too), unwrapped and stopped by simulate's time_limit (wall seconds): RK45 and RKC (AutoRKC's too) then step in C, "
             "the other methods step in Python on the compiled rhs. Its default is the scene's `SCENE['c_kernel']`, "
             "the settings `run --kernel c` and `./run.sh` take (bondgraph/language/scene.py). "
             "Runs over their budget are stopped and reported. Costs are CPU seconds of one process on this "
             "machine (it was shared while these were measured; CPU time is what a run costs). "
             "`--kernel c` measures the C-kernel sections alone and keeps the others. A C-kernel run under "
             f"{C_REPEAT_BELOW:g} CPU s is repeated: its CPU is the median of {C_REPEATS} runs that took the same "
             "steps (the fastest and slowest in brackets). A scene's default is the fastest run within half its "
             "bound (a margin for the scatter of an error between neighbouring tolerances), on each rhs: its "
             "`SCENE` and `SCENE['c_kernel']`; where another run of the same method is as fast within the "
             "spread of their repeats, the one with fewer rhs calls.", "",
             "SUNDIALS CVODE and Case 1's first-second target against scipy and CVODE are in "
             "[speed_target.md](speed_target.md): they run on the hand-written rhs "
             "(benchmarks/sphere_reference.py), which these tables, of the generated module, do not.", ""]
    for res in results:
        ref = res["reference"]
        on_c = _kernel(res) == "c"
        lines += [f"## {res['scene']}{' on the C kernel' if on_c else ''} ({res['n_states']} states, "
                  f"{res['t_end']:g} s)", "",
                  f"Reference: {ref['method']} at rtol {ref['rtol']:g} ({ref['cpu']:.1f} s); refining it to "
                  f"rtol {ref['rtol'] / 10:g} changes the headline error by {ref['refinement_change']:.2g}"
                  f"{' ' + res['unit'] if res['unit'] else ''} (the smallest error reported is "
                  f"{ref['smallest_reported_error']:.2g}).", ""]
        # the headline first, then the order the scene's error function gives (a set's order changes per process)
        names = sorted(dict.fromkeys(k for r in res["runs"] for k in r["errors"]), key=lambda k: k != res["headline"])
        lines.append("| method | rtol | atol | status | CPU (s) | rhs | Jacobians | LU | " + " | ".join(names) + " |")
        lines.append("|---|---|---|---|---|---|---|---|" + "---|" * len(names))
        for r in res["runs"]:
            errs = " | ".join(f"{r['errors'][k]:.3g}" if k in r["errors"] else "-" for k in names)
            lines.append(f"| {r['method']} | {r['rtol']:g} | {_atol_cell(res, r)} | {r['status']} | {_cpu_cell(r)} | "
                         f"{r['nfev']} | {r['njev']} | {r['nlu']} | {errs} |")
        stability = res.get("rest_stability")
        if stability:
            lines += ["", f"The sphere's rest is unstable to rolling sideways: a sideways push of "
                          f"{stability['push']:g} kg m/s on the reference state at t = {stability['at']:g} s grows "
                          f"{stability['growth']:.3g}-fold in {stability['span']:g} s (DOP853 at 1e-8; rate "
                          f"{stability['rate']:.3g} per s, the sphere {stability['sideways_mm']:.2g} mm sideways). "
                          "The reference stays on the symmetric rest because its explicit steps keep the mirror "
                          "symmetry to the last bit; a drop 1 nm off the middle line leaves it, as RosenbrockW's "
                          "round-off does (rest_stability.md). Hence the CM height over the first "
                          f"{STABLE_WINDOW:g} s beside the headline."]
        scene = SCENES.get(res["scene"])
        missing = [m for m in ((scene.c_methods if on_c else scene.methods) if scene else ())
                   if m not in {r["method"] for r in res["runs"]}]
        if missing:
            lines += ["", f"Not measured in this report: {', '.join(missing)} (added to the scene since it was "
                          f"measured; `--scene {res['scene']}{' --kernel c' if on_c else ''}` measures it)."]
        d = res["default"] = choose_default(res["runs"], res["headline"], res["bound"])  # today's rule, also on
        # a section kept from an older report
        unit = f"{' ' + res['unit'] if res['unit'] else ''}"
        tie = d and d.get("instead_of")
        lines += ["", (f"Default{' on the C kernel' if on_c else ''}: **{d['method']} at rtol {d['rtol']:g}** "
                       f"({d['cpu']:.1f} s), the fastest run with {res['headline']} within "
                       f"{MARGIN * res['bound']:g}{unit}, half the bound of {res['bound']:g}{unit}"
                       + (f" (as fast, within the spread of the repeats, as rtol {tie['rtol']:g} at "
                          f"{tie['cpu']:.1f} s, with fewer rhs calls)." if tie else ".")
                       if d else f"No run kept {res['headline']} within {MARGIN * res['bound']:g}{unit}, half the "
                                 f"bound of {res['bound']:g}{unit}."),
                  f"![{res['scene']}]({_plot_name(res)})", ""]
        _plot(res)
    write_atomically(out_dir() / "work_precision.md", "\n".join(lines) + "\n")
    write_atomically(out_dir() / "work_precision.json", json.dumps(results, indent=1, default=float) + "\n")


def _cpu_cell(run: dict) -> str:
    """CPU seconds; for a repeated run the median and, in brackets, the fastest and slowest."""
    spread = run.get("cpu_runs") or []
    return f"{run['cpu']:.1f}" + (f" ({min(spread):.1f}-{max(spread):.1f})" if len(spread) > 1 else "")


def _atol_cell(res: dict, run: dict) -> str:
    """The run's atol and its convention: "states" (on the states as they are) or "physical" (scale_atol).
    A report measured before runs kept them had every atol at rtol x the scene's ratio, on the states."""
    atol = run.get("atol")
    if atol is None or atol != atol:
        atol = run["rtol"] * res.get("atol_ratio", SCENES[res["scene"]].atol_ratio if res["scene"] in SCENES else
                                     float("nan"))
    return f"{atol:g} ({'physical' if run.get('scale_atol', False) else 'states'})"


def _plot(res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for method in dict.fromkeys(r["method"] for r in res["runs"]):
        pts = [(r["cpu"], r["errors"][res["headline"]]) for r in res["runs"]
               if r["method"] == method and r["status"] == "ok"]
        physical = any(r.get("scale_atol", False) for r in res["runs"] if r["method"] == method)
        if pts:
            w, e = zip(*sorted(pts))
            ax.loglog(w, np.maximum(e, 1e-16), "o-", label=method + (" (atol physical)" if physical else ""))
    ax.axhline(res["bound"], color="grey", ls="--", lw=1, label="bound")
    ax.axhline(MARGIN * res["bound"], color="grey", ls=":", lw=1, label="bound for the default")
    ax.set_xlabel("CPU time (s)")
    ax.set_ylabel(res["headline"])
    ax.set_title(f"{res['scene']}{' on the C kernel' if _kernel(res) == 'c' else ''}: error against CPU time")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir() / _plot_name(res), dpi=110)
    plt.close(fig)


def _kernel(res: dict) -> str:
    return res.get("kernel", "python")  # a report from before the C-kernel sections ran on numpy only


def _plot_name(res: dict) -> str:
    return f"work_precision_{res['scene']}{'_c' if _kernel(res) == 'c' else ''}.png"


def main(quick: bool = False, scenes: list[str] | None = None, kernels: tuple[str, ...] = ("python", "c")) -> None:
    """Measure the named scenes (all by default) on the named kernels (the C kernel only where the scene lists
    methods for it). The report keeps the last measurement of the sections not measured, so one scene or
    kernel can be re-measured without the hour the others take; a quick run keeps nothing."""
    unknown = [name for name in scenes or [] if name not in SCENES]
    if unknown:
        raise SystemExit(f"error: unknown scene {unknown[0]!r}; the scenes are {', '.join(SCENES)}")
    measured = {}
    for name in scenes or list(SCENES):
        for kernel in kernels:
            if kernel == "c" and not SCENES[name].c_methods:
                continue
            print(f" scene {name} ({kernel})", flush=True)
            measured[name, kernel] = measure(SCENES[name], quick=quick, kernel=kernel)
            # read the last report again now: another process may have re-measured other scenes meanwhile
            kept = {} if quick else {(r["scene"], _kernel(r)): r for r in _previous_results()}
            kept.update(measured)
            write_report([kept[n, k] for n in SCENES for k in ("python", "c") if (n, k) in kept])
    print(f"wrote {shown(out_dir() / 'work_precision.md')}")


def _previous_results() -> list[dict]:
    """The last report's results: this run's folder's, else the tracked one's."""
    for path in (out_dir() / "work_precision.json", DOCS / "work_precision.json"):
        if path.exists():
            return json.loads(path.read_text())
    return []
