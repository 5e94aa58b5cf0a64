"""Turn an EquationSystem into a standalone Python module (and its numeric sidecar ``.npz``).

One generator, one template: the generator prepares printed code blocks grouped by element, the jinja2
template lays them out as a readable module. Output is deterministic: no dates, sorted where order is free,
and a sidecar zip with fixed timestamps.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import bondgraph_runtime
import jinja2
import numpy as np
import scipy.sparse as sps
import sympy as sp

from bondgraph.language.files import atomic_write, npy_members, zip_members
from bondgraph.language.limits import (JACOBIAN_STRUCTURE_MIN_STATES, KRON3_TEST_MAX_SIZE, LISTED_STATE_NAMES_MAX,
                                       NEWTON_RTOL)
from bondgraph.language.names import escape, literal
from bondgraph.language.scene import KERNEL_KEY
from bondgraph.passes import EquationSystem
from bondgraph.passes.modes import readable
from bondgraph.passes.jacobian import JacobianSpec, derivative_program, is_large, jacobian
from bondgraph.language.symbols import Broadcast, LaneMax, LaneMin, LaneSum, MatVec, Solve
from bondgraph.language.version import VERSION

from .events import event_code
from .fusion import Fusion, fuse_products, prune_dead
from .jacobians import jacobian_strategy
from .loops import loop_methods
from .optimize import ConstantHoister
from .ownership import SIDECAR_KEY, key_member, members_digest, sidecar_problem, sign_module
from .printer import CodePrinter
from .sidecar import SidecarArrays
from .structure import jacobian_structure, statement_patterns
from .tolerances import atol_scale_lines



@dataclass
class GeneratedModule:
    """What :func:`generate` produces: the module source and the sidecar arrays (empty if none)."""

    name: str
    source: str
    sidecar: dict[str, np.ndarray] = field(default_factory=dict)
    members: dict[str, bytes] | None = None  # the sidecar's arrays as .npy bytes, when generate made them already

    def write(self, path: str | Path) -> list[Path]:
        """Write ``path`` (and ``path`` with suffix .npz when there are arrays) atomically, the sidecar first:
        a module never appears before its sidecar. A sidecar of this compiler's left beside a module that
        no longer needs one is removed (a file it cannot prove its own is left alone)."""
        path = Path(path)
        npz = path.with_suffix(".npz")
        written = []
        if self.sidecar:
            atomic_write(npz, self.sidecar_bytes())
            written.append(npz)
        elif npz.is_file() and sidecar_problem(npz) is None:
            try:
                npz.unlink()
            except OSError:
                pass  # harmless: the module has no sidecar to confuse it with
        atomic_write(path, self.source.encode())
        return [path] + written

    def standalone(self) -> "GeneratedModule":
        """The same module with the runtime package inlined (numpy and scipy only)."""
        from .standalone import inline_runtime

        return GeneratedModule(self.name, inline_runtime(self.source), self.sidecar, self.members)

    def sidecar_bytes(self) -> bytes:
        """The sidecar .npz: the arrays and the ownership key holding their digest (the module's
        SIDECAR_DIGEST)."""
        members = dict(self.members) if self.members is not None else npy_members(self.sidecar)
        members[SIDECAR_KEY + ".npy"] = key_member(members_digest(members), f"bondgraph {VERSION}")
        return zip_members(members)


def source_hash(text: bytes, overrides: dict[str, Any]) -> str:
    digest = hashlib.sha256(text)
    for key in sorted(overrides):
        digest.update(f"\n{key}={overrides[key]!r}".encode())
    return digest.hexdigest()[:16]


class _Lines(str):
    """A macro's rendered lines (templates/model_bodies.j2): each of its values was checked by _single_line."""


def _single_line(value: Any) -> Any:
    """jinja2's finalize: every value put into the module is one printable line (user text went through
    bondgraph.language.names). A line break here would be an injection."""
    if isinstance(value, str) and not isinstance(value, _Lines) and not value.isprintable():
        raise RuntimeError(f"internal error: unescaped text would reach the generated module: {escape(value)[:200]}")
    return value


_ENV = jinja2.Environment(loader=jinja2.PackageLoader("codegen", "templates"), keep_trailing_newline=True,
                          trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined,
                          finalize=_single_line)
_ENV.filters["repr"] = literal  # plain data as a Python literal; nan and inf included
_ENV.filters["text"] = escape  # user text inside a docstring or comment
_ENV.filters["lines"] = _Lines  # a macro's output: lines made of checked values


