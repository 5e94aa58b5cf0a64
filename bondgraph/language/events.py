"""Events of a switched (hybrid) bond graph, after Mosterman and Biswas: a guard on the state that, when it
becomes true, switches the graph to a new mode, and the jump of the state that the new mode implies.

The first kind is a state event of one element (an impact with a restitution law: ``p -> -e p`` when the ball
reaches the ground while moving down). A switched junction or element (modes, causality assigned per mode) will
be an event whose jump follows from the modes' causalities; the guard and jump forms below are shared."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import sympy as sp

from .errors import ModelError

RELATIONS = (sp.LessThan, sp.StrictLessThan, sp.GreaterThan, sp.StrictGreaterThan)


@dataclass
class Event:
    """``guard`` (a relation of states, parameters and time, or a conjunction ``&`` of them) becomes true:
    each state in ``jump`` (element or kinematic-state name -> its new value, read from the state just before)
    is reset. ``element`` is the element the event belongs to (for messages and the generated comments)."""

    name: str
    element: str
    guard: Any
    jump: dict[str, Any] = field(default_factory=dict)

    def conditions(self) -> list[sp.Rel]:
        """The guard's relations: each must hold (a conjunction); refused naming the event otherwise."""
        guard = self.guard
        parts = list(guard.args) if isinstance(guard, sp.And) else [guard]
        for part in parts:
            if not isinstance(part, RELATIONS):
                raise ModelError(f"event '{self.name}' ({self.element}): its guard must be a relation (<, <=, >, "
                                 f">=) of the state or a conjunction (&) of them, got {part!r}")
        return parts


def margin(relation: sp.Rel) -> sp.Expr:
    """The relation ``a < b`` (or <=, >, >=) as one number, positive where it holds: ``b - a`` or ``a - b``."""
    lhs, rhs = relation.lhs, relation.rhs
    return rhs - lhs if isinstance(relation, (sp.LessThan, sp.StrictLessThan)) else lhs - rhs
