"""Reproduce the paper's scenes: compile and run Case 1 (drop) and Case 2 (roll), write Figs. 4-7, the
contact-force map and the measured figures.

    python -m bondgraph.paper [--case 1|2|both] [--docs | --out DIR] [--t-end T] [--set NAME=VALUE ...]

Each run's measured numbers go to ``<out>/case<N>.json``; the figures are PNGs beside them. The folder is
out/figures/ (git-ignored) unless --docs asks for the tracked docs/figures/.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .language.errors import BondGraphError
from .language.files import atomic_write
from .language.names import one_line
from .language.scene import scene_settings
from .outputs import check_folder, writing
from .paper_bounds import check

ROOT = Path(__file__).resolve().parent.parent
CASES = {1: "sphere_drop", 2: "sphere_roll"}
OUT = ROOT / "out" / "figures"  # git-ignored: a default run leaves the checkout clean
DOCS = ROOT / "docs" / "figures"  # the tracked figures, rewritten only with --docs


def run_case(case: int, t_end: float | None = None, n_eval_per_s: int = 2000, progress=None, use_cache=True,
             log=None, compiler: str | None = None, overrides: dict[str, str] | None = None):
    """Compile models/<scene>.py (or reuse its module from the compile cache, unless ``use_cache`` is False:
    bondgraph/cache.py) and simulate its SCENE; return (model, result). ``progress``: as simulate() takes it
    (True: a bar on stderr); ``log``: a stream for the one line saying whether the module was reused;
    ``compiler``: a C compiler, to compute rhs with the module's C kernel (the same steps to round-off);
    ``overrides``: the model's parameters as ``--set`` gives them (text), e.g. {"stick_law": "kelvin-voigt"}."""
    from bondgraph_runtime.ckernel import use_compiled_rhs

    from .cache import compiled_module, import_module

    model_file = ROOT / "models" / f"{CASES[case]}.py"
    with compiled_module(model_file, overrides, use_cache=use_cache, compiler=compiler) as obtained:
        if log is not None:
            print(f"case {case} ({CASES[case]}): {obtained.note(model_file.name)}", file=log, flush=True)
        module = import_module(obtained)
        model = module.Model()
        if compiler is not None:
            use_compiled_rhs(model, obtained.kernel)
        scene = scene_settings(module.SCENE, c_kernel=compiler is not None)
        t_end = float(t_end or scene["t_end"])
        t_eval = np.linspace(0.0, t_end, int(round(t_end * n_eval_per_s)) + 1)
        result = model.simulate(t_end, method=scene["method"], rtol=scene["rtol"], atol=scene["atol"],
                                max_step=scene.get("max_step", np.inf), t_eval=t_eval, progress=progress,
                                scale_atol=scene.get("scale_atol", True))
        result.stats["compile_time"] = obtained.compile_time or 0.0  # 0: the module was reused
        result.stats["compiled_module_reused"] = obtained.reused
    return model, result


def rest_line(result) -> float:
    """CM height of the sphere resting on the undeformed block (the red line of Fig. 4)."""
    return float(result.outputs["cm"][2, 0] + result.outputs["indentation"][0])


#: The sphere is at rest when its CM speed (each component) stays below REST_SPEED (m/s) over the last tenth of
#: the run, and over at least its last REST_WINDOW seconds, and it lies on the block at the end. The rest_*
#: numbers are measured only then: a run that ends while the sphere falls or bounces has no rest to report.
REST_SPEED = 1e-3
REST_WINDOW = 0.1
#: When Case 2's PD controllers engage (models/sphere_roll.py pd_start): the roll's numbers are measured there.
ROLL_ENGAGE = 1.5


def rest_window(t) -> np.ndarray:
    """The samples the rest criterion looks at: the last tenth of the run, at least its last REST_WINDOW s."""
    return t >= t[-1] - max(0.1 * (t[-1] - t[0]), REST_WINDOW)


def not_at_rest(result, mass: float) -> str | None:
    """Why the run does not show the sphere at rest (None: it does), by the criterion of REST_SPEED."""
    t, o = result.t, result.outputs
    window = rest_window(t)
    speed = float(np.abs(o["p"][:, window] / mass).max())
    length = float(t[-1] - t[window][0])
    if window.all():
        return (f"the run ({t[-1] - t[0]:g} s) is shorter than the {REST_WINDOW:g} s the sphere must stay "
                f"still to count as at rest")
    if speed >= REST_SPEED:
        return (f"the sphere is still moving at the end: its CM speed reaches {speed * 1e3:.3g} mm/s in the "
                f"last {length:.3g} s (at rest: below {REST_SPEED * 1e3:g} mm/s there)")
    if not o["contact_count"][-1] > 0:
        return "the sphere is not on the block at the end"
    return None


