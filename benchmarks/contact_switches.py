"""Would the paper's contact pay as a switched component? Case 1 with its default settings, step by step:
how often a lane switches (contact onset and release, stick and slip), and how many of the integrator's
rejected steps fall on the steps where one does. Each located switch would cost a restart of the integrator;
what it could save is the rejections that the kinks inside steps cause."""

from __future__ import annotations

import time

import numpy as np
import scipy.integrate

from .common import ROOT, write_report


def _indicators(model, t, y):
    """Per lane: in contact (normal force > 0), and slipping (tangential force at the Coulomb limit)."""
    force = model.outputs(t, y, ["contact_forces"])["contact_forces"]
    normal = force[:, 2]
    tangential = np.hypot(force[:, 0], force[:, 1])
    touching = normal > 0
    slipping = touching & (tangential >= (1 - 1e-3) * model.parameters["mu"] * normal)
    return touching, slipping


def measure(horizon: float, kernel: bool = True) -> dict:
    import importlib.util

    from bondgraph.language.loader import load_model
    from bondgraph.passes import derive
    from bondgraph_runtime import use_compiled_rhs
    from codegen.generator import source_hash

    spec = importlib.util.spec_from_file_location("sphere_drop", ROOT / "generated" / "sphere_drop.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    model = module.Model()
    if kernel:
        from codegen.pykernel import kernel_library

        loaded = load_model(ROOT / "models" / "sphere_drop.py")
        use_compiled_rhs(model, kernel_library(derive(loaded.graph), source_name="models/sphere_drop.py",
                                               source_hash=source_hash(loaded.source, loaded.overrides)))
    scene = module.SCENE
    calls = [0]

    def fun(t, x):
        calls[0] += 1
        return model.rhs(t, x)

    atol = scene["atol"] * model.atol_scale
    solver = scipy.integrate.RK45(fun, 0.0, model.x0, horizon, rtol=scene["rtol"], atol=atol,
                                  max_step=scene["max_step"])
    touching, slipping = _indicators(model, 0.0, solver.y)
    steps, switched, attempts = 0, [], []
    start = time.process_time()
    while solver.status == "running":
        before = calls[0]
        solver.step()
        now_touching, now_slipping = _indicators(model, solver.t, solver.y)
        changes = int(np.sum(now_touching != touching) + np.sum((now_slipping != slipping) & now_touching & touching))
        touching, slipping = now_touching, now_slipping
        switched.append(changes)
        attempts.append(max(1, round((calls[0] - before) / 6)))  # RK45: six evaluations per attempt (FSAL)
        steps += 1
    cpu = time.process_time() - start
    switched, attempts = np.array(switched), np.array(attempts)
    rejected = attempts - 1
    near = np.convolve(switched > 0, np.ones(5), mode="same") > 0  # a switching step and two on either side
    return {"horizon": horizon, "steps": steps, "calls": calls[0], "cpu": cpu, "switches": int(switched.sum()),
            "switch_steps": int(np.sum(switched > 0)), "rejected": int(rejected.sum()),
            "rejected_near": int(rejected[near].sum()), "steps_near": int(near.sum())}


def main(quick: bool = False) -> None:
    r = measure(0.5 if quick else 3.0)
    lines = ["# The paper's contact as a switched component: would it pay?", "",
             "Case 1 (`models/sphere_drop.py`) with its default settings (RK45, the SCENE's rtol, atol and max_step; "
             "the compiled rhs), stepped with scipy's RK45 one step at a time. After each step the lanes are "
             "classified (touching: normal force > 0; slipping: tangential force at the Coulomb limit, to 0.1 %). "
             "A switch is a lane whose class changed over the step. Rejected attempts are counted from the rhs "
             "calls of each step (six per attempt). Run: `python -m benchmarks contact_switches`.", "",
             "| horizon | accepted steps | rhs calls | lane switches | steps with a switch | rejected attempts | "
             "rejected within 2 steps of a switch | CPU s |",
             "|---|---|---|---|---|---|---|---|",
             f"| {r['horizon']:g} s | {r['steps']} | {r['calls']} | {r['switches']} | {r['switch_steps']} | "
             f"{r['rejected']} | {r['rejected_near']} (over {r['steps_near']} steps) | {r['cpu']:.1f} |", "",
             "Locating each switch as an event would restart the integrator once per switch; it could save at most "
             "the rejections near the switches. The rest of the step count is set by max_step and the block's "
             "dynamics, which switching does not change.", "",
             f"Here {r['rejected_near'] / max(r['rejected'], 1):.1%} of the rejected attempts fall within two steps "
             f"of a switch, against {r['switches']} restarts that locating the switches would add: the contact "
             "stays a regularised array (its kinks inside steps), not a switched component."]
    print("\n".join(lines[-4:]), flush=True)
    write_report("contact_switches", "\n".join(lines) + "\n")