#: The runtime a generated module is compiled for ("major.minor" of bondgraph_runtime.VERSION): the oldest
#: that serves it, so a module keeps its text when the runtime grows what it does not use.
RUNTIME_API = "1.2"
EVENTS_RUNTIME_API = "1.3"  # simulate locates events (event_guards, event_jump)
SWITCHED_RUNTIME_API = "1.4"  # SwitchedModel: one set of methods per mode of the switched junctions
RKC_RUNTIME_API = "1.5"  # METHODS["RKC"], for a SCENE that runs it
AUTORKC_RUNTIME_API = "1.7"  # METHODS["AutoRKC"], for a SCENE that runs it


#: What the per-mode method bodies (templates/model_bodies.j2) read: one set for a model, one per mode for a
#: switched model.
MODE_KEYS = ("preamble", "rhs_blocks", "n_states", "derivatives", "lane_terms", "assignments", "energy",
             "power_in", "dissipation", "outputs", "outputs_use_signals")


def _runtime_api(switched: bool, events: bool, scene: dict) -> str:
    """The oldest runtime that serves a module with these features."""
    needs = [RUNTIME_API] + [api for api, used in ((EVENTS_RUNTIME_API, events), (SWITCHED_RUNTIME_API, switched),
                                                    (RKC_RUNTIME_API, "RKC" in _scene_methods(scene)),
                                                    (AUTORKC_RUNTIME_API, "AutoRKC" in _scene_methods(scene))) if used]
    return max(needs, key=lambda version: tuple(int(part) for part in version.split(".")))


def _scene_methods(scene: dict) -> set:
    """The integrators a SCENE names: its own, and its C kernel's (bondgraph/language/scene.py)."""
    return {settings.get("method") for settings in (scene, scene.get(KERNEL_KEY) or {})}


def _block_slice(offset: int, size: int) -> str:
    return f"{offset}" if size == 1 else f"{offset}:{offset + size}"


