"""The FMU's C kernel against the Python module and the hand-written numpy rhs (benchmarks/sphere_reference.py)
on the sphere scene, in one process: the rhs at states of Case 1 (called through fmpy's ctypes binding, so
its cost includes that call), and the Co-Simulation FMU's own run over the first 0.1 s (its integrator in C,
as the scene's C-kernel settings choose it) against the module's simulate with the same settings. Needs fmpy
and a C compiler. Writes fmu.md."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bondgraph.language.scene import scene_settings

from .common import ROOT, out_dir, shown, write_atomically
from .sphere_reference import HandWrittenScene
from .timing import interleaved_cpu


def _export(name: str, kind: str, folder: Path) -> Path:
    from bondgraph.cli import main

    target = folder / f"{name}_{kind}.fmu"
    if main(["export-fmu", str(ROOT / "models" / f"{name}.py"), "-o", str(target), "--fmi-type", kind]) != 0:
        raise SystemExit(f"export-fmu of {name} failed")
    return target


def _instance(fmu: Path, folder: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    description = read_model_description(str(fmu))
    instance = FMU2Model(guid=description.guid, unzipDirectory=extract(str(fmu), unzipdir=str(folder / "me")),
                         modelIdentifier=description.modelExchange.modelIdentifier, instanceName="bench")
    instance.instantiate()
    instance.setupExperiment(startTime=0.0)
    instance.enterInitializationMode()
    instance.exitInitializationMode()
    instance.enterContinuousTimeMode()
    return instance


def _compiled_rhs_section(module, folder: Path, horizon: float) -> list[str]:
    """The module's own simulate with its numpy rhs against the same with its compiled rhs (``run --kernel c``:
    the scene's C-kernel method, RK45 or RKC, then steps in C), side by side."""
    from bondgraph.language.loader import load_model
    from bondgraph.passes import derive
    from bondgraph_runtime import use_compiled_rhs
    from codegen.generator import source_hash
    from codegen.pykernel import kernel_library

    loaded = load_model(ROOT / "models" / "sphere_drop.py")
    library = kernel_library(derive(loaded.graph), source_name="models/sphere_drop.py",
                             source_hash=source_hash(loaded.source, loaded.overrides))
    scene = scene_settings(module.SCENE, c_kernel=True)
    method = scene["method"]
    t_eval = np.linspace(0.0, horizon, int(round(horizon * 2000)) + 1)
    runs = {}
    for label in (f"numpy rhs, {method} in Python", f"compiled rhs, {method} in C"):
        model = module.Model()
        if label.startswith("compiled"):
            use_compiled_rhs(model, library)
        start = time.thread_time()
        result = model.simulate(horizon, method=method, rtol=scene["rtol"], atol=scene["atol"],
                                max_step=scene.get("max_step", np.inf), t_eval=t_eval,
                                scale_atol=scene.get("scale_atol", True))
        runs[label] = (time.thread_time() - start, result)
    (base, ref), (fast, got) = runs.values()
    drift = np.abs(got.outputs["cm"][2] - ref.outputs["cm"][2]).max() * 1e3
    lines = ["", f"## `run --kernel c`: Case 1 over the first {horizon:g} s", "",
             f"The module's `simulate` with the scene's C-kernel settings ({method} at rtol {scene['rtol']:g}) and "
             "2000 samples a second (as the paper driver), once with its numpy rhs and once with the compiled rhs, "
             f"where {method} steps in C, step for step "
             "(the outputs are sampled by the module in Python with the numpy rhs, by the kernel in C with the "
             "compiled one).", "",
             "| run | CPU s | rhs calls | ratio | CM height: max difference |", "|---|---|---|---|---|"]
    lines.append(f"| numpy rhs, {method} in Python | {base:.2f} | {ref.stats['nfev']} | 1 | |")
    lines.append(f"| compiled rhs, {method} in C | {fast:.2f} | {got.stats['nfev']} | {base / fast:.1f}x faster | "
                 f"{drift:.2g} mm |")
    print("\n".join(lines[-2:]), flush=True)
    return lines