def measure(case: int, model, result) -> dict:
    """The numbers the paper reports, measured on a run of ``model`` (whose parameters give m, R, g). Numbers
    the run cannot show are left out, and ``left_out`` says why: the rest_* numbers unless the sphere has come
    to rest (:func:`not_at_rest`), the first impact's before the sphere touches, the roll's before the
    controllers engage."""
    o, t = result.outputs, result.t
    mass, radius, g_acc = (model.parameters[k] for k in ("mass", "radius", "g_acc"))
    z = o["cm"][2]
    first = _first_impact_window(t, z, rest_line(result))
    forces = o["contact_forces"]
    left_out = {}
    out = {
        "wall_time_s": result.stats["wall_time"], "compile_time_s": result.stats["compile_time"],
        "compiled_module_reused": bool(result.stats.get("compiled_module_reused", False)),
        "rhs_evaluations": result.stats["nfev"], "t_end": float(t[-1]),
    }
    if (z < rest_line(result)).any():
        out["first_impact_indentation_mm"] = float(o["indentation"][first].max() * 1e3)
        out["first_impact_top_face_mm"] = float(o["max_deformation"][first].max() * 1e3)
    else:
        left_out["first_impact_*"] = f"the sphere has not reached the block by t = {t[-1]:g} s"
    why = not_at_rest(result, mass)
    out["at_rest"] = why is None
    if why is None:
        out.update({
            "rest_indentation_mm": float(o["indentation"][-1] * 1e3),
            "rest_top_face_mm": float(o["max_deformation"][-1] * 1e3),
            "rest_contact_force_over_mg": float(-forces[-1, :, 2].sum() / (mass * g_acc)),
            "rest_speed_mm_s": float(np.abs(o["p"][:, rest_window(t)] / mass).max() * 1e3),
            "rest_contact_nodes": int(o["contact_count"][-1]),
            "rest_contact_area_mm2": float(o["contact_area"][-1] * 1e6),
        })
    else:
        left_out["rest_*"] = why
    out.update({
        # sideways: x and y for the drop, y only for the roll (which moves along x)
        "lateral_drift_mm": float(np.abs(o["cm"][(0 if case == 1 else 1):2]
                                         - o["cm"][(0 if case == 1 else 1):2, :1]).max() * 1e3),
        "max_angular_momentum": float(np.abs(o["L"]).max()),
        "bounce_apexes_m": [float(v) for v in _apexes(z, rest_line(result))],
    })
    if case == 2:
        _roll_numbers(out, left_out, o, t, mass, radius, why is None)
    if left_out:
        out["left_out"] = left_out
    return out


def _roll_numbers(out, left_out, o, t, mass, radius, at_rest) -> None:
    """Case 2's distance rolled by the controllers' engagement, rolling ratio and time it comes to rest."""
    if t[-1] < ROLL_ENGAGE:
        left_out["rolled_distance_at_1.5s_m, rolling_ratio_omega_y_R_over_vx"] = (
            f"the run ends at {t[-1]:g} s, before the controllers engage at {ROLL_ENGAGE:g} s")
    else:
        engage = np.searchsorted(t, ROLL_ENGAGE)
        out["rolled_distance_at_1.5s_m"] = float(o["cm"][0, engage] - o["cm"][0, 0])
        vx, wy = o["p"][0] / mass, o["L"][1] / (0.4 * mass * radius ** 2)
        rolling = (t > 0.8) & (t < ROLL_ENGAGE) & (np.abs(vx) > 0.02)  # after the bounces, while it moves
        out["rolling_ratio_omega_y_R_over_vx"] = (float(np.median(wy[rolling] * radius / vx[rolling]))
                                                  if rolling.any() else float("nan"))
    if at_rest:  # the last time it rolled faster than REST_SPEED
        moving = np.abs(o["p"][:2] / mass).max(axis=0) > REST_SPEED
        out["at_rest_from_s"] = float(t[np.nonzero(moving)[0][-1]]) if moving.any() else 0.0
    else:
        left_out["at_rest_from_s"] = "the sphere has not come to rest (see rest_*)"


def _first_impact_window(t, z, line):
    """Samples from the start to the first rebound apex (or the end)."""
    contact = np.nonzero(z < line)[0]
    if not contact.size:
        return slice(0, len(t))
    rising = np.nonzero((np.arange(len(t)) > contact[0]) & (z >= line))[0]
    return slice(0, rising[0] if rising.size else len(t))


def _apexes(z, line):
    """Heights of the local maxima of the CM above the rest line (the bounces)."""
    inner = (z[1:-1] > z[:-2]) & (z[1:-1] >= z[2:]) & (z[1:-1] > line + 1e-4)
    return z[1:-1][inner][:20]


def figures(case: int, model, result, out: Path) -> list[Path]:
    from . import plots

    out.mkdir(parents=True, exist_ok=True)
    written = [plots.cm_height(result, out / f"fig4_case{case}_cm_height.png", rest_line(result)),
               plots.contact_force_map(result, out / f"contact_forces_case{case}.png")]
    if case == 2:
        written += [plots.sphere_on_mesh(result, model.table("block.dofs"), out / "fig5_case2_sphere_on_mesh.png",
                                            (0.0, 1.312), radius=model.parameters["radius"]),
                    plots.cm_xyz(result, out / "fig6_case2_cm_xyz.png"),
                    plots.momenta(result, out / "fig7_case2_momenta.png")]
    return written


