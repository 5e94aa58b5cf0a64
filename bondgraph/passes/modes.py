"""Switched junctions after Mosterman and Biswas: each combination of on and off is a mode, derived in full
with its own causality (a mode whose causality conflicts is refused, naming it).

All modes share one state vector:
- every storage element that is independent in some mode;
- the kinematic states;
- one state per switch (1.0 on, 0.0 off, rate zero).

In a mode where a storage element is in derivative causality, its state follows the mode's constraint, and
its rate is that constraint's time derivative. Entering a mode projects the state onto the mode's constraints
in the metric of the stored energy's Hessian: the impulse that enforces a new constraint acts through it. So a
lock pools momenta, two capacitors joined share their charge, and what the jump takes from the stored energy
is the loss that the new mode implies.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..language.elements import STORAGE, Se, Sf
from ..language.errors import BondGraphError, CausalityError, ModelError
from ..language.graph import BondGraph
from ..language.switches import Switch, guard_margin
from .causality import assign_causality
from .events import derive_events
from ..language.symbols import LaneSum, t
from .laws import _initial_value
from .system import EquationSystem, StateBlock


class ModeConflictWarning(UserWarning):
    """A mode of the switched junctions has a causal conflict: the module refuses to enter it."""


@dataclass
class Mode:
    """One mode: which switches are on, its equations in the shared state layout, the guard that flips each
    switch from here (as a relation and its margin in states, parameters and time), and the jump into it."""

    index: int  # switch k on adds 2**k
    setting: tuple[bool, ...]
    name: str
    system: EquationSystem | None  # None: its causality conflicts (``conflict`` says how)
    guards: list[tuple[sp.Basic, sp.Expr]]
    enter: list[tuple[sp.Symbol, sp.Expr, str]]  # (state, its value after entering, the state's element)
    conflict: str | None = None


@dataclass
class SwitchedModes:
    switches: list[Switch]
    modes: list[Mode]  # by index
    initial: int
    switch_states: list[sp.Symbol]


def mode_name(switches: list[Switch], setting: tuple[bool, ...]) -> str:
    return ", ".join(f"{s.junction} {'on' if on else 'off'}" for s, on in zip(switches, setting))


def derive_switched(graph: BondGraph) -> EquationSystem:
    """Every mode's equations; the initial mode's system carries them all (``.switched``)."""
    from .pipeline import derive

    graph.validate()
    switches = list(graph.switches.values())
    for s in switches:
        for bond in graph.bonds_of(s.junction):
            if bond.size != 1 or bond.lanes != 1:
                raise ModelError(f"switch '{s.junction}': {bond.label()} is a vector bond or a lane array; only "
                                 f"scalar bonds can be switched yet")
    initial = sum(1 << k for k, s in enumerate(switches) if s.initially)
    derived, conflicts = [], {}
    for index in range(2 ** len(switches)):
        setting = tuple(bool(index >> k & 1) for k in range(len(switches)))
        name = mode_name(switches, setting)
        off = [s.junction for s, on in zip(switches, setting) if not on]
        probes = {_guard_label(s, not on): guard_margin(s.guard(not on)) for s, on in zip(switches, setting)}
        mode_graph = _mode_graph(graph, off)
        try:
            mode_graph.validate()
            causality = assign_causality(mode_graph)
        except CausalityError as exc:  # a mode that may never occur: refused only if a run enters it
            if index == initial:
                raise CausalityError(f"mode '{name}' (the initial mode): {exc}") from None
            conflicts[index] = str(exc)
            warnings.warn(ModeConflictWarning(f"mode '{name}' has a causal conflict, so a run that enters it "
                                              f"stops there: {exc}"))
            derived.append(None)
            continue
        except BondGraphError as exc:
            raise type(exc)(f"mode '{name}': {exc}") from None
        try:  # anything else that fails in a mode (a guard's bad reference, a law) is refused now
            system = derive(mode_graph, causality, probes=probes)
        except BondGraphError as exc:
            raise type(exc)(f"mode '{name}': {exc}") from None
        derived.append(system)
    blocks, switch_states = _shared_layout(graph, switches, [s for s in derived if s is not None])
    modes = []
    for index, system in enumerate(derived):
        setting = tuple(bool(index >> k & 1) for k in range(len(switches)))
        name = mode_name(switches, setting)
        if system is None:
            modes.append(Mode(index, setting, name, None, [], [], conflicts[index]))
            continue
        shared = _in_shared_layout(graph.name, system, blocks, switches, switch_states)
        guards = [(s.guard(not on), system.probes[_guard_label(s, not on)]) for s, on in zip(switches, setting)]
        enter = _projection(name, graph, [s for s in derived if s is not None], system, blocks)
        enter += [(sym, sp.Integer(int(on)), s.junction) for s, on, sym in zip(switches, setting, switch_states)]
        modes.append(Mode(index, setting, name, shared, guards, enter))
    first = modes[initial].system
    first.switched = SwitchedModes(switches, modes, initial, switch_states)
    # the graph's own events read and reset the shared states, in every mode (the jump is then projected onto
    # the mode's constraints)
    storage = [b for b in blocks if b.letter != "on"]  # an event reads and resets states, not switches
    first.events = derive_events(graph, storage, {b.element: b.symbols for b in storage})
    return first


def _guard_label(s: Switch, turning_on: bool) -> str:
    return f"switch '{s.junction}' (its {'on' if turning_on else 'off'} guard)"


def _mode_graph(graph: BondGraph, off: list[str]) -> BondGraph:
    """A copy of ``graph`` with each junction in ``off`` replaced by zero sources on its bonds (a flow source
    for a 1-junction, an effort source for a 0-junction), each bond keeping its name and direction."""
    g = copy.deepcopy(graph)
    g.switches = {}
    g.events = {}  # the shared layout's (derive_switched)
    g.initial = {}  # a storage in derivative causality in this mode takes none; the shared layout has them
    for junction in off:
        zero = Sf if g.element(junction).kind == "1" else Se
        for bond in g.bonds_of(junction):
            name, k = f"{junction} (off, {bond.name})", 2
            while name in g.nx:  # a user's element may have that name
                name, k = f"{junction} (off, {bond.name}) #{k}", k + 1
            g.add(zero(name, 0))
            g.nx.remove_edge(bond.src, bond.dst, key=bond.name)
            if bond.src == junction:
                bond.src = name
            else:
                bond.dst = name
            g.nx.add_edge(bond.src, bond.dst, key=bond.name, bond=bond)
            g._bonds_at[name] = [bond]
        del g._bonds_at[junction]
        g.nx.remove_node(junction)
    return g


def _shared_layout(graph, switches, derived):
    """The state blocks every mode shares, in the graph's element order: storage independent in some mode,
    kinematic states, then one state per switch."""
    blocks, offset = [], 0
    for el in graph.elements:
        if not isinstance(el, STORAGE):
            continue
        found = next((b for system in derived for b in system.states if b.element == el.name), None)
        if found is None:
            if el.name in graph.initial:
                raise ModelError(f"{el.kind} '{el.name}' is in derivative causality in every mode, so it takes "
                                 f"no initial value")
            continue
        initial = _initial_value(graph.initial.get(el.name, 0.0), graph.bonds_of(el.name)[0], el.name)
        blocks.append(StateBlock(el.name, found.letter, found.symbols, found.lanes, offset, initial))
        offset += found.size
    for b in derived[0].states:
        if b.element in graph.kinematic:
            blocks.append(dataclasses.replace(b, offset=offset))
            offset += b.size
    taken = {s.name for system in derived for s in _all_symbols(system)}
    namer = copy.deepcopy(graph.namer)  # the graph's own stays as it was: deriving it again gives the same names
    switch_states = []
    for s in switches:
        ident = namer.fresh(f"on_{s.junction}")
        while ident in taken:
            ident = namer.fresh(f"on_{s.junction}")
        sym = sp.Symbol(ident, real=True)
        switch_states.append(sym)
        blocks.append(StateBlock(s.junction, "on", [sym], 1, offset, np.array([float(s.initially)])))
        offset += 1
    for system in derived:
        for b in system.states:
            shared = next(s for s in blocks if s.element == b.element)
            if shared.symbols != b.symbols:
                raise RuntimeError(f"internal error: the state of '{b.element}' has different symbols in two modes")
    return blocks, switch_states


def _all_symbols(system: EquationSystem) -> set:
    found = set()
    for a in system.assignments:
        found |= {a.target} | a.expr.free_symbols
    for _, e, _ in system.derivatives:
        found |= e.free_symbols
    return found


def _in_shared_layout(name, system, blocks, switches, switch_states) -> EquationSystem:
    """``system`` over the shared state vector: a storage that is dependent here integrates its constraint's
    time derivative, a switch state stays constant."""
    derivatives = list(system.derivatives)
    independent = set(system.state_symbols)
    full = {sym: system.full_derivatives[sym] for sym in system.state_symbols}
    for element, exprs in system.dependent_states.items():
        shared = next((b for b in blocks if b.element == element), None)
        if shared is None:
            continue
        for sym, phi in zip(shared.symbols, exprs):
            rate = sp.diff(phi, t) + sp.Add(*[sp.diff(phi, s) * system.full_derivatives[s]
                                              for s in sorted(phi.free_symbols & independent, key=str)])
            derivatives.append((sym, sp.simplify(rate), element))
            full[sym] = derivatives[-1][1]
    derivatives += [(sym, sp.Integer(0), s.junction) for s, sym in zip(switches, switch_states)]
    full.update({sym: sp.Integer(0) for sym in switch_states})
    order = {s: k for k, s in enumerate(s for b in blocks for s in b.symbols)}
    derivatives.sort(key=lambda d: order[d[0]])
    return dataclasses.replace(system, name=name, states=[dataclasses.replace(b) for b in blocks],
                               derivatives=derivatives, full_derivatives=full,
                               signal_labels={**system.signal_labels,
                                              **{sym.name: ("on", s.junction, None)
                                                 for s, sym in zip(switches, switch_states)}})


def _projection(mode: str, graph, derived, system, blocks) -> list[tuple[sp.Symbol, sp.Expr, str]]:
    """The state just after entering ``mode``: the least change, in the metric of the stored energy's Hessian,
    that meets the mode's constraints (each dependent storage's state as its expression of the others)."""
    constraints = []  # (dependent state symbol, its expression)
    for element, exprs in system.dependent_states.items():
        shared = next((b for b in blocks if b.element == element), None)
        if shared is not None:
            constraints += list(zip(shared.symbols, exprs))
    if not constraints:
        return []
    owner = {s: b.element for b in blocks for s in b.symbols}
    storage = {b.element for b in blocks if b.letter in ("p", "q")}
    touched = {owner[s] for s, _ in constraints}
    for _, phi in constraints:
        touched |= {owner[s] for s in phi.free_symbols if s in owner and owner[s] in storage}
    z = [s for b in blocks if b.element in touched for s in b.symbols]
    inverse = sp.zeros(len(z), len(z))
    for element in sorted(touched):
        block = next(b for b in blocks if b.element == element)
        energy = next(e for other in derived for name, e in other.energy if name == element
                      and block.symbols[0] in other.state_symbols)
        if block.lanes == 1:  # a scalar state's energy is written as a sum over one lane
            energy = energy.replace(lambda e: isinstance(e, LaneSum), lambda e: e.args[0])
        hessian = sp.hessian(energy, block.symbols)
        if hessian.free_symbols & set(owner):
            raise ModelError(f"mode '{mode}': entering it constrains {graph.element(element).kind} '{element}', "
                             f"whose law is not linear (the jump needs a constant energy Hessian)")
        if hessian.det() == 0:
            raise ModelError(f"mode '{mode}': {graph.element(element).kind} '{element}' stores no energy in its "
                             f"state, so the jump into this mode is not defined")
        rows = [z.index(s) for s in block.symbols]
        compliance = hessian.inv()
        for i, row in enumerate(rows):
            for j, col in enumerate(rows):
                inverse[row, col] = compliance[i, j]
    residual = sp.Matrix([s - phi for s, phi in constraints])
    G = residual.jacobian(z)
    if G.free_symbols & set(owner):
        bad = next(owner[s] for s, phi in constraints if (sp.Matrix([s - phi]).jacobian(z)).free_symbols & set(owner))
        raise ModelError(f"mode '{mode}': the state of '{bad}' is not linear in the others there, so the jump "
                         f"into this mode is not defined")
    z_vec = sp.Matrix(z)
    after = z_vec - inverse * G.T * (G * inverse * G.T).inv() * residual
    return [(s, sp.simplify(e), owner[s]) for s, e in zip(z, after) if sp.simplify(e - s) != 0]


def readable(relation: sp.Basic) -> str:
    """A guard as its author wrote it: placeholders shown as effort(bond), flow(bond) and state(element)."""
    from ..language.symbols import placeholder_element, placeholder_signal

    rule = {}
    for sym in relation.free_symbols:
        signal = placeholder_signal(sym)
        ref = placeholder_element(sym)
        if signal is not None:
            kind, bond, comp = signal
            rule[sym] = sp.Symbol(f"{kind}({bond})" + ("" if comp is None else f"[{comp}]"))
        elif ref is not None:
            element, comp = ref
            rule[sym] = sp.Symbol(f"state({element})" + ("" if comp is None else f"[{comp}]"))
    return str(relation.xreplace(rule))
