"""The ``bondgraph`` command: compile, equations, run, check, sweep.

Bad input ends with exit status 2 and a single ``error: ...`` line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np
from bondgraph_runtime.settings import describe_atol

from .language.errors import BondGraphError, OutputError
from .language.files import atomic_write
from .language.names import one_line
from .language.scene import scene_settings

EXIT_BAD_INPUT = 2
EXIT_TIME_LIMIT = 3  # `run --time-limit` reached: partial results only


class UserError(BondGraphError):
    """Bad command-line input."""


class _ArgumentParser(argparse.ArgumentParser):
    """argparse with the CLI's error contract: a usage error is one line ``error: ...`` and exit 2 (argparse's
    own prints the usage block first). Subcommand parsers are of this class too (add_subparsers uses it)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {self.prog}: {one_line(message)}\n")


def _parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="bondgraph", description="Compile bond-graph model files into standalone "
                                "numpy/scipy simulators, inspect their equations and run them.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    c = sub.add_parser("compile", help="write generated/<name>.py (and .npz) from a model file",
                       description="Derive the state equations of MODEL.py and write the simulator module.")
    c.add_argument("model", metavar="MODEL.py", help="a model file (defines build(**params))")
    c.add_argument("-o", "--output", metavar="OUT.py", help="output module (default generated/<name>.py)")
    c.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters of build(): --set a=1 b=2, or --set repeated")
    c.add_argument("--force", action="store_true", help="overwrite OUT.py even if this compiler did not write it")
    c.add_argument("--standalone", action="store_true",
                   help="inline the runtime package: a one-file module that needs only numpy and scipy")

    e = sub.add_parser("equations", help="print the derived state equations and causality summary",
                       description="Print the causal assignments and state equations of MODEL.py. "
                       "--format latex gives a standalone LaTeX document (amsmath) that compiles as it is.")
    e.add_argument("model", metavar="MODEL.py", help="a model file (defines build(**params))")
    e.add_argument("--format", choices=["text", "latex", "json"], default="text",
                   help="text (default), latex (a standalone document) or json")
    e.add_argument("-o", "--output", metavar="FILE", help="write to FILE (atomically) instead of stdout")
    e.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters of build(): --set a=1 b=2, or --set repeated")

    w = sub.add_parser("draw", help="draw the bond graph as an SVG, PNG or PDF picture, or as Graphviz source",
                       description="Draw the bond graph of MODEL.py: elements labelled type:name, a half-arrow "
                       "on each bond in the direction of positive power, causal strokes at the end that "
                       "receives effort (from the causality assignment; left out, with a warning, on a causal "
                       "conflict), vector bonds thicker than scalar ones and annotated with their size (n, or "
                       "n×lanes), parallel bonds side by side. A node that stands for N scalar ports is "
                       "labelled ×N: an element over N lanes, a field of N ports (such as an FEM block's "
                       "stiffness; 'field' on a second line) and an array of components drawn as one node "
                       "('array of k elements' on a second line). The format follows the suffix of FILE "
                       "(.svg, .png, .pdf; .dot or .gv for Graphviz source) unless --format says.")
    w.add_argument("model", metavar="MODEL.py", help="a model file (defines build(**params))")
    w.add_argument("-o", "--output", metavar="FILE.svg|png|pdf|dot",
                   help="the file to write, atomically (required, except that --format dot without -o prints "
                        "the Graphviz source)")
    w.add_argument("--format", choices=["svg", "png", "pdf", "dot"],
                   help="svg, png, pdf, or dot: Graphviz source to edit the layout (written without Graphviz; "
                        "render it with dot -Tsvg, or neato -n2 -Tsvg to keep this layout); default: the "
                        "suffix of -o")
    w.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters of build(): --set a=1 b=2, or --set repeated")
    w.add_argument("--expand", action="store_true",
                   help="draw the elements of each array of components instead of one node per array")

    r = sub.add_parser("run", help="simulate a model file or a generated module",
                       description="Compile (if given a model file, unless the compile cache holds its module) "
                       "and simulate; defaults come from SCENE.")
    r.add_argument("model", metavar="MODEL.py|GENERATED.py",
                   help="a model file (compiled first, or its module reused from the compile cache) or a "
                        "generated module")
    _integration_arguments(r)
    r.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters (of build() for a model file, run-time ones for a module): --set a=1 "
                        "b=2, or --set repeated")
    r.add_argument("--out", metavar="results.npz", help="write t, y, state names, outputs and stats")
    r.add_argument("--plot", metavar="FILE.png", help="plot the scene's states against time")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a progress bar on stderr (default: shown when stderr is a terminal)")
    r.add_argument("--vtk", metavar="DIR", help="write the FEM mesh over time for ParaView (DIR/<name>.pvd)")
    r.add_argument("--xdmf", metavar="FILE.xdmf",
                   help="write the FEM mesh over time as one XDMF time series for ParaView: FILE.xdmf and "
                        "FILE.h5 (the mesh once, the fields per sample), and FILE_sphere.xdmf/.h5 for a sphere")
    r.add_argument("--vtk-every", type=int, default=1, metavar="N",
                   help="with --vtk or --xdmf: write every N-th sample only (and the last)")
    r.add_argument("--animate", metavar="FILE.gif|mp4", help="animate the sphere on the deformed block")
    r.add_argument("--kernel", choices=["python", "c"], default="python",
                   help="compute rhs with the module's numpy code (python, the default) or with its C kernel, "
                        "built by the system's C compiler from a model file and cached (c): the same numbers "
                        "to round-off; the defaults are then the scene's for the C kernel (SCENE['c_kernel']) "
                        "where it gives them")
    r.add_argument("--cc", metavar="COMPILER", help="the C compiler for --kernel c (default: $CC, else cc, gcc "
                                                    "or clang)")
    _cache_argument(r)

    k = sub.add_parser("check", help="validate the graph and print the causality report",
                       description="Validate MODEL.py and print the per-bond causality.")
    k.add_argument("model", metavar="MODEL.py", help="a model file (defines build(**params))")
    k.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters of build(): --set a=1 b=2, or --set repeated")
    x = sub.add_parser("export-fmu", help="write a Functional Mock-up Unit (FMI 2.0) of a model file",
                       description="Generate C code for MODEL.py, compile it with the system's C compiler "
                                   "and package it as an FMI 2.0 FMU that runs without Python.")
    x.add_argument("model", metavar="MODEL.py", help="a model file (defines build(**params))")
    x.add_argument("-o", "--output", metavar="NAME.fmu", help="the FMU to write (default <model>.fmu)")
    x.add_argument("--fmi-type", choices=["model-exchange", "co-simulation"], default="model-exchange",
                   help="Model Exchange (the importer integrates; the default) or Co-Simulation (the FMU "
                        "steps itself with an embedded Dormand-Prince 5(4) integrator)")
    x.add_argument("--set", action="extend", nargs="+", default=[], metavar="NAME=VALUE",
                   help="override parameters of build(): --set a=1 b=2, or --set repeated")
    x.add_argument("--force", action="store_true", help="overwrite NAME.fmu even if this exporter did not write it")
    x.add_argument("--cc", metavar="COMPILER", help="the C compiler (default: $CC, else cc, gcc or clang)")
    x.add_argument("--sources", metavar="DIR",
                   help="also write the FMU's C sources and modelDescription.xml into DIR, to read")
    _sweep_parser(sub)
    return p


