"""Model only what a scene needs: Case 1 as compiled (trimmed) against the same scene carrying what it does not
need (untrimmed): a zero push and zero-gain PD controllers, and contact candidates on every boundary node of
the block instead of the top face only. Both run the same physics, so they must give the same rhs on the
states they share; the report is what the extra elements cost, as ratios measured in one process, and what
outputs cost per sample. Writes trimming.md.
"""

from __future__ import annotations

import functools
import importlib.util
import inspect
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from .common import ROOT, markdown_table, write_report
from .timing import interleaved_cpu

MODEL = ROOT / "models" / "sphere_drop.py"
WINDOW = 10e-3  # s of the first impact simulated by each variant
FINE = dict(nx=70, ny=8, nz=6)  # a second mesh for the rhs ratio of the fully untrimmed scene
ZERO_GAINS = dict(push_force=0.0, pd_kp=0.0, pd_kd=0.0, pd_kp_rot=0.0, pd_kd_rot=0.0)


def extras(push: bool = False, controllers: bool = False, boundary: bool = False) -> dict:
    """Keywords of ``sphere_on_block`` that add the unneeded parts. The push and the gains are set to zero at
    run time (``ZERO_GAINS``): the elements are compiled in, but act with nothing."""
    from bondgraph.scenes import Controllers, Push

    out: dict = {}
    if push:  # a push needs a nonzero force to be built; it is zeroed through its push_force parameter
        out["push"] = Push(force=(1.0, 0.0, 0.0), start=0.0, duration=10.0)
    if controllers:  # engaged from the start, with gains that are parameters (zeroed at run time)
        out["controllers"] = Controllers(start=0.0, kp=1.0, kd=1.0, kp_rot=1.0, kd_rot=1.0)
    if boundary:
        out["contact_nodes"] = "boundary"
    return out


