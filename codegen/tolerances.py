"""The absolute-tolerance scale of each state: what turns a user's ``atol`` into one that means the same in
every state. A momentum p = m v is measured by its velocity, so its scale is the mass m that the I element's
law holds (the diagonal of a mass matrix); a displacement, charge or other state is its own unit (scale 1).

The scale is the inverse of df/dp of the I's flow law, printed as code that Model.__init__ runs once its
parameters and numeric matrices are bound. A law whose df/dp depends on the state (a nonlinear I) keeps 1.
"""

from __future__ import annotations

import sympy as sp

from bondgraph.language.names import escape
from bondgraph.language.symbols import Solve, t as TIME
from bondgraph.passes import EquationSystem

from .printer import CodePrinter


def _diagonal_symbol(matrix: sp.Symbol) -> sp.Symbol:
    return sp.Symbol(f"_diag_{matrix.name}")


def _component(system: EquationSystem, target: sp.Symbol) -> int:
    entry = system.components.get(target)
    return entry[1] if entry else 0


def state_scales(system: EquationSystem) -> list[tuple[int, int, str, sp.Expr | None]]:
    """(offset, size, element, scale expression or None when unscaled) for each momentum state of an I.

    A consistent mass M enters as ``Solve(M, p)``: its scale is diag(M), stood for by a ``_diag_<M>`` symbol."""
    states = set(system.state_symbols)
    flows: dict[tuple[str, int], sp.Expr] = {}
    for a in system.assignments:
        if a.kind == "I" and a.role == "flow":
            flows.setdefault((a.element, _component(system, a.target)), a.expr)
    scales = []
    offsets = system.offsets
    for block in system.states:
        if block.letter != "p":
            continue
        for k, sym in enumerate(block.symbols):
            flow = flows.get((block.element, k))
            scale = None
            if flow is not None:
                solves = {s: s.args[1] / _diagonal_symbol(s.args[0]) for s in flow.atoms(Solve)}
                slope = sp.diff(flow.xreplace(solves), sym)
                if slope != 0 and not (slope.free_symbols & (states | {TIME})) and not slope.atoms(Solve):
                    inverse = 1 / slope  # a product already is as simple as simplify makes it; a sum may not be
                    scale = sp.simplify(inverse) if inverse.has(sp.Add) else inverse
            scales.append((offsets[sym], block.lanes, block.element, scale))
    return scales


def atol_scale_lines(system: EquationSystem, printer: CodePrinter) -> list[str]:
    """Model.__init__'s lines that set ``self.atol_scale`` (the runtime starts it at ones)."""
    lines = []
    diagonals = set()
    entries = state_scales(system)
    for _, _, _, scale in entries:
        if scale is not None:
            diagonals |= {s for s in scale.free_symbols if s.name.startswith("_diag_")}
    lane_printer = CodePrinter(printer.lanes | diagonals, printer.shapes)
    for d in sorted(diagonals, key=lambda s: s.name):
        lines.append(f"{d.name} = {d.name[len('_diag_'):]}.diagonal()")
    runs: list[list] = []  # [offset, size, element, scale]: neighbours of one element and one scale merged
    for offset, size, element, scale in entries:
        last = runs[-1] if runs else None
        if last and last[2] == element and last[3] == scale and last[0] + last[1] == offset:
            last[1] += size
        else:
            runs.append([offset, size, element, scale])
    for offset, size, element, scale in runs:
        where = f"{offset}" if size == 1 else f"{offset}:{offset + size}"
        if scale is None:
            lines.append(f"# {escape(element)}: a nonlinear law, its momentum unscaled")
        else:
            lines.append(f"self.atol_scale[{where}] = abs({lane_printer(scale)})  # {escape(element)}")
    return lines