def _sweep_parser(sub) -> None:
    w = sub.add_parser(
        "sweep", help="run a model over a parameter grid on Dask and collect one table",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run the generated simulator at every point of the Cartesian grid (on a local Dask cluster, "
                    "or on an existing scheduler),\ncollect chosen values into one table (one row per point) and "
                    "plot them against the grid.\nA model file is compiled once (once per value of a grid name "
                    "that is a build() argument changing the graph),\nor its modules reused from the compile "
                    "cache.",
        epilog="collect specs: NAME[INDEX][:REDUCER]\n"
               "  NAME     an output of the model, or a state name (e.g. spring.q, ball.position.x[2])\n"
               "  INDEX    a component of a vector or per-lane output, e.g. cm[2], contact_forces[12,2];\n"
               "           a vector output without an index gives one column per component\n"
               "  REDUCER  final (default), initial, min, max, mean (time average), argmin, argmax (time of\n"
               "           the extremum), at=T (value at time T)\n"
               "  default: the final values of the scalar outputs, or of the first four states\n\n"
               "table columns: the grid parameters, the collected values, status (ok/failed/not run), error,\n"
               "wall_time (seconds per point, on its worker) and nfev (rhs evaluations).\n\n"
               "exit status: 0 every point ran; 1 the table was written but some points failed (each is\n"
               "reported on stderr and in the table); 2 bad input (an unknown grid name, a bad value or\n"
               "collect spec, an unwritable output), with one line 'error: ...' on stderr; 130 Ctrl-C: the\n"
               "pending points are cancelled and the partial table is written (the points not run have\n"
               "status 'not run').\n\n"
               "example:\n"
               "  bondgraph sweep models/sphere_drop.py --grid height=0.06,0.08,0.1 --grid mu=0.2,0.8 \\\n"
               "      --t-end 0.25 --collect indentation:max --out docs/sweeps/drop.csv --plot drop.png")
    w.add_argument("model", metavar="MODEL.py|GENERATED.py")
    w.add_argument("--grid", action="append", default=[], metavar="NAME=v1,v2,...",
                   help="values of one parameter (repeat for more; the grid is their Cartesian product); "
                        "NAME=START:STOP:N gives N evenly spaced values")
    w.add_argument("--collect", action="append", default=[], metavar="SPEC",
                   help="a value to tabulate per point, NAME[INDEX][:REDUCER] (repeatable; see below)")
    _integration_arguments(w)
    w.add_argument("--samples", type=int, metavar="N",
                   help="output samples per run over [0, t_end] that the reducers see (default 1001)")
    w.add_argument("--scheduler", metavar="ADDRESS",
                   help="use a running dask.distributed scheduler (e.g. tcp://host:8786) instead of a local "
                        "cluster; the module's text and sidecar are shipped to its workers")
    w.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster (default: the CPU count); 0 runs the points "
                        "one by one in this process, without Dask")
    w.add_argument("--out", metavar="TABLE.csv|TABLE.parquet",
                   help="write the table atomically (Parquet needs pyarrow); without it the CSV goes to stdout")
    w.add_argument("--plot", metavar="FILE.png", help="plot each collected value against the grid")
    _cache_argument(w)