class ModelCode:
    """The model's expressions prepared once for printing (parameter-only parts hoisted, zeros folded, common
    subexpressions shared), and their code lines grouped by element for rhs, signals, energy, power and
    outputs. The Jacobian's code is codegen/jacobians.py's, the sidecar's arrays codegen/sidecar.py's."""

    def __init__(self, system: EquationSystem, jac: JacobianSpec | None, hoist: ConstantHoister | None = None):
        self.s = system
        self.jac = jac
        self.print = CodePrinter(set(system.lanes) | {p.symbol for p in system.parameters.values() if p.lanes > 1},
                                 {m.symbol.name: m.value.shape for m in system.matrices.values()})
        # a switched model's modes share one hoister: their constants are computed once, in __init__
        self.hoist = hoist or ConstantHoister({p.symbol for p in system.parameters.values()})
        self.assignments = [(a, self._broadcast(a.target, a.expr, self.hoist(a.expr))) for a in system.assignments]
        self.derivative_exprs = [(sym, self.hoist(expr), el) for sym, expr, el in system.derivatives]
        self._fold_zeros()
        self._mark_hoisted_lanes()
        self.temporaries = self._common_subexpressions()

    def _common_subexpressions(self) -> dict[int, list[tuple[sp.Symbol, sp.Expr]]]:
        """CSE over every assignment and state derivative of rhs (the outputs of one evaluation): each
        temporary ``_w<k>`` is computed once, just before the first line that needs it."""
        exprs = [e for _, e in self.assignments] + [e for _, e, _ in self.derivative_exprs]
        if not exprs:
            return {}
        replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_w"), order="none")
        if not replacements:
            return {}
        n = len(self.assignments)
        self.assignments = [(a, e) for (a, _), e in zip(self.assignments, reduced[:n])]
        self.derivative_exprs = [(s, e, el) for (s, _, el), e in zip(self.derivative_exprs, reduced[n:])]
        first_use: dict[sp.Symbol, int] = {}
        for index, e in enumerate(reduced):
            for sym in e.free_symbols:
                first_use.setdefault(sym, index)
        for sym, e in reversed(replacements):  # a temporary is needed by the first user of its users
            for dep in e.free_symbols:
                if sym in first_use:
                    first_use[dep] = min(first_use.get(dep, first_use[sym]), first_use[sym])
        placed: dict[int, list[tuple[sp.Symbol, sp.Expr]]] = {}
        for sym, e in replacements:
            if self.print.is_lane(e) or any(s in self.print.lanes for s in e.free_symbols):
                self._mark_lane(sym)
            placed.setdefault(first_use.get(sym, n), []).append((sym, e))
        return placed

    def _fold_zeros(self) -> None:
        """Put every assigned variable that is identically zero (a held axis's flow, a zero component of a
        source) into the expressions that read it, so that sympy drops the terms it zeroes. Its own line stays
        (outputs and power may read it), an array of zeros if it is a lane variable. Only zeros: a sum over
        lanes of a folded nonzero constant would lose its lane count."""
        zeros: dict[sp.Symbol, sp.Expr] = {}
        folded = []
        for a, expr in self.assignments:
            lanes = self.s.lanes.get(a.target)
            if expr.free_symbols & zeros.keys():
                expr = expr.xreplace(zeros)
                zero = _is_zero(expr)  # before hoisting: a hoisted zero array is a named constant
                if lanes and not self.print.is_lane(expr):
                    expr = self.hoist.full(lanes, expr)
            else:
                zero = _is_zero(expr) or _is_zero(a.expr)  # a.expr: a lane zero that was hoisted already
            if zero:
                zeros[a.target] = sp.Integer(0)
            folded.append((a, expr))
        if zeros:
            self.assignments = folded
            self.derivative_exprs = [(sym, expr.xreplace(zeros), el) for sym, expr, el in self.derivative_exprs]

    def _broadcast(self, target: sp.Symbol, original: sp.Expr, expr: sp.Expr) -> sp.Expr:
        """A lane variable whose expression has no lane in it (a constant or time-only source component)
        still has to be an array of the lane's length."""
        lanes = self.s.lanes.get(target)
        if not lanes or self.print.is_lane(original):
            return expr
        return self.hoist.full(lanes, expr)

    def _mark_hoisted_lanes(self) -> None:
        for sym, expr in self.hoist.order:
            if self.print.is_lane(expr):
                self._mark_lane(sym)

    def _mark_lane(self, sym: sp.Symbol) -> None:
        """Tell every printer that the temporary ``sym`` holds an array over lanes."""
        for printer in (self.print, self.print.scalar, self.print.lane):
            printer.lanes.add(sym)

    def constant_lines(self) -> list[str]:
        return [f"{sym.name} = {self.print(expr)}" for sym, expr in self.hoist.order]

    def constant_names(self) -> list[str]:
        return [sym.name for sym, _ in self.hoist.order]

    # ---------------------------------------------------------------- bindings
    def state_unpack(self) -> list[str]:
        lines = []
        offsets = self.s.offsets
        for block in self.s.states:
            for sym in block.symbols:
                lines.append(f"{sym.name} = x[{_block_slice(offsets[sym], block.lanes)}]")
        return lines

    def assignment_blocks(self, assignments=None, fusion: Fusion | None = None) -> list[tuple[str, list[str]]]:
        """[(comment, [code lines])] grouped by consecutive element; ``fusion``: rhs's plan (fused products,
        lines left out)."""
        groups: list[tuple[str, list[str]]] = []
        current = None
        for index, (a, expr) in enumerate(self.assignments if assignments is None else assignments):
            key = (a.element, a.role == "loop")
            if key != current:
                note = {"loop": ", algebraic loop solved", "dependent": ", derivative causality eliminated"}
                groups.append((f"{escape(a.element)} ({a.kind}{note.get(a.role, '')})", []))
                current = key
            for sym, e in self.temporaries.get(index, []):
                if fusion is None or sym not in fusion.dead_temporaries:
                    groups[-1][1].append(f"{sym.name} = {self.print(e)}")
            if fusion is not None and index in fusion.absorbed:
                into, matrices = fusion.absorbed[index]
                groups[-1][1].append(f"# {a.target.name}: summed into {self.assignments[into][0].target.name} "
                                     f"(one product with {', '.join(matrices)})")
                continue
            if fusion is not None and index in fusion.dead:
                groups[-1][1].append(f"# {a.target.name}: no state derivative reads it (signals() computes it)")
                continue
            if fusion is not None:
                expr = fusion.replaced.get(index, expr)
            groups[-1][1].append(f"{a.target.name} = {self.print(expr)}")
        return groups

    def rhs_fusion(self, handed_out: list[str]) -> Fusion:
        """rhs's plan (codegen/fusion.py): fused products and, in block-level models, what no state derivative
        reads left out. ``handed_out``: names rhs returns besides dx."""
        readers: Counter = Counter()
        exprs = [e for _, e in self.assignments] + [e for _, e, _ in self.derivative_exprs]
        exprs += [e for placed in self.temporaries.values() for _, e in placed]
        for e in exprs:
            readers.update(e.free_symbols)
        kept = {a.target for a, _ in self.assignments if a.target.name in handed_out}
        readers.update(kept)
        plain = [(a.target, e) for a, e in self.assignments]
        fusion = fuse_products(plain, readers, self.print.is_lane)
        if not self.s.is_block_level:  # a scalar model's rhs is cheap: it keeps every element's line to read
            return fusion
        n = len(self.assignments)
        roots = set().union(*(e.free_symbols for _, e, _ in self.derivative_exprs),
                            *(e.free_symbols for k, placed in self.temporaries.items() if k >= n for _, e in placed))
        return prune_dead(fusion, plain, self.temporaries, roots, kept)

    def derivative_lines(self) -> list[str]:
        offsets = self.s.offsets
        lanes = {s: b.lanes for b in self.s.states for s in b.symbols}
        lines = []
        start = len(self.assignments)
        for k, (sym, expr, element) in enumerate(self.derivative_exprs):
            lines += [f"{w.name} = {self.print(e)}" for w, e in self.temporaries.get(start + k, [])]
            lines.append(f"_dx[{_block_slice(offsets[sym], lanes[sym])}] = {self.print(expr)}  "
                         f"# d{sym.name}/dt ({escape(element)})")
        return lines

    # ---------------------------------------------------------------- energy, power, outputs
    def energy_lines(self) -> list[tuple[str, str]]:
        return [(name, self.print(expr)) for name, expr in self.s.energy]

    def power_lines(self) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
        return ([(n, self.print(e)) for n, e in self.s.power_in],
                [(n, self.print(e)) for n, e in self.s.dissipation])

    def outputs_use_signals(self) -> bool:
        """Whether an output reads an assigned effort or flow (then outputs() runs the assignments)."""
        assigned = {a.target for a in self.s.assignments}
        return any(sp.sympify(e).free_symbols & assigned for e in self.s.outputs.values())

    def lane_outputs(self) -> list[str]:
        """Outputs with one value per lane (a field over nodes): they are sampled time-first."""
        return [name for name, expr in self.s.outputs.items()
                if any(_lane_valued(e, self.s.lanes) for e in
                       (expr if isinstance(expr, sp.MatrixBase) else [expr]))]

    def output_lines(self) -> list[tuple[str, str]]:
        out = []
        lane_outputs = set(self.lane_outputs())
        for name, expr in self.s.outputs.items():
            if isinstance(expr, sp.MatrixBase):
                items = ", ".join(self.print(e) for e in expr)
                code = (f"numpy.stack(numpy.broadcast_arrays({items}), axis=-1)" if name in lane_outputs
                        else f"numpy.array([{items}])")
            else:
                code = self.print(expr)
            out.append((name, code))
        return out


