"""An algebraic loop solved by tearing: tear variables that cut every cycle, the other loop variables expressed
through them, and the small system for the tear variables solved symbolically when it is linear, by Newton in
the generated module when it is not (nonlinear_loop.py)."""

from __future__ import annotations

import networkx as nx
import sympy as sp

from ..language.errors import CausalityError
from .laws import Definitions
from .nonlinear_loop import nonlinear_loop


def linear_system(eqs: list, unknowns: list) -> tuple[sp.Matrix, sp.Matrix] | None:
    """(A, b) with eqs = 0 as A x = b in the unknowns, or None when eqs are nonlinear in them."""
    try:
        return sp.linear_eq_to_matrix(eqs, unknowns)
    except (sp.PolynomialError, ValueError, NotImplementedError):
        return None


def solve_linear(eqs: list, unknowns: list, *, nonlinear: str, singular: str) -> sp.Matrix:
    """Solve eqs = 0 for unknowns symbolically; CausalityError with the given message if it is nonlinear
    in them or singular."""
    system = linear_system(eqs, unknowns)
    if system is None:
        raise CausalityError(nonlinear)
    A, b = system
    if A.det() == 0:
        raise CausalityError(singular)
    return A.LUsolve(b)


def solve_loop(deriver: Definitions, loop: list[sp.Symbol]) -> None:
    """Solve a linear algebraic loop by tearing: choose tear variables that cut every cycle, express the
    other loop variables through them, and solve the (small) linear system for the tear variables only."""
    elements = sorted({deriver.owner[v][0] for v in loop})
    if any(v in deriver.lanes for v in loop) and not _elementwise(deriver, loop):
        raise CausalityError("algebraic loop at block level through " + ", ".join(elements)
                             + " (coupled across lanes: not solved at block level yet)")
    index = {v: i for i, v in enumerate(loop)}
    sub = nx.DiGraph()
    sub.add_nodes_from(range(len(loop)))
    for v in loop:
        for s in deriver.defs[v].free_symbols:
            if s in index:
                sub.add_edge(index[s], index[v])
    tear: list[int] = []
    rest = sub.copy()
    while not nx.is_directed_acyclic_graph(rest):
        pick = max(rest.nodes, key=lambda n: (rest.in_degree(n) * rest.out_degree(n), -n))
        tear.append(pick)
        rest.remove_node(pick)
    tear_syms = [loop[i] for i in sorted(tear)]
    through: dict[sp.Symbol, sp.Expr] = {}
    for i in nx.lexicographical_topological_sort(rest):
        v = loop[i]
        through[v] = deriver.defs[v].xreplace(through)
    eqs = [v - deriver.defs[v].xreplace(through) for v in tear_syms]
    if linear_system(eqs, tear_syms) is None:
        if tear_syms[0] in deriver.lanes:
            eqs = _hoist_block_operations(deriver, eqs, elements[0], deriver.lanes[tear_syms[0]])
        solution = _newton(deriver, elements, tear_syms, eqs)
    else:
        solution = [sp.factor_terms(sp.cancel(sol)) for sol in solve_linear(
            eqs, tear_syms, nonlinear="nonlinear algebraic loop through elements " + ", ".join(elements),
            singular="singular algebraic loop through elements " + ", ".join(elements))]
    for v, sol in zip(tear_syms, solution):
        deriver.defs[v] = sol
        deriver.owner[v] = (deriver.owner[v][0], deriver.owner[v][1], "loop")


def _hoist_block_operations(deriver: Definitions, eqs: list, element: str, lanes: int) -> list:
    """The residual of a loop over lanes with each block operation in it (a matrix product, solve, lane sum or
    spread, which reads only the loop's inputs: _elementwise) replaced by a new variable defined before the
    loop, so that the loop's inputs are lane (or scalar) variables: its Newton solve is per lane, and the
    Jacobian goes from the loop's inputs to the states through the operation's own (block-level) derivative."""
    from ..language.symbols import Broadcast, LaneSum, MatVec, Solve

    calls = set().union(*(sp.sympify(e).atoms(MatVec, Solve, LaneSum, Broadcast) for e in eqs))
    outermost = sorted((c for c in calls if not any(o != c and o.has(c) for o in calls)), key=sp.default_sort_key)
    replace = {}
    for call in outermost:
        var = sp.Symbol(deriver.fresh(f"w_{element}_input"), real=True)
        deriver.defs[var] = call
        deriver.owner[var] = (element, "loop input", "loop input")
        if not isinstance(call, LaneSum):
            deriver.lanes[var] = lanes
        replace[call] = var
    return [sp.sympify(e).xreplace(replace) for e in eqs] if replace else eqs


def _newton(deriver: Definitions, elements: list[str], tears: list[sp.Symbol], residual: list) -> list[sp.Expr]:
    """A nonlinear loop: its torn variables as the roots the generated module finds by Newton."""
    # parameters and numeric matrices are bound in the module: not inputs of the solve
    parameters = {p.symbol for p in deriver.g.parameters.values()} | {m.symbol for m in deriver.g.matrices.values()}
    loop = nonlinear_loop(len(deriver.nonlinear_loops), elements, tears, residual, parameters,
                          lanes=deriver.lanes.get(tears[0]))
    deriver.nonlinear_loops.append(loop)
    return [loop.solution(i) for i in range(len(tears))]


def _elementwise(deriver: Definitions, loop: list[sp.Symbol]) -> bool:
    """Whether a loop over lanes is one loop per lane: every variable a lane of one length, and no definition
    coupling lanes through the loop (a matrix product, a solve, a sum or a spread over lanes of an expression
    that reads a loop variable). One that reads only the loop's inputs (a contact's normal, made of the soft
    body's displacements picked by a selection matrix) is computed before the loop, the same for each solve."""
    from ..language.symbols import Broadcast, LaneSum, MatVec, Solve

    lanes = {deriver.lanes.get(v) for v in loop}
    members = set(loop)
    return (len(lanes) == 1 and None not in lanes
            and not any(call.free_symbols & members for v in loop
                        for call in deriver.defs[v].atoms(MatVec, Solve, LaneSum, Broadcast)))