def summary_lines(numbers: dict, case: int | None = None) -> list[str]:
    """The measured numbers as printed: one per line, then each left-out group with the reason; with ``case``,
    each bounded number followed by its bound (bondgraph/paper_bounds.py) and whether it holds, and a count."""
    checks = {c["name"]: c for c in check(case, numbers)} if case is not None else {}
    lines = []
    for key, value in numbers.items():
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif isinstance(value, (int, float)):
            text = f"{value + 0.0:.6g}"  # + 0.0: never "-0"
        elif isinstance(value, list) and key in checks:
            text = "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
        else:
            continue
        if key in checks:
            text += f"  (bound {checks[key]['bound']}: {checks[key]['status']})"
        lines.append(f"  {key}: {text}")
    for key, why in numbers.get("left_out", {}).items():
        lines.append(f"  {key}: left out: {why}")
    if checks:
        within = sum(c["status"] == "within" for c in checks.values())
        lines.append(f"  within their bounds: {within} of {len(checks)}")
    return lines


def main(argv=None) -> int:
    summary = " ".join(__doc__.split("\n\n")[0].split())  # the docstring's first paragraph, one line
    parser = argparse.ArgumentParser(prog="python -m bondgraph.paper", description=summary)
    parser.add_argument("--case", choices=["1", "2", "both"], default="1",
                        help="1: the sphere dropped on the block (Fig. 4); 2: the sphere rolled across it "
                             "(Figs. 4-7); both (default: 1)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--out", default=str(OUT), help="folder for the figures and case<N>.json (default: out/figures)")
    where.add_argument("--docs", action="store_true", help="write into the tracked docs/figures/ instead")
    parser.add_argument("--t-end", type=float, default=None, help="override the scene's horizon (s)")
    parser.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="a progress bar on stderr (default: shown when stderr is a terminal)")
    parser.add_argument("--kernel", choices=["auto", "python", "c"], default="auto",
                        help="compute rhs with the module's C kernel (c), its numpy code (python), or the C kernel "
                             "when a C compiler is found (auto, the default): the same steps to round-off")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a model parameter for both cases, as bondgraph compile --set takes it (e.g. "
                             "stick_law=kelvin-voigt); --docs refuses it, so the tracked numbers are the defaults")
    parser.add_argument("--no-cache", action="store_true",
                        help="compile the scene afresh, without reading or writing the compile cache "
                             "($BONDGRAPH_CACHE_DIR, default ~/.cache/bondgraph)")
    args = parser.parse_args(argv)
    try:
        return _main(args)
    except BondGraphError as exc:  # an unwritable --out: one line, not a traceback after a long run
        print(f"error: {one_line(exc)}", file=sys.stderr)
        return 2


def _main(args) -> int:
    from codegen.cprinter import NoNewtonInC

    cases = [1, 2] if args.case == "both" else [int(args.case)]
    if args.docs and args.t_end is not None:
        raise BondGraphError("--docs keeps the scenes' own horizons: it does not go with --t-end")
    if args.docs and args.set:
        raise BondGraphError("--docs keeps the scenes' own parameters: it does not go with --set")
    overrides = {}
    for item in args.set:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise BondGraphError(f"--set takes NAME=VALUE, got {item!r}")
        overrides[name.strip()] = value.strip()
    out = check_folder(DOCS if args.docs else args.out, "--out")  # before minutes of simulation
    compiler = _compiler(args.kernel)
    for case in cases:
        print(f"case {case} ({CASES[case]}): compiling (unless cached) and simulating ...",
              file=sys.stderr, flush=True)
        progress = sys.stderr.isatty() if args.progress is None else args.progress
        try:
            model, result = run_case(case, args.t_end, progress=progress, use_cache=not args.no_cache,
                                     log=sys.stderr, compiler=compiler, overrides=overrides)
        except NoNewtonInC as exc:  # a Newton loop (stick_law=kelvin-voigt): --kernel auto takes the numpy rhs
            if args.kernel != "auto":
                raise
            print(f"case {case}: {one_line(exc)}; computing rhs with the numpy module", file=sys.stderr)
            model, result = run_case(case, args.t_end, progress=progress, use_cache=not args.no_cache,
                                     log=sys.stderr, compiler=None, overrides=overrides)
        numbers = measure(case, model, result)
        with writing("--out", out):
            for path in figures(case, model, result, out):
                print(f"wrote {path}")
            summary = out / f"case{case}.json"
            atomic_write(summary, (json.dumps(numbers, indent=2) + "\n").encode())
        print(f"wrote {summary}")
        for line in summary_lines(numbers, case):
            print(line)
    return 0


def _compiler(kernel: str) -> str | None:
    """The C compiler for the kernel: required for "c", used if found for "auto", none for "python"."""
    from codegen.cbuild import BuildError, find_compiler

    if kernel == "python":
        return None
    try:
        return find_compiler()
    except BuildError:
        if kernel == "c":
            raise
        return None


if __name__ == "__main__":
    raise SystemExit(main())
