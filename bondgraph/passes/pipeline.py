"""``derive``: the passes in order, from a BondGraph to its EquationSystem."""

from __future__ import annotations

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


def derive(graph: BondGraph, causality: CausalityResult | None = None) -> EquationSystem:
    """Validate, assign causality and derive the state equations of ``graph``."""
    if causality is None:
        graph.validate()
        causality = assign_causality(graph)
    d = Definitions(graph, causality)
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
    check_atoms(graph, d, assignments, derivatives, energy + power_in + dissipation, outputs)
    return EquationSystem(
        name=graph.name, states=d.states, assignments=assignments, derivatives=derivatives,
        full_derivatives=full_derivatives, parameters=graph.parameters, matrices=graph.matrices,
        lanes=d.lanes, energy=energy, power_in=power_in, dissipation=dissipation, outputs=outputs,
        constraints=d.constraints, causality=causality, eliminated=eliminated,
        loops=[sorted({d.owner[v][0] for v in loop}) for loop in loops], nonlinear_loops=d.nonlinear_loops,
        element_kinds={el.name: el.kind for el in graph.elements}, components=d.components,
        tables=graph.tables, static_outputs=list(graph.static_outputs), signal_labels=d.labels, events=events)
