"""Switched junctions of a hybrid bond graph, after Mosterman and Biswas: a 0- or 1-junction that a guard
turns off or on. An off 1-junction sets the flow of every bond it joins to zero, an off 0-junction every
effort. Each combination of on and off is a mode with its own causality; a guard may read the mode's efforts
and flows (``effort(bond)``, ``flow(bond)``), the states, parameters and time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from .errors import ModelError
from .events import RELATIONS, margin

#: At most this many switches (2**n modes, each derived in full).
MAX_SWITCHES = 6


@dataclass
class Switch:
    """Junction ``junction`` goes off when ``off`` becomes true while on, and on when ``on`` becomes true while
    off; it starts ``initially`` on (True) or off."""

    junction: str
    kind: str  # "0" or "1"
    on: sp.Basic  # a relation, or a conjunction of relations
    off: sp.Basic
    initially: bool

    def guard(self, turning_on: bool) -> sp.Basic:
        return self.on if turning_on else self.off


def check_guard(junction: str, which: str, guard: Any) -> sp.Basic:
    """A relation (<, <=, >, >=) of efforts, flows, states, parameters and time, or a conjunction (&) of
    them; refused naming the switch otherwise."""
    guard = sp.sympify(guard)
    for part in (guard.args if isinstance(guard, sp.And) else [guard]):
        if not isinstance(part, RELATIONS):
            raise ModelError(f"switch '{junction}': its {which} guard must be a relation (<, <=, >, >=) of "
                             f"efforts, flows, states, parameters and time, or a conjunction (&) of them, got "
                             f"{part!r}")
    return guard


def guard_margin(guard: sp.Basic) -> sp.Expr:
    """The guard as one number, >= 0 where it holds: the least margin of its relations."""
    parts = guard.args if isinstance(guard, sp.And) else [guard]
    margins = [margin(part) for part in parts]
    return margins[0] if len(margins) == 1 else sp.Min(*margins)