def generate(system: EquationSystem, *, source_name: str, source_bytes: bytes = b"",
             overrides: dict[str, Any] | None = None, structural: dict[str, Any] | None = None,
             scene: dict[str, Any] | None = None, exact_jacobian: bool = True) -> GeneratedModule:
    """Render the simulator module for ``system``. ``exact_jacobian=False`` (or ``"jacobian": False`` in a
    model's SCENE) leaves the Jacobian out: its ``jac`` then says so, and implicit methods are refused."""
    overrides = overrides or {}
    switched = system.switched
    if switched is not None:
        exact_jacobian = False  # each mode would need its own; implicit methods are refused for now
    program = exact_jacobian and system.is_block_level and is_large(system)
    ctx = ModelCode(system, derivative_program(system) if program else (jacobian(system) if exact_jacobian
                                                                        else None))
    mode_codes = [ModelCode(mode.system, None, ctx.hoist) if mode.system is not None else None
                  for mode in switched.modes] if switched else []
    sidecar = SidecarArrays(system)
    matrices = sidecar.matrices()
    matvecs = sidecar.matvec_methods()
    if program and system.n_states > JACOBIAN_STRUCTURE_MIN_STATES:
        patterns = statement_patterns(system, ctx.jac, ctx.print)
        rows, cols, varying = jacobian_structure(system, ctx.jac, ctx.print, patterns)
        sidecar.jacobian_structure(rows, cols, varying)
        lane_terms = sidecar.lane_terms(ctx.jac, patterns[0])
    else:
        lane_terms = []
    lane_params = sidecar.lane_parameters()
    x0_literal = sidecar.initial_state()
    tables = sidecar.tables()
    power_in, dissipation = ctx.power_lines()
    state_names = ([name for block in system.states for name in block.names()]
                   if system.n_states <= LISTED_STATE_NAMES_MAX else None)
    state_layout = [(b.element, b.letter, b.offset, b.size) for b in system.states]
    constraints = [(ctx.print(c.expr), c.relation, c.message) for c in system.constraints]
    # what rhs, jac, energy, power and outputs unpack first: parameters, their constants, [matrices,] states
    bound = [line for line in (_unpack([p.symbol.name for p in system.parameters.values()], "self._p"),
                               _unpack(ctx.constant_names(), "self._k")) if line]
    matrix_unpack = [_unpack(matrices, "self._m")] if matrices else []
    state_unpack = ctx.state_unpack()
    modes = [_mode_context(mode, code, bound) for mode, code in zip(switched.modes, mode_codes)] if switched else []
    template = _ENV.get_template("model.py.j2")
    context = dict(
        version=VERSION,
        name=system.name,
        source_name=source_name,
        source_hash=source_hash(source_bytes, overrides),
        overrides=sorted(overrides.items()),
        parameters=[(p.name, p.value) for p in system.parameters.values() if p.lanes == 1],
        lane_parameters=lane_params,
        param_names=[(p.symbol.name, p.name) for p in system.parameters.values()],
        param_tuple=_tuple([p.symbol.name for p in system.parameters.values()]),
        matrix_tuple=_tuple(matrices),
        preamble=bound + state_unpack,
        preamble_with_matrices=bound + matrix_unpack + state_unpack,
        constant_preamble=bound + matrix_unpack,
        matvecs=matvecs,
        constant_lines=ctx.constant_lines(),
        atol_scale=atol_scale_lines(system, ctx.print),
        constant_tuple=_tuple(ctx.constant_names()),
        structural=sorted((structural or {}).items()),
        matrices=matrices,
        solves=_solve_plans(system),
        state_names=state_names,
        state_layout=state_layout,
        n_states=system.n_states,
        x0=x0_literal,
        assignments=[line for _, lines in ctx.assignment_blocks() for line in lines],
        rhs_blocks=ctx.assignment_blocks(fusion=ctx.rhs_fusion(lane_terms)),
        derivatives=ctx.derivative_lines(),
        jac=jacobian_strategy(ctx).code(),
        energy=ctx.energy_lines(),
        power_in=power_in,
        dissipation=dissipation,
        outputs=ctx.output_lines(),
        outputs_use_signals=ctx.outputs_use_signals(),
        lane_outputs=ctx.lane_outputs(),
        static_outputs=system.static_outputs,
        constraints=constraints,
        scene=literal(_plain(scene or {})),
        eliminated=system.eliminated,
        loops=[elements for elements in system.loops
               if elements not in [loop.elements for loop in system.nonlinear_loops]],
        nonlinear_loops=loop_methods(system, ctx.print, ctx._mark_lane),
        newton_rtol=literal(NEWTON_RTOL),
        param_unpack=_unpack([p.symbol.name for p in system.parameters.values()], "self._p"),
        elements=sorted(system.element_kinds.items()),
        tables={name: list(keys) for name, keys in tables.items()},
        table_keys=tables,
        has_sidecar=bool(sidecar.arrays),
        lane_terms=lane_terms,
        runtime_version=_runtime_api(bool(switched), bool(system.events), scene or {}),
        events=event_code(system, ctx.print),
        runtime_imports=bondgraph_runtime.MODULE_IMPORTS + (("SwitchedModel",) if switched else ()),
        modes=modes,
        switches=[(s.junction, system.offsets[sym]) for s, sym in zip(switched.switches, switched.switch_states)]
        if switched else [],
        initial_mode=switched.initial if switched else None,
    )
    context["top"] = {key: context[key] for key in MODE_KEYS}
    members = npy_members(sidecar.arrays)  # every array is in by now; serialised once, for the digest and the file
    digest = members_digest(members) if sidecar.arrays else None
    source = sign_module(template.render(**context, sidecar_digest=digest))
    return GeneratedModule(system.name, source, sidecar.arrays, members)