def main_job(t_end: float | None = None) -> dict:
    """The paper driver's Case 1 (``./run.sh``, ``python -m bondgraph.paper --case 1``) in this process, without
    the compile cache, split into its parts: CPU and wall seconds of the compile (module and compiled rhs), the
    simulation (the scene's method in C), the sampling of the outputs and the measures and figures; the rhs calls
    and the paper's two indentations."""
    import importlib

    from bondgraph import paper
    from bondgraph.cache import compiled_module, import_module
    from bondgraph_runtime import use_compiled_rhs
    from codegen.cbuild import find_compiler

    simulate_module = importlib.import_module("bondgraph_runtime.simulation")
    spent = {}

    def cpu():  # this process and the C compiler it ran
        return sum(os.times()[:4])

    def timed(key, fn, *args):
        c0, w0 = cpu(), time.perf_counter()
        try:
            return fn(*args)
        finally:
            c, w = spent.get(key, (0.0, 0.0))
            spent[key] = (c + cpu() - c0, w + time.perf_counter() - w0)

    plain = simulate_module.sampled_outputs
    simulate_module.sampled_outputs = lambda *a: timed("outputs", plain, *a)
    compiler = find_compiler()
    folder = Path(tempfile.mkdtemp())
    try:
        c0, w0 = cpu(), time.perf_counter()
        with compiled_module(ROOT / "models" / "sphere_drop.py", use_cache=False, compiler=compiler) as obtained:
            module = import_module(obtained)
            model = module.Model()
            kernel = use_compiled_rhs(model, obtained.kernel)
            spent["compile"] = (cpu() - c0, time.perf_counter() - w0)
            scene = scene_settings(module.SCENE, c_kernel=True)
            t_end = float(t_end or scene["t_end"])
            t_eval = np.linspace(0.0, t_end, int(round(t_end * 2000)) + 1)
            result = timed("simulate", model.simulate, t_end, scene["method"], scene["rtol"], scene["atol"], t_eval,
                           None, scene.get("max_step", np.inf))
            result.stats["compile_time"], result.stats["compiled_module_reused"] = 0.0, False
            numbers = timed("figures", lambda: (paper.measure(1, model, result),
                                                paper.figures(1, model, result, folder))[0])
            x = np.ascontiguousarray(result.y[:, np.searchsorted(result.t, 0.09)])
            per_call = interleaved_cpu([lambda: kernel(0.09, x)], rounds=10)[0]["cpu"]
    finally:
        simulate_module.sampled_outputs = plain
        shutil.rmtree(folder, ignore_errors=True)
    simulation = tuple(a - b for a, b in zip(spent["simulate"], spent["outputs"]))
    return {"method": scene["method"], "compile": spent["compile"], "simulation": simulation,
            "outputs": spent["outputs"],
            "figures": spent["figures"], "nfev": result.stats["nfev"], "rhs_call": per_call,
            "first_impact_mm": numbers.get("first_impact_indentation_mm"),
            "rest_mm": numbers.get("rest_indentation_mm")}


def _main_job_section(quick: bool) -> list[str]:
    got = main_job(0.3 if quick else None)
    total = [sum(v[k] for v in (got["compile"], got["simulation"], got["outputs"], got["figures"])) for k in (0, 1)]
    lines = ["", "## The main job: `./run.sh` (Case 1, 3 s, compiled rhs), without the compile cache", "",
             "`python -m bondgraph.paper --case 1 --no-cache`, its parts run in this process (benchmarks/fmu.py "
             f"main_job): the compile (module, sidecar and compiled rhs), the simulation ({got['method']} in C on "
             "the compiled rhs), the sampling of the outputs at 2000 samples a second (in C by the compiled rhs) and "
             "the paper's measures and figures. Python's start and imports (about 2 s) come on top.", "",
             "| part | CPU s | wall s |", "|---|---|---|"]
    for key, label in (("compile", "compile"), ("simulation", f"simulation ({got['nfev']} rhs calls)"),
                       ("outputs", "outputs sampled"), ("figures", "measures and figures")):
        lines.append(f"| {label} | {got[key][0]:.2f} | {got[key][1]:.2f} |")
    lines += [f"| total | {total[0]:.2f} | {total[1]:.2f} |", "",
              f"One rhs call of the compiled kernel at t = 0.09 s (through ctypes): {got['rhs_call'] * 1e6:.1f} us. "
              f"First impact {got['first_impact_mm']:.6g} mm, rest {got['rest_mm']:.6g} mm."
              if got["rest_mm"] is not None else
              f"One rhs call of the compiled kernel at t = 0.09 s (through ctypes): {got['rhs_call'] * 1e6:.1f} us."]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines += ["", f"The machine's load average at the end of the run: {load:.1f} on {os.cpu_count()} cores (a shared "
              "machine: wall time, and to a lesser degree CPU time, grows with the load)."]
    print("\n".join(lines[-10:]), flush=True)
    return lines


