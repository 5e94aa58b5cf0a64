"""Switched junctions of a hybrid bond graph, after Mosterman and Biswas: a 0- or 1-junction that a guard
turns off or on. An off 1-junction sets the flow of every bond it joins to zero, an off 0-junction every
effort. Each combination of on and off is a mode with its own causality; a guard may read the mode's efforts
and flows (``effort(bond)``, ``flow(bond)``), the states, parameters and time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import sympy as sp

from .errors import ModelError
from .events import RELATIONS

#: At most this many switches (2**n modes, each derived in full).
MAX_SWITCHES = 6


@dataclass
class Switch:
    """Junction ``junction`` goes off when ``off`` becomes true while on, and on when ``on`` becomes true while
    off; it starts ``initially`` on (True) or off."""

    junction: str
    kind: str  # "0" or "1"
    on: sp.Rel
    off: sp.Rel
    initially: bool

    def guard(self, turning_on: bool) -> sp.Rel:
        return self.on if turning_on else self.off


def check_guard(junction: str, which: str, guard: Any) -> sp.Rel:
    """One relation (<, <=, >, >=) of efforts, flows, states, parameters and time, or refused naming it."""
    guard = sp.sympify(guard)
    if not isinstance(guard, RELATIONS):
        raise ModelError(f"switch '{junction}': its {which} guard must be one relation (<, <=, >, >=) of efforts, "
                         f"flows, states, parameters and time, got {guard!r}")
    return guard
