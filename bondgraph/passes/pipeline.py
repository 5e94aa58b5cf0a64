"""``derive``: the passes in order, from a BondGraph to its EquationSystem."""

from __future__ import annotations

import functools

import sympy as sp

from ..language.elements import Junction, _TwoPort
from ..language.graph import BondGraph
from .aliases import eliminate_aliases, substitute_fully
from .causality import CausalityResult, assign_causality
from .checks import check_atoms
from .derivative_causality import eliminate_dependent
from .events import derive_events
from .laws import Definitions
from .ordering import order_definitions
from .power import energy_and_power, model_outputs
from .system import EquationSystem
from .tearing import solve_loop


def derive(graph: BondGraph, causality: CausalityResult | None = None, probes: dict | None = None
           ) -> EquationSystem:
    """Validate, assign causality and derive the state equations of ``graph``. ``probes``: expressions of
    placeholders (efforts, flows, states) to be returned in states, parameters and time (a switch's guards).
    A graph with switched junctions is derived once per mode (modes.py)."""
    if graph.switches:
        from .modes import derive_switched

        return derive_switched(graph)
    if causality is None:
        graph.validate()
        causality = assign_causality(graph)
    d = Definitions(graph, causality)
    d.probes = dict(probes or {})
    d.physical_constraints()
    d.bond_symbols()
    d.storage_states()
    for el in graph.elements:
        if isinstance(el, Junction):
            d.junction(el)
        elif isinstance(el, _TwoPort):
            d.two_port(el)
        else:
            d.one_port(el)
    d.kinematic_derivatives()
    d.replace_placeholders()
    d.drop_unit_floats()

    order, loops = order_definitions(d)
    for loop in loops:
        solve_loop(d, loop)
    if loops:  # re-order with the solved definitions
        order, remaining = order_definitions(d)
        assert not remaining

    assignments, derivatives, alias = eliminate_aliases(d, order)
    full, full_derivatives = substitute_fully(d, alias, assignments, derivatives)
    eliminated = causality.derivative
    if eliminated:
        state_syms = [s for b in d.states for s in b.symbols]
        assignments, derivatives, full_derivatives = eliminate_dependent(
            d, assignments, derivatives, full_derivatives, full, state_syms)
        full = dict(full)
        full.update({a.target: a.expr for a in assignments if a.role == "dependent"})

    energy, power_in, dissipation = energy_and_power(graph, d, full, alias)
    outputs = model_outputs(graph, d, alias)
    events = derive_events(graph, d.states, d.state_of)
    in_states = functools.partial(_in_states, full)
    probed = {name: in_states(sp.sympify(expr).xreplace(d.placeholder_map).xreplace(alias))
              for name, expr in d.probes.items()}
    dependent = {name: [in_states(e) for e in d.state_of[name]] for name in eliminated}
    check_atoms(graph, d, assignments, derivatives, energy + power_in + dissipation, outputs)
    return EquationSystem(
        name=graph.name, states=d.states, assignments=assignments, derivatives=derivatives,
        full_derivatives=full_derivatives, parameters=graph.parameters, matrices=graph.matrices,
        lanes=d.lanes, energy=energy, power_in=power_in, dissipation=dissipation, outputs=outputs,
        constraints=d.constraints, causality=causality, eliminated=eliminated,
        loops=[sorted({d.owner[v][0] for v in loop}) for loop in loops], nonlinear_loops=d.nonlinear_loops,
        element_kinds={el.name: el.kind for el in graph.elements}, components=d.components,
        tables=graph.tables, static_outputs=list(graph.static_outputs), signal_labels=d.labels, events=events,
        probes=probed, dependent_states=dependent)


def _in_states(full, expr: sp.Expr) -> sp.Expr:
    """``expr`` with every assigned variable replaced by its expression in states, parameters and time."""
    for _ in range(64):
        rule = {}
        for sym in expr.free_symbols:
            try:
                rule[sym] = full[sym]
            except KeyError:
                pass
        rule = {k: v for k, v in rule.items() if v != k}
        if not rule:
            return expr
        expr = expr.xreplace(rule)
    raise RuntimeError(f"internal error: {expr} does not resolve to states")
