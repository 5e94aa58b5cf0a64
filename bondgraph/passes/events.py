"""The graph's events as named equations: each guard condition as a margin (positive where it holds) and each
jump as an assignment to a state symbol, all in states, parameters and time. Switched junctions will add their
modes here (each mode's causality assigned and checked by causality.py, a conflicting mode named)."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..language.errors import ModelError
from ..language.events import margin
from ..language.graph import BondGraph
from ..language.symbols import placeholder_element, placeholder_signal, t
from .system import StateBlock


@dataclass
class EventEquations:
    """One event: fires when every condition's margin is >= 0 after some were not; then each jump's state
    symbol takes its expression (all read from the state before the event)."""

    name: str
    element: str
    conditions: list[tuple[sp.Rel, sp.Expr]]  # (the relation in state symbols, its margin)
    jumps: list[tuple[sp.Symbol, sp.Expr, str]]  # (state symbol, new value, state's element)

    def guard_text(self) -> str:
        return " & ".join(str(rel) for rel, _ in self.conditions)


def derive_events(graph: BondGraph, states: list[StateBlock], state_of: dict) -> list[EventEquations]:
    """Resolve every event's placeholders to state symbols and check what it reads and resets."""
    independent = {s for b in states for s in b.symbols}
    lanes = {s for b in states if b.lanes > 1 for s in b.symbols}
    allowed = independent | {p.symbol for p in graph.parameters.values() if p.lanes == 1} | {t}
    out = []
    for ev in graph.events.values():
        where = f"event '{ev.name}' ({ev.element})"

        def resolve(expr, what):
            mapping = {}
            for sym in sp.sympify(expr).free_symbols:
                ref = placeholder_element(sym) if isinstance(sym, sp.Symbol) else None
                if ref is not None:
                    mapping[sym] = _state_symbol(where, ref, state_of, independent)
                elif placeholder_signal(sym) is not None:
                    raise ModelError(f"{where}: its {what} reads a bond's effort or flow; an event reads states, "
                                     f"parameters and time only")
            expr = sp.sympify(expr).xreplace(mapping)
            stray = sorted(str(s) for s in expr.free_symbols - allowed)
            if stray or expr.free_symbols & lanes:
                bad = ", ".join(stray) or "a state over lanes"
                raise ModelError(f"{where}: its {what} uses {bad} (an event reads the scalar states, parameters "
                                 f"and time)")
            return expr

        conditions = [(resolve(rel, "guard"), resolve(margin(rel), "guard")) for rel in ev.conditions()]
        jumps = []
        for target, value in ev.jump.items():
            col = state_of.get(target)
            if col is None or len(col) != 1 or col[0] not in independent:
                raise ModelError(f"{where}: jump target '{target}' is not a scalar independent state (a storage "
                                 f"element in integral causality, or a kinematic state)")
            jumps.append((col[0], resolve(value, f"jump of '{target}'"), target))
        out.append(EventEquations(ev.name, ev.element, conditions, jumps))
    return out


def _state_symbol(where, ref, state_of, independent):
    element, comp = ref
    col = state_of.get(element)
    if col is None:
        raise ModelError(f"{where}: state({element}) names no storage element or kinematic state")
    sym = col[comp or 0] if (comp or 0) < len(col) else None
    if sym not in independent:
        raise ModelError(f"{where}: state({element}) is not an independent state (derivative causality)")
    return sym