def _mode_context(mode, code: ModelCode, bound: list[str]) -> dict[str, Any]:
    """What the per-mode methods of a switched module print (MODE_KEYS, its guards and its entry jump)."""
    if mode.system is None:
        return dict(name=mode.name, eliminated=[], conflict=f"mode '{mode.name}' cannot be entered: {mode.conflict}")
    power_in, dissipation = code.power_lines()
    offsets = mode.system.offsets
    return dict(
        name=mode.name,
        eliminated=sorted(mode.system.dependent_states),
        preamble=bound + code.state_unpack(),
        rhs_blocks=code.assignment_blocks(fusion=code.rhs_fusion([])),
        n_states=mode.system.n_states,
        derivatives=code.derivative_lines(),
        lane_terms=[],
        assignments=[line for _, lines in code.assignment_blocks() for line in lines],
        energy=code.energy_lines(),
        power_in=power_in,
        dissipation=dissipation,
        outputs=code.output_lines(),
        outputs_use_signals=code.outputs_use_signals(),
        guards=[(code.print(m), readable(rel)) for rel, m in mode.guards],
        enter=[(offsets[sym], code.print(expr), element) for sym, expr, element in mode.enter],
        conflict=None,
    )


def _is_zero(expr: sp.Expr) -> bool:
    """Zero, or zero spread over lanes."""
    from .optimize import Full

    if isinstance(expr, Broadcast):
        return expr.args[0] == 0
    if isinstance(expr, Full):
        return expr.args[1] == 0
    return expr == 0