def _cache_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-cache", action="store_true",
                   help="compile a model file afresh, without reading or writing the compile cache "
                        "($BONDGRAPH_CACHE_DIR, default ~/.cache/bondgraph)")


METHODS = ["RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA", "RKC", "RosenbrockW", "AutoRKC"]


def _integration_arguments(p: argparse.ArgumentParser) -> None:
    """Horizon, method and tolerances, shared by run and sweep; each defaults to the model's SCENE."""
    p.add_argument("--t-end", type=float, help="horizon in seconds (default: the model's SCENE)")
    p.add_argument("--method", choices=METHODS, help="integrator (default: the model's SCENE); RKC, RosenbrockW "
                   "and AutoRKC are the project's own, for stiff contact scenes (RKC: explicit, stiffness along the real "
                   "axis; AutoRKC: RKC, switching to RosenbrockW where its steps cost less)")
    p.add_argument("--rtol", type=float, help="relative tolerance (default: the model's SCENE)")
    p.add_argument("--atol", type=float, help="absolute tolerance, in each state's physical unit: a momentum's "
                   "as a velocity (default: the model's SCENE)")
    p.add_argument("--unscaled-atol", action="store_true",
                   help="apply --atol to the states as they are (momenta as momenta), not in physical units")
    p.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="stop a run after this much wall time (run: exit 3, partial results in --out; "
                        "sweep: the point fails)")


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # Python warnings (numpy's RuntimeWarnings, a library's deprecation) are held back while the command runs:
    # a failed command prints its one error line only, a successful one prints them after its output, one
    # line each.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = {"compile": cmd_compile, "equations": cmd_equations, "run": cmd_run, "check": cmd_check,
                    "draw": cmd_draw, "sweep": cmd_sweep, "export-fmu": cmd_export_fmu}[args.command](args)
        except BondGraphError as exc:
            print(f"error: {one_line(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print("error: interrupted", file=sys.stderr)
            return 130
    if code == 0:
        for line in dict.fromkeys(f"warning: {w.category.__name__}: {w.message}" for w in caught):
            print(one_line(line.splitlines()[0]), file=sys.stderr)
    return code


def _check_integration_flags(args) -> None:
    """--t-end, --rtol and --atol (those given) in range, before anything is compiled; simulate() checks the
    same (bondgraph_runtime/settings.py) for values that come from the scene."""
    from bondgraph_runtime.settings import SettingsError, check_integration_settings

    try:
        check_integration_settings(t_end=args.t_end, rtol=args.rtol, atol=args.atol, flags=True)
    except SettingsError as exc:
        raise UserError(str(exc)) from None


def _load(args):
    from .language.loader import load_model, parse_assignments

    return load_model(args.model, parse_assignments(args.set))


def cmd_check(args) -> int:
    from .passes import assign_causality, derive

    model = _load(args)
    model.graph.validate()
    if model.graph.switches:  # a switched graph: each mode has its own causality, assigned and checked
        system = derive(model.graph)
        for mode in system.switched.modes:
            if mode.system is None:
                print(f"mode {mode.index} ({one_line(mode.name)}): causal conflict, a run that enters it stops "
                      f"there: {one_line(mode.conflict)}")
                continue
            dependent = mode.system.dependent_states
            print(f"mode {mode.index} ({one_line(mode.name)}): "
                  + ("derivative causality for " + ", ".join(map(one_line, sorted(dependent))) if dependent
                     else "every storage element in integral causality"))
        conflicting = sum(mode.system is None for mode in system.switched.modes)
        print("ok: the graph is valid and the equations of every mode can be derived" if not conflicting else
              f"ok: the graph is valid; {conflicting} of its {len(system.switched.modes)} modes have causal "
              f"conflicts (a run that enters one stops there), the others can be derived")
        return 0
    causality = assign_causality(model.graph)
    system = derive(model.graph, causality)  # loops and derivative causality are resolved (or reported) here
    print("\n".join(map(one_line, causality.report(model.graph).splitlines())))  # names are shown escaped
    if system.events:  # a state event jumps the state; it switches no bond, so one causality serves
        print("Events (one causality: they jump the state, switch no bond): "
              + ", ".join(f"{one_line(ev.name)} ({one_line(ev.element)})" for ev in system.events))
    print("ok: the graph is valid and its equations can be derived")
    return 0


def cmd_equations(args) -> int:
    from .passes import derive
    from .outputs import check_file, writing
    from .report import FORMATS

    if args.output:
        from .outputs import distinct

        check_file(args.output, "-o")
        distinct([("-o", args.output)], [("the model", args.model)])
        _not_generated([("-o", args.output)])
    model = _load(args)
    text = FORMATS[args.format](derive(model.graph))
    if args.output:
        with writing("-o", args.output):
            atomic_write(Path(args.output), text.encode())
        print(f"wrote {args.output}")
    else:
        sys.stdout.write(text)
    return 0


def _draw_format(args) -> str:
    """The format of ``draw``: --format, else the suffix of -o; a known suffix must agree with --format, and
    only Graphviz source may go to stdout or to a file of another suffix (foo.txt)."""
    from .draw import FORMATS

    if args.output is None:
        if args.format != "dot":
            raise UserError("draw needs -o FILE (only --format dot prints to stdout)")
        return "dot"
    suffix = Path(args.output).suffix
    by_suffix = FORMATS.get(suffix.lower())
    if args.format is None:
        if by_suffix is None:
            got = f"'{suffix}'" if suffix else "no suffix"
            raise UserError(f"-o '{args.output}': must end in {', '.join(FORMATS)} (got {got}), or give --format")
        return by_suffix
    if by_suffix not in (None, args.format) or (by_suffix is None and args.format != "dot"):
        raise UserError(f"-o '{args.output}': its suffix does not match --format {args.format}")
    return args.format


def cmd_draw(args) -> int:
    from .draw import diagram as make_diagram, draw, layout, to_dot
    from .outputs import check_file, distinct, writing

    fmt = _draw_format(args)
    target = None
    if args.output is not None:
        target = check_file(args.output, "-o")
        distinct([("-o", target)], [("the model", args.model)])
        _not_generated([("-o", target)])
    model = _load(args)
    if target is None:
        d = layout(make_diagram(model.graph, collapse=not args.expand))
        sys.stdout.write(to_dot(d))
    else:
        with writing("-o", target):
            d = draw(model.graph, target, collapse=not args.expand, fmt=fmt)
    if d.causality_error:
        print(f"warning: drawn without causal strokes: {one_line(d.causality_error)}", file=sys.stderr)
    if target is not None:
        print(f"wrote {target}")
    return 0


def cmd_compile(args) -> int:
    """Both outputs are checked before the model is even loaded: writable, and (unless --force) provably
    this compiler's own if they exist (codegen.ownership): the module by its digest line, the sidecar by its
    key. The sidecar path is checked whether or not this model needs one: that is known only after the
    derivation, which may take long."""
    from codegen import compile_loaded, module_problem, sidecar_problem

    from .outputs import check_file, writing

    target = check_file(Path(args.output) if args.output else Path("generated") / f"{Path(args.model).stem}.py",
                        "-o", (".py",))
    npz = check_file(target.with_suffix(".npz"), "-o (its sidecar)")

    def check_ownership():
        if args.force:
            return
        why = module_problem(target) if target.exists() else None
        if why:
            raise UserError(f"-o '{target}' exists and is not the compiler's to replace: {why}; use --force "
                            f"to overwrite it")
        why = sidecar_problem(npz) if npz.exists() else None
        if why:
            raise UserError(f"'{npz}' (the sidecar path of -o '{target}') exists and is not the compiler's to "
                            f"replace: {why}; use --force to overwrite it, or choose another -o")

    check_ownership()
    model = _load(args)
    module = compile_loaded(model)
    if args.standalone:
        module = module.standalone()
    check_ownership()  # again: a file edited while the model compiled is the user's now
    with writing("-o", target):
        written = module.write(target)
    for path in written:
        print(f"wrote {path}")
    return 0


def cmd_export_fmu(args) -> int:
    """Every output is checked before the model is loaded: NAME.fmu writable and (unless --force) this
    exporter's own if it exists, --sources a folder whose files are this exporter's, and a C compiler found."""
    from codegen.cbuild import find_compiler
    from codegen.fmu import FMUSources, fmu_problem, source_files_problem
    from .outputs import check_file, check_folder, units_of, writing

    target = check_file(Path(args.output) if args.output else Path(f"{Path(args.model).stem}.fmu"), "-o",
                        (".fmu",))
    sources = check_folder(args.sources, "--sources") if args.sources else None

    def check_ownership():
        why = fmu_problem(target) if target.exists() and not args.force else None
        if why:
            raise UserError(f"-o '{target}' exists and is not the exporter's to replace: {why}; use --force "
                            f"to overwrite it")
        why = source_files_problem(sources) if sources is not None and not args.force else None
        if why:
            raise UserError(f"--sources '{sources}': {why}; use --force to overwrite, or choose another folder")

    check_ownership()
    compiler = find_compiler(args.cc)
    model = _load(args)
    from .passes import derive

    system = derive(model.graph)
    units = units_of(SimpleNamespace(OUTPUT_NAMES=list(system.outputs), SCENE=model.scene,
                                     STRUCTURAL_PARAMETERS=model.structural))

    def unit_of(name):
        unit = units[name]
        return None if unit is None else (unit.si, unit.shown, unit.scale)

    fmu = FMUSources(system, source_name=f"{model.path.resolve().parent.name}/{model.path.name}",
                     source_bytes=model.source, overrides=model.overrides, scene=model.scene,
                     fmi_type=args.fmi_type, unit_of=unit_of)
    data = fmu.build(compiler)
    check_ownership()  # again: a file changed while the FMU was built is the user's now
    if sources is not None:
        with writing("--sources", sources):
            for path in fmu.write_sources(sources):
                print(f"wrote {path}")
    with writing("-o", target):
        atomic_write(target, data)
    print(f"wrote {target} ({args.fmi_type}, FMI 2.0, {system.n_states} states, "
          f"{len(fmu.kernel.scalar_params)} parameters, {len(fmu.output_names)} outputs)")
    return 0


def import_generated(path: Path):
    """Import a generated module from its file."""
    from bondgraph_runtime import ModuleLoadError, load_module

    try:
        return load_module(path)
    except ModuleLoadError as exc:
        raise UserError(str(exc)) from None


def _is_model_file(path: Path) -> bool:
    if path.is_dir():
        raise UserError(f"'{path}' is a directory; give a model file or a generated module")
    try:
        text = path.read_text(errors="replace")
    except OSError:
        raise UserError(f"'{path}' not found") from None
    return "def build(" in text


def _check_run_outputs(args, path: Path, is_model: bool) -> None:
    """Every output of ``run``, checked before the model is compiled or simulated."""
    from .outputs import PLOT_SUFFIXES, check_file, check_folder, distinct

    if args.vtk_every != 1 and not (args.vtk or args.xdmf):
        raise UserError("--vtk-every goes with --vtk or --xdmf")
    if args.vtk_every < 1:
        raise UserError(f"--vtk-every {args.vtk_every}: must be a positive integer")
    if args.out:
        check_file(args.out, "--out", (".npz",))
    if args.plot:
        check_file(args.plot, "--plot", PLOT_SUFFIXES)
    if args.vtk:
        check_folder(args.vtk, "--vtk")
    if args.xdmf:
        _check_xdmf_target(Path(args.xdmf), sphere=False)  # the sphere's pair once the module is known
    if args.animate:
        from .animate import AnimationError, check_target

        try:
            check_target(Path(args.animate))
        except AnimationError as exc:
            raise UserError(f"--animate: {exc}") from None
        check_file(args.animate, "--animate")
    inputs = [("the model", path)] + ([] if is_model else [("the module's sidecar", path.with_suffix(".npz"))])
    xdmf = [("--xdmf", path) for path in xdmf_paths(Path(args.xdmf))] if args.xdmf else []
    distinct([("--out", args.out), ("--plot", args.plot), ("--animate", args.animate)] + xdmf, inputs)
    _not_generated([("--out", args.out), ("--plot", args.plot), ("--animate", args.animate)] + xdmf)


def _check_xdmf_target(target: Path, sphere: bool) -> None:
    """--xdmf FILE.xdmf: h5py installed, FILE.xdmf and its companions writable, and any of them that exists
    written by bondgraph (a user's file is never replaced)."""
    import importlib.util

    from .outputs import check_file
    from .vtk import check_xdmf_targets

    check_file(target, "--xdmf", (".xdmf",))
    if importlib.util.find_spec("h5py") is None:
        raise UserError("--xdmf needs h5py for the HDF5 data (pip install h5py), or use --vtk DIR")
    for path in xdmf_paths(target, sphere)[1:]:
        check_file(path, f"--xdmf (writes '{path.name}' too)")
    try:
        check_xdmf_targets(target, sphere)
    except BondGraphError as exc:
        raise UserError(f"--xdmf: {exc}") from None


def _not_generated(outputs) -> None:
    """A results file never replaces a module or a sidecar the compiler wrote (another model's, say)."""
    from codegen import module_problem, sidecar_problem

    for flag, path in outputs:
        if path is None or not Path(path).is_file():
            continue
        path = Path(path)
        if module_problem(path) is None or (path.suffix == ".npz" and sidecar_problem(path) is None):
            raise UserError(f"{flag} '{path}' is a module or sidecar that bondgraph generated; choose another "
                            f"path")


def cmd_run(args) -> int:
    from .language.loader import parse_assignments
    from .outputs import describe_final, units_of, writing

    _check_integration_flags(args)
    if args.time_limit is not None and not args.time_limit > 0:
        raise UserError(f"--time-limit {args.time_limit:g}: must be positive seconds")
    path = Path(args.model)
    is_model = _is_model_file(path)
    _check_run_outputs(args, path, is_model)
    overrides = parse_assignments(args.set)  # a malformed --set is refused before any compile
    compiler = _kernel_compiler(args, is_model)
    with contextlib.ExitStack() as stack:
        if is_model:
            from .cache import compiled_module

            obtained = stack.enter_context(compiled_module(path, overrides, use_cache=not args.no_cache,
                                                           before_compile=lambda loaded: _check_loaded(args, loaded),
                                                           compiler=compiler))
            print(obtained.note(path.name), flush=True)
            module = _import_obtained(obtained)
            runtime = {}
        else:
            module = import_generated(path)
            runtime = overrides
        try:
            sim = module.Model(**runtime)
        except module.ParameterError as exc:
            raise UserError(str(exc)) from None
        if compiler is not None:
            from bondgraph_runtime.ckernel import use_compiled_rhs

            use_compiled_rhs(sim, obtained.kernel)
        scene = scene_settings(module.SCENE, c_kernel=compiler is not None)
        t_end = args.t_end if args.t_end is not None else scene.get("t_end", 1.0)
        method = args.method or scene.get("method", "RK45")
        rtol = args.rtol if args.rtol is not None else scene.get("rtol", 1e-6)
        atol = args.atol if args.atol is not None else scene.get("atol", 1e-9)
        options: dict[str, Any] = {}
        if args.time_limit is not None:
            options["time_limit"] = args.time_limit
        if "max_step" in scene:
            options["max_step"] = scene["max_step"]
        options["scale_atol"] = not args.unscaled_atol and scene.get("scale_atol", True)
        n_eval = int(scene.get("n_eval", 1001))
        units = units_of(module)  # a bad SCENE["units"] is refused before the run
        plotted = _plotted(args, scene, sim)
        exporters = _exporters(args, module, sim, fresh=is_model, samples=n_eval)
        progress = sys.stderr.isatty() if args.progress is None else args.progress
        try:
            result = sim.simulate(t_end, method=method, rtol=rtol, atol=atol,
                                  t_eval=np.linspace(0.0, t_end, n_eval), progress=progress, **options)
        except module.SimulationError as exc:
            raise UserError(f"simulation failed: {exc}") from None
    s = result.stats
    name = module.__name__.removeprefix('_bondgraph_generated_')
    if not s.get("complete", True):
        return _stopped(args, result)
    print(f"simulated {name} to t = {t_end:g} s with {method}{' (rhs: C kernel)' if compiler else ''} "
          f"(rtol={rtol:g}, atol={describe_atol(atol)}{'' if s['atol_scaled'] else ' unscaled'}): "
          f"{s['nfev']} rhs evaluations, {s['njev']} Jacobians, "
          f"{s['wall_time']:.3f} s wall")
    if "n_events" in s:  # a switched model: its located events and the energy their jumps took
        print(f"events: {s['n_events']} located, {s['event_dissipated']:.6g} J taken out by their jumps")
    print(accuracy_note(scene, method, rtol, atol, s["atol_scaled"], changed=sorted(overrides)))
    print(describe_final(result, module, units))
    if args.out:
        with writing("--out", args.out):
            write_results(Path(args.out), result)
        print(f"wrote {args.out}")
    for flag, target, export in exporters:
        with writing(flag, target):
            written = export(result)
        for path_written in written:
            print(f"wrote {path_written}")
    if args.plot:
        from .plots import run_states

        with writing("--plot", args.plot):
            run_states(Path(args.plot), result, plotted, units, title=scene.get("title", path.stem))
        print(f"wrote {args.plot}")
    return 0


def _kernel_compiler(args, is_model: bool) -> str | None:
    """The C compiler for ``--kernel c`` (None for the numpy rhs), found before any compile."""
    if args.kernel != "c":
        if args.cc:
            raise UserError("--cc goes with --kernel c")
        return None
    if not is_model:
        raise UserError(f"--kernel c needs a model file (the C kernel is compiled from it), not the generated "
                        f"module '{args.model}'")
    from codegen.cbuild import find_compiler

    return find_compiler(args.cc)


def _plotted(args, scene: dict, sim) -> list[str]:
    """The states ``--plot`` draws (SCENE["plot"], default the first six), checked before the run."""
    if not args.plot:
        return []
    names = list(scene.get("plot") or sim.state_names[:6])
    missing = [n for n in names if n not in sim.state_names]
    if missing:
        raise UserError(f"--plot: SCENE['plot'] names unknown state(s): {', '.join(map(one_line, missing))}")
    return names


def _import_obtained(obtained):
    """Import a module from the compile cache (or a fresh compile): the verified bytes."""
    from bondgraph_runtime import ModuleLoadError

    from .cache import import_module

    try:
        return import_module(obtained)
    except ModuleLoadError as exc:
        raise UserError(str(exc)) from None


def xdmf_paths(target: Path, sphere: bool = True) -> list[Path]:
    from .vtk import xdmf_paths

    return xdmf_paths(target, sphere)


def _field_flag(args) -> str:
    """The first flag given that needs an FEM field, for its messages."""
    return "--vtk" if args.vtk else "--xdmf" if args.xdmf else "--animate"


def _check_loaded(args, loaded) -> None:
    """What a run can check on the built graph, before the compile (which may take many seconds): that
    --vtk and --animate have an FEM field to show, and the integration settings the scene supplies."""
    from bondgraph_runtime.settings import SettingsError, check_integration_settings

    if args.vtk or args.xdmf or args.animate:
        from .meshdata import FieldError, field_body

        try:
            field_body(loaded.graph.tables, loaded.stem, recompile_hint=False)
        except FieldError as exc:
            raise UserError(f"{_field_flag(args)}: {exc}") from None
    scene = scene_settings(loaded.scene, c_kernel=args.kernel == "c")
    from .outputs import scene_units

    try:
        scene_units(scene)
    except BondGraphError as exc:
        raise UserError(f"'{loaded.path.name}': {exc}") from None
    given = {"t_end": args.t_end, "rtol": args.rtol, "atol": args.atol}
    from_scene = {k: scene[k] for k, v in given.items() if v is None and k in scene}
    try:
        check_integration_settings(**from_scene)
    except SettingsError as exc:
        raise UserError(f"SCENE of '{loaded.path.name}': {exc}") from None
    method = args.method or scene.get("method")
    if method is not None and method not in METHODS:
        raise UserError(f"SCENE of '{loaded.path.name}': unknown method {method!r} (known: {', '.join(METHODS)})")


def accuracy_note(scene: dict, method: str, rtol: float, atol, scaled: bool = True, changed=()) -> str:
    """Which error class a run was chosen for: the scene's defaults come from the work-precision table
    (docs/benchmarks/work_precision.md), and say so in SCENE["accuracy"]; other settings are the user's.
    ``changed``: the parameters --set gave (the measured class is the default parameters')."""
    claim = scene.get("accuracy")
    if not claim:
        return "error class: not measured for this scene (no SCENE['accuracy'])"
    if changed:
        return (f"error class: not measured with {', '.join(map(one_line, changed))} set; the scene's defaults were "
                f"measured for: {claim}")
    if (method, rtol, atol) == (scene.get("method"), scene.get("rtol"), scene.get("atol")) \
            and scaled == scene.get("scale_atol", True):
        return f"error class: {claim}"
    return (f"error class: not the scene's default method and tolerances; those were chosen for: {claim}")


def cmd_sweep(args) -> int:
    from . import sweep
    from .outputs import writing

    if args.workers is not None and args.workers < 0:
        raise UserError(f"--workers {args.workers}: must be 0 (in this process) or more")
    if args.workers and args.scheduler:
        raise UserError("--workers sizes the local cluster; it cannot be used with --scheduler")
    _check_sweep_outputs(args)
    _check_integration_flags(args)
    specs = [sweep.parse_collect(text) for text in args.collect]
    grid = sweep.parse_grid(args.grid)
    at_times = [s.at for s in specs if s.reducer == "at"]
    sweep.check_flags(args.t_end, args.samples, at_times, args.time_limit)  # before any compile
    plan = sweep.plan(Path(args.model), grid, progress=sys.stderr, use_cache=not args.no_cache)

    def options(module):
        return sweep.simulation_options(module, args.t_end, args.method, args.rtol, args.atol, args.samples,
                                        at_times, time_limit=args.time_limit, unscaled_atol=args.unscaled_atol)

    result = sweep.run_sweep(plan, specs, options, scheduler=args.scheduler, workers=args.workers)
    if result.interrupted:
        return _sweep_interrupted(args, result)
    where = f"on {result.workers} workers" if result.workers else "in this process"
    not_run = f", {result.not_run} not run" if result.not_run else ""
    print(f"swept {len(result.rows)} points of {Path(args.model).name} {where} in {result.wall_time:.1f} s: "
          f"{len(result.rows) - result.failed} ok, {result.failed - result.not_run} failed{not_run}")
    if args.out:
        with writing("--out", args.out):
            sweep.write_table(Path(args.out), result)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(sweep.table_csv(result))
    if args.plot:
        with writing("--plot", args.plot):
            sweep.plot_sweep(Path(args.plot), result, title=Path(args.model).stem, units=sweep.plot_units(plan))
        print(f"wrote {args.plot}")
    return sweep.EXIT_POINTS_FAILED if result.failed else 0


def _check_sweep_outputs(args) -> None:
    """--out and --plot, checked before the model is compiled or a point is run."""
    from . import sweep
    from .outputs import PLOT_SUFFIXES, check_file

    if args.out:
        sweep.check_output(Path(args.out))  # the suffix, and pyarrow for Parquet
        check_file(args.out, "--out")
    if args.plot:
        check_file(args.plot, "--plot", PLOT_SUFFIXES)
    _not_generated([("--out", args.out), ("--plot", args.plot)])


def _sweep_interrupted(args, result) -> int:
    """Ctrl-C stopped the sweep: write the partial table (the points not run marked so) and exit 130."""
    from . import sweep
    from .outputs import writing

    n_done = len(result.rows) - result.not_run
    counts = (f"after {n_done} of {len(result.rows)} points ({result.failed - result.not_run} of them failed; "
              f"{result.not_run} have status '{sweep.NOT_RUN}')")
    if args.out:
        with writing("--out", args.out):
            sweep.write_table(Path(args.out), result)
        where = f"partial table written to {args.out}"
    else:
        sys.stdout.write(sweep.table_csv(result))
        where = "partial table written to stdout"
    skipped = "; --plot skipped" if args.plot else ""
    print(f"error: interrupted {counts}; {where}{skipped}", file=sys.stderr)
    return 130


def _exporters(args, module, sim, fresh: bool = False, samples: int = 1001) -> list:
    """(flag, target, writer) for --vtk and --animate, each checked against the module now, before a long run
    rather than after it (their targets were checked by _check_run_outputs; ``fresh``: the module is this
    compiler's, from the model file; ``samples``: how many the run will have)."""
    exporters = []
    if args.vtk or args.xdmf or args.animate:
        from .meshdata import FieldError, field_of

        try:
            field = field_of(module, sim, recompile_hint=not fresh)
        except FieldError as exc:
            raise UserError(f"{_field_flag(args)}: {exc}") from None
        sphere = {"cm", "orientation"} <= set(sim.output_names)  # as FemField.sphere_pose
        if args.vtk:
            from .vtk import check_series_targets, series_paths, write_series

            directory = Path(args.vtk)
            stem = module.__name__.removeprefix("_bondgraph_generated_")
            every = args.vtk_every
            try:
                check_series_targets(directory, series_paths(stem, samples, every, sphere))
            except OutputError as exc:
                raise UserError(f"--vtk: {exc}") from None
            exporters.append(("--vtk", directory,
                              lambda result: write_series(directory, field, result, stem, every)))
        if args.xdmf:
            from .vtk import write_xdmf

            xdmf = Path(args.xdmf)
            _check_xdmf_target(xdmf, sphere=sphere)
            every = args.vtk_every
            exporters.append(("--xdmf", xdmf, lambda result: write_xdmf(xdmf, field, result, every)))
        if args.animate:
            from .animate import animate

            target = Path(args.animate)
            exporters.append(("--animate", target, lambda result: [animate(target, field, result)]))
    return exporters


def _stopped(args, result) -> int:
    """Ctrl-C or --time-limit during the integration: write what was computed (marked incomplete) and exit
    130 (interrupted) or 3 (time limit)."""
    at = result.stats["stopped_at"]
    if result.stats["stopped_by"] == "time_limit":
        why, code = f"time limit of {args.time_limit:g} s reached", EXIT_TIME_LIMIT
    else:
        why, code = "interrupted", 130
    if args.out:
        from .outputs import writing

        with writing("--out", args.out):
            write_results(Path(args.out), result)
        print(f"error: {why} at t = {at:.6g} s; partial results written to {args.out}", file=sys.stderr)
    else:
        print(f"error: {why} at t = {at:.6g} s; nothing written (no --out)", file=sys.stderr)
    return code


def write_results(path: Path, result) -> None:
    """Results as .npz, written atomically: t, y, state_names, out.<name>, stats (JSON), and a switched
    model's events.t, events.name, events.element, events.dissipated."""
    arrays = {"t": result.t, "y": result.y, "state_names": np.array(result.state_names),
              "stats": np.array(json.dumps(result.stats))}
    for key, value in (getattr(result, "events", None) or {}).items():
        arrays[f"events.{key}"] = np.asarray(value)
    for key, value in result.outputs.items():
        arrays[f"out.{key}"] = np.asarray(value)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write(path, buffer.getvalue())


if __name__ == "__main__":
    raise SystemExit(main())