def case1_graph(extra: dict, **overrides):
    """Case 1's graph from models/sphere_drop.py itself, with ``extra`` keywords passed on to
    ``sphere_on_block``: every parameter of the scene stays the model file's."""
    spec = importlib.util.spec_from_file_location("_sphere_drop_variant", MODEL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.sphere_on_block = functools.partial(module.sphere_on_block, **extra)
    return module.build(**overrides), module.SCENE


def compile_graph(graph, out_dir: Path, tag: str):
    """Derive, generate, write and import; return (module, CPU seconds of derive + generate + write)."""
    from sympy.core.cache import clear_cache

    from bondgraph.cli import import_generated
    from bondgraph.passes import derive
    from codegen import generate

    clear_cache()
    started = time.thread_time()
    generated = generate(derive(graph), source_name=f"models/sphere_drop.py ({tag})")
    target = out_dir / f"sphere_drop_{tag}.py"
    generated.write(target)
    seconds = time.thread_time() - started
    return import_generated(target), seconds


def _lanes(small, large) -> np.ndarray:
    """For each contact lane of ``small``, the lane of ``large`` on the same node."""
    def keys(model):
        nodes = model.table("contact_nodes")
        return [tuple(np.round([nodes["x"][i], nodes["y"][i], nodes["z"][i]], 12)) for i in range(len(nodes["x"]))]

    where = {key: i for i, key in enumerate(keys(large))}
    return np.array([where[key] for key in keys(small)])


def embedding(small, large) -> np.ndarray:
    """Index into ``large``'s state vector of each state of ``small`` (a model with a subset of its parts)."""
    lanes = _lanes(small, large)
    n_small, n_large = len(lanes), len(large.table("contact_nodes")["x"])
    index = {name: i for i, name in enumerate(large.state_names)}
    out = []
    for name in small.state_names:
        base, _, rest = name.partition("[")
        if base.startswith("contact.") and rest:
            k = int(rest[:-1])
            component, lane = divmod(k, n_small)  # lane states are component-major: all x, then all y, ...
            name = f"{base}[{component * n_large + lanes[lane]}]"
        out.append(index[name])
    return np.array(out)


def lift(x_small: np.ndarray, small, large) -> np.ndarray:
    """``small``'s state as a state of ``large``: its extra contact lanes at their geometric gap (slack
    Maxwell springs, no stick stretch), its controller states at zero."""
    x = np.zeros(len(large.state_names))
    x[embedding(small, large)] = x_small
    names = large.state_names
    centre = x[[names.index(f"ball.position.x[{a}]") for a in range(3)]]
    dofs = large.table("block.dofs")
    q = x[[i for i, n in enumerate(names) if n.startswith("block.stiffness.q")]]
    nodes = large.table("contact_nodes")
    X = np.column_stack([nodes["x"], nodes["y"], nodes["z"]])
    # displacement of each lane's node, by its reference coordinates (a fixed node has no field state)
    moved: dict = {}
    for k in range(len(q)):
        key = tuple(np.round([dofs["x"][k], dofs["y"][k], dofs["z"][k]], 12))
        moved.setdefault(key, np.zeros(3))[dofs["direction"][k]] = q[k]
    shift = np.array([moved.get(tuple(np.round(point, 12)), np.zeros(3)) for point in X])
    gaps = large.parameters["radius"] - np.linalg.norm(X + shift - centre, axis=1)
    gap_index = np.array([i for i, n in enumerate(names) if n.startswith("contact.gap")])
    mine = np.zeros(len(names), bool)
    mine[embedding(small, large)] = True
    extra = ~mine[gap_index]
    x[gap_index[extra]] = gaps[extra]
    return x


def _rhs_uses(module, names: list[str]) -> list[str]:
    """Which of ``names`` appear in the generated rhs's source (output-only names must not)."""
    lines = [line for line in inspect.getsource(module.Model.rhs).splitlines()
             if not line.rstrip().endswith("= self._p")]  # the tuple unpack of every parameter computes nothing
    return [n for n in names if any(n in line for line in lines)]


def _compile_variants(variants, overrides: dict, out_dir: Path) -> tuple[list, dict]:
    """[(label, graph, module, Model(zero gains), compile CPU seconds)] and the scene's run defaults."""
    compiled = []
    for label, tag, extra in variants:
        graph, scene = case1_graph(extra, **overrides)
        module, seconds = compile_graph(graph, out_dir, f"{tag}_{'x'.join(map(str, overrides.values()))}")
        runtime = {k: v for k, v in ZERO_GAINS.items() if k in graph.parameters}
        compiled.append((label, graph, module, module.Model(**runtime), seconds))
        print(f"  compiled {label}: {len(compiled[-1][3].state_names)} states, {seconds:.1f} s", flush=True)
    return compiled, scene


def _states(model) -> dict[str, np.ndarray]:
    from .sphere_states import just_above_contact, pressed

    return {"pressed 1 mm": pressed(model, 1e-3), "falling, 0.1 mm above": just_above_contact(model)}


def _costs(compiled, jac: bool = True) -> list[list[str]]:
    """Per variant: rhs CPU ms and ratio to the first variant at each state of :func:`_states`, jac ms and
    ratio at the pressed one, and the largest rhs difference on the first variant's states."""
    base = compiled[0][3]
    states = _states(base)
    lifted = {name: [lift(x, base, c[3]) for c in compiled] for name, x in states.items()}
    worst = [0.0] * len(compiled)
    for name, x in states.items():
        for k, c in enumerate(compiled):
            mine, theirs = base.rhs(0.0, x), c[3].rhs(0.0, lifted[name][k])[embedding(base, c[3])]
            worst[k] = max(worst[k], float(np.abs(mine - theirs).max() / np.abs(mine).max()))
    out: list[list[str]] = [[] for _ in compiled]
    for name in states:
        cost = interleaved_cpu([functools.partial(c[3].rhs, 0.0, y) for c, y in zip(compiled, lifted[name])])
        for k, figure in enumerate(cost):
            out[k] += [f"{figure['cpu'] * 1e3:.3f}", f"{figure['ratio']:.2f}"]
    if jac:
        cost = interleaved_cpu([functools.partial(c[3].jac, 0.0, y)
                                for c, y in zip(compiled, lifted["pressed 1 mm"])], rounds=5)
        for k, figure in enumerate(cost):
            out[k] += [f"{figure['cpu'] * 1e3:.1f}", f"{figure['ratio']:.2f}"]
    for k in range(len(compiled)):
        out[k].append(f"{worst[k]:.1e}")
    return out


def run(quick: bool = False) -> str:
    from .sphere_states import just_above_contact

    overrides = dict(nx=8, ny=2, nz=2) if quick else {}
    variants = [("trimmed (Case 1)", "trimmed", {}),
                ("+ zero push, zero-gain PD", "controls", extras(push=True, controllers=True)),
                ("+ boundary candidates", "boundary", extras(boundary=True)),
                ("untrimmed (both)", "untrimmed", extras(push=True, controllers=True, boundary=True))]
    with tempfile.TemporaryDirectory(prefix="bondgraph-trim-") as tmp:
        compiled, scene = _compile_variants(variants, overrides, Path(tmp))
        base_graph, base_module, base = compiled[0][1], compiled[0][2], compiled[0][3]
        options = {k: scene[k] for k in ("rtol", "atol", "max_step")}
        states = _states(base)
        rows = []
        for k, (label, graph, module, model, seconds), figures in zip(range(4), compiled, _costs(compiled)):
            rows.append([label, str(len(graph.elements)), str(len(model.table("contact_nodes")["x"])),
                         str(len(model.state_names)), f"{seconds:.1f}", *figures])
            print("  " + " | ".join(rows[-1]), flush=True)
        fine_rows = []
        if not quick:  # where the lanes matter more than the per-call overhead
            fine, _ = _compile_variants([variants[0], variants[-1]], FINE, Path(tmp))
            for (label, graph, module, model, seconds), figures in zip(fine, _costs(fine, jac=False)):
                fine_rows.append([label, str(len(model.table("contact_nodes")["x"])), str(len(model.state_names)),
                                  *figures])
                print("  " + " | ".join(fine_rows[-1]), flush=True)

        # the first impact, simulated by each
        sims = []
        for label, graph, module, model, seconds in compiled:
            x0 = lift(just_above_contact(base), base, model)
            c0 = time.thread_time()
            result = model.simulate(WINDOW, x0=x0, **options)
            sims.append((label, result, time.thread_time() - c0))
        ref, ref_cpu = sims[0][1], sims[0][2]
        sim_rows = []
        for label, result, cpu in sims:
            # compared at the end of the window (steps differ a little: the error norm sees more states)
            difference = abs(result.outputs["cm"][2, -1] - ref.outputs["cm"][2, -1])
            sim_rows.append([label, str(result.y.shape[1] - 1), str(result.stats["nfev"]), f"{cpu:.2f}",
                             f"{cpu / ref_cpu:.2f}", f"{difference * 1e6:.3f}"])
            print("  " + " | ".join(sim_rows[-1]), flush=True)

        # outputs: what the rhs does not compute, and what they cost per sample
        output_only = [k for k in ("contact_area_weights",) if k in base.parameters]
        probes = output_only + ["LaneMin", "LaneSum", "outputs("]
        in_rhs = _rhs_uses(base_module, probes)
        x = states["pressed 1 mm"]
        t_rhs, t_out = interleaved_cpu([lambda: base.rhs(0.0, x), lambda: base.outputs(0.0, x)])
        c0 = time.thread_time()
        every = base.simulate(WINDOW, x0=just_above_contact(base), **options)
        every_cpu = time.thread_time() - c0
        c0 = time.thread_time()
        base.simulate(WINDOW, x0=just_above_contact(base), t_eval=np.linspace(0, WINDOW, 11), **options)
        few_cpu = time.thread_time() - c0
        names = {el.name for el in base_graph.elements}
        case2_parts = sorted(names & {"push", "pd.force", "pd.torque"})
        case2_params = sorted(p for p in base_graph.parameters if p.startswith(("push_", "pd_")))
        case2_states = [n for n in base.state_names if n.startswith("pd.")]
    mesh = "x".join(str(v) for v in (overrides.get("nx", 35), overrides.get("ny", 4), overrides.get("nz", 3)))
    n_top, n_boundary = len(base.table("contact_nodes")["x"]), len(compiled[2][3].table("contact_nodes")["x"])
    sampling = every_cpu - few_cpu
    rhs_part = every.stats["nfev"] * t_rhs["cpu"]
    text = [
        "# Trimming: Case 1 as compiled against the same scene with what it does not need",
        "",
        "Regenerate with `./run.sh bench trimming --docs`. Timings were taken on a shared, loaded 2-core "
        "machine, so they are CPU times of the measuring thread (batches interleaved between the variants, "
        "`benchmarks/timing.py`), and every ratio is measured in one process.",
        "",
        f"Machine: {platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}. Mesh {mesh}.",
        "",
        "## What Case 1 compiles",
        "",
        f"- (a) No push and no PD controllers: Case 1's graph has {len(base_graph.elements)} elements, "
        f"{'none' if not case2_parts else ', '.join(case2_parts)} of them `push`, `pd.force` or `pd.torque`; "
        f"push or PD parameters: {', '.join(case2_params) or 'none'}; PD states: "
        f"{', '.join(case2_states) or 'none'}.",
        f"- (b) Contact candidates only on the top face: {n_top} contact lanes, the top face's nodes; a lane "
        f"on every boundary node would make {n_boundary}. Each lane has 5 states (gap, Maxwell stretch, 3 "
        "stick stretches) and is evaluated at every rhs call, touching or not.",
        f"- (c) Outputs are not computed by the rhs: apart from the line that unpacks every parameter, its "
        f"source mentions {'none' if not in_rhs else ', '.join(in_rhs)} of "
        f"{', '.join(f'`{name}`' for name in probes)}. "
        f"`Model.outputs` (all of them at once) costs {t_out['cpu'] * 1e3:.3f} ms per sample at the pressed "
        f"state, {t_out['ratio']:.2f} x an rhs call ({t_rhs['cpu'] * 1e3:.3f} ms). `simulate` "
        f"samples them at every step when `t_eval` is not given: over the {WINDOW * 1e3:g} ms impact window "
        f"that is {every.t.size} samples and {every.stats['nfev']} rhs calls; the run costs "
        f"{every_cpu:.2f} s against {few_cpu:.2f} s with 11 `t_eval` points, so sampling every step costs "
        f"about {sampling:.2f} s ({sampling / every.t.size * 1e3:.2f} ms a sample), "
        f"{sampling / rhs_part:.0%} of the rhs calls' own cost. `simulate(..., outputs=[...])` samples only "
        "the outputs named (`[]`: none), which removes that cost for what is not wanted.",
        "",
        "## Cost of the untrimmed parts",
        "",
        "The variants are built from models/sphere_drop.py itself with extra keywords to `sphere_on_block` "
        "(`benchmarks/trimming.py`): a zero push (a push element whose force parameter is 0), PD controllers "
        "engaged from t = 0 with zero gains, and/or `contact_nodes=\"boundary\"` (a lane on every surface "
        "node, the fixed bottom included). rhs and jac: best CPU time per call, at the sphere pressed 1 mm "
        "into the block at rest, and falling 0.1 mm above it at Case 1's impact speed; ratio: variant / "
        "trimmed, the median over 30 rounds of batches taken back to back (5 for jac). "
        "Max rhs difference: on the trimmed model's states, relative to its largest rate, over both states "
        "(the extra parts change nothing).",
        "",
        markdown_table(["variant", "elements", "contact lanes", "states", "compile CPU [s]",
                        "rhs pressed [ms]", "ratio", "rhs falling [ms]", "ratio", "jac pressed [ms]", "ratio",
                        "max rhs difference"], rows),
        *([f"The fully untrimmed scene against the trimmed one on the {'x'.join(map(str, FINE.values()))} "
           "mesh, where the lanes weigh more against the rhs's fixed per-call overhead (rhs only):", "",
           markdown_table(["variant", "contact lanes", "states", "rhs pressed [ms]", "ratio",
                           "rhs falling [ms]", "ratio", "max rhs difference"], fine_rows)] if fine_rows else []),
        f"Over the first {WINDOW * 1e3:g} ms of the impact (from 0.1 mm above touching at Case 1's impact "
        f"speed; RK45 with the scene's tolerances, rtol {options['rtol']}, atol {options['atol']}, max_step "
        f"{options['max_step']}; CPU time of `simulate`, outputs sampled at every step). CM difference: "
        "against the trimmed run at the end of the window (the error norm sees the extra states, so the "
        "steps differ a little). One run each: noisier than the per-call ratios.",
        "",
        markdown_table(["variant", "steps", "rhs calls", "simulate CPU [s]", "ratio", "CM z difference [um]"],
                       sim_rows),
    ]
    return "\n".join(text)


def main(quick: bool = False) -> None:
    text = run(quick)
    if quick:
        print(text)
        return
    write_report("trimming", text)