def _lane_valued(expr, lanes) -> bool:
    """Whether ``expr`` is an array over lanes (a lane symbol or a matrix product not summed by LaneSum)."""
    expr = sp.sympify(expr)
    if isinstance(expr, (LaneSum, LaneMax, LaneMin)):
        return False
    if isinstance(expr, (MatVec, Solve, Broadcast)) or (isinstance(expr, sp.Symbol) and expr in lanes):
        return True
    return any(_lane_valued(a, lanes) for a in expr.args)


def _solve_plans(system: EquationSystem) -> list[dict[str, Any]]:
    """How each matrix that is solved with is factorised once: a mass matrix of a 3-D vector field is
    kron(S, I3) (node-major DOFs), so only the scalar S is factorised and the three directions are solved
    together; symmetric matrices get a symmetric fill-reducing ordering."""
    by_symbol = {m.symbol.name: m for m in system.matrices.values()}
    plans = []
    for name in sorted({str(a.args[0]) for a in _atoms_solve(system)}):
        matrix = by_symbol[name].value.tocsr()
        known = by_symbol[name].structure
        kron3 = known == "kron3" if known is not None else (matrix.shape[0] <= KRON3_TEST_MAX_SIZE and _is_kron3(matrix))
        plans.append({"name": name, "kron3": kron3,
                      "ordering": "MMD_AT_PLUS_A" if by_symbol[name].symmetric else "COLAMD"})
    return plans


def _is_kron3(matrix: sps.csr_matrix) -> bool:
    """True when matrix == kron(S, identity(3)) for some S."""
    n = matrix.shape[0]
    if n % 3 or matrix.shape[1] != n:
        return False
    coo = matrix.tocoo()
    if np.any(coo.row % 3 != coo.col % 3):
        return False
    blocks = [matrix[a::3][:, a::3] for a in range(3)]
    if not blocks[0].nnz:
        return False
    scale = abs(blocks[0]).max()
    return all(abs(blocks[0] - b).max() <= 1e-14 * scale for b in blocks[1:])


def _unpack(names: list[str], source: str) -> str:
    if not names:
        return ""
    return f"{', '.join(names)}{',' if len(names) == 1 else ''} = {source}"


def _tuple(names: list[str]) -> str:
    return ", ".join(names) + ("," if len(names) == 1 else "")


def _atoms_solve(system: EquationSystem):
    from bondgraph.language.symbols import Solve

    found = set()
    for a in system.assignments:
        found |= a.expr.atoms(Solve)
    for _, e, _ in system.derivatives:
        found |= e.atoms(Solve)
    for _, e in system.energy:
        found |= e.atoms(Solve)
    return found


def _plain(value: Any) -> Any:
    """SCENE as plain Python literals (so its repr is valid, deterministic code)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (np.floating, float)):
        return float(value)
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    return value