def main(quick: bool = False) -> None:
    try:
        import fmpy
    except ImportError:
        print("skipped: fmpy is not installed (pip install -e '.[test]')")
        return
    if not any(shutil.which(c) for c in ("cc", "gcc", "clang")):
        print("skipped: no C compiler")
        return
    from codegen import compile_file

    folder = Path(tempfile.mkdtemp())
    module = compile_file(ROOT / "models" / "sphere_drop.py", folder)
    model = module.Model()
    reference = HandWrittenScene(module.STATE_LAYOUT)
    start = time.perf_counter()  # the whole command in a process of its own, as a user runs it
    subprocess.run([sys.executable, "-m", "bondgraph.cli", "export-fmu", str(ROOT / "models" / "sphere_drop.py"),
                    "-o", str(folder / "fresh.fmu")], check=True, capture_output=True)
    export_wall = time.perf_counter() - start
    me = _export("sphere_drop", "model-exchange", folder)
    instance = _instance(me, folder)
    n = len(model.x0)
    c_x, c_dx = (ctypes.c_double * n)(), (ctypes.c_double * n)()

    def kernel(t, x):
        ctypes.memmove(c_x, x.ctypes.data, 8 * n)
        instance.setTime(t)
        instance.setContinuousStates(c_x, n)
        instance.getDerivatives(c_dx, n)
        return np.frombuffer(c_dx, dtype=float)

    instants = (0.05, 0.09) if quick else (0.05, 0.09, 1.5)
    scene = module.SCENE
    run = model.simulate(max(instants), rtol=scene["rtol"], atol=scene["atol"], max_step=scene["max_step"],
                         t_eval=list(instants))
    gaps = [i for i, name in enumerate(model.state_names) if name.startswith("contact.gap")]
    lines = ["# The FMU's C kernel on the sphere scene", "",
             "Regenerate with `./run.sh bench fmu --docs` (needs fmpy and a C compiler). CPU time of one thread, "
             "batches interleaved, best batch shown; the ratios are medians over rounds of neighbouring batches "
             "(benchmarks/timing.py). The C kernel is called through fmpy's ctypes binding "
             "(set time, set states, get derivatives), so its figure includes that call.", "",
             f"`bondgraph export-fmu models/sphere_drop.py` (derivation, C generation, compilation by the C "
             f"compiler), in a process of its own: {export_wall:.1f} s wall.", "",
             "| t (s) | nodes touching | C kernel (ms) | Python module (ms) | hand-written numpy (ms) "
             "| C / hand-written | C / module | max relative difference C - module |",
             "|---|---|---|---|---|---|---|---|"]
    for k, when in enumerate(run.t):
        x = np.ascontiguousarray(run.y[:, k])
        ours = model.rhs(0.0, x)
        difference = np.abs(kernel(0.0, x) - ours).max() / np.abs(ours).max()
        c, py, hand = interleaved_cpu([lambda: kernel(0.0, x), lambda: model.rhs(0.0, x),
                                       lambda: reference.rhs(0.0, x)], rounds=10 if quick else 30)
        lines.append(f"| {when:g} | {int((x[gaps] > 0).sum())} | {c['cpu'] * 1e3:.3f} | {py['cpu'] * 1e3:.3f} | "
                     f"{hand['cpu'] * 1e3:.3f} | {1 / hand['ratio']:.2f} | {1 / py['ratio']:.2f} | "
                     f"{difference:.1e} |")
        print(lines[-1], flush=True)
    instance.terminate()
    instance.freeInstance()

    horizon = 0.05 if quick else 0.1
    cs = _export("sphere_drop", "co-simulation", folder)
    start = time.thread_time()
    got = fmpy.simulate_fmu(str(cs), stop_time=horizon, output=["cm[2]"], output_interval=horizon / 100)
    fmu_cpu = time.thread_time() - start
    start = time.thread_time()
    cs_scene = scene_settings(scene, c_kernel=True)
    method = cs_scene["method"]
    ref = model.simulate(horizon, method=method, rtol=cs_scene["rtol"], atol=cs_scene["atol"],
                         max_step=cs_scene.get("max_step", np.inf), t_eval=got["time"],
                         scale_atol=cs_scene.get("scale_atol", True))
    module_cpu = time.thread_time() - start
    drift = np.abs(got["cm[2]"] - ref.outputs["cm"][2]).max() * 1e3
    lines += ["", f"## Co-Simulation over the first {horizon:g} s", "",
              f"The scene's C-kernel settings in both ({method}, rtol {cs_scene['rtol']:g}, atol "
              f"{cs_scene['atol']:g} times each state's scale, max step {cs_scene.get('max_step', np.inf):g} s): "
              f"the FMU's embedded integrator ({method} in C) under `fmpy.simulate_fmu`, and the module's "
              f"`simulate` ({method} on its numpy rhs, in Python). The FMU ends a step at every communication "
              "point (every 1 % of the horizon), so their steps differ a little.", "",
              "| run | CPU s | ratio | CM height: max difference FMU - module |", "|---|---|---|---|",
              f"| Python module, {method} | {module_cpu:.2f} | 1 | |",
              f"| Co-Simulation FMU | {fmu_cpu:.2f} | {module_cpu / fmu_cpu:.1f}x faster | {drift:.2g} mm |"]
    print("\n".join(lines[-2:]), flush=True)
    lines += _compiled_rhs_section(module, folder, 0.1 if quick else 0.3)
    lines += _main_job_section(quick)
    path = out_dir() / "fmu.md"
    write_atomically(path, "\n".join(lines) + "\n")
    print(f"wrote {shown(path)}")
