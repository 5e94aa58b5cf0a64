"""Energy, power and outputs in assigned symbols (or states): what ``energy``, ``power`` and ``outputs`` of
the generated module compute."""

from __future__ import annotations

import sympy as sp

from ..language.elements import R, Se, Sf, _Storage, dot
from ..language.graph import BondGraph
from ..language.symbols import drop_unit_floats
from .laws import Definitions


def energy_and_power(graph: BondGraph, d: Definitions, full, alias):
    """([(storage, stored energy)], [(source, power in)], [(resistor, power dissipated)])."""
    energy, power_in, dissipation = [], [], []
    for el in graph.elements:
        if isinstance(el, _Storage):
            col = d.state_of[el.name]
            energy.append((el.name, drop_unit_floats(el.energy(sp.Matrix([c.xreplace(full) for c in col])))))
        elif isinstance(el, (Se, Sf, R)):
            bond = graph.bonds_of(el.name)[0]
            sigma = 1 if bond.dst == el.name else -1
            power = drop_unit_floats(dot(d.e[bond.name].xreplace(alias), d.f[bond.name].xreplace(alias)))
            if isinstance(el, R):
                dissipation.append((el.name, sigma * power))
            else:
                power_in.append((el.name, -sigma * power))
    return energy, power_in, dissipation


def model_outputs(graph: BondGraph, d: Definitions, alias) -> dict:
    """The graph's outputs with placeholders resolved and aliases substituted."""
    return {name: drop_unit_floats((sp.sympify(expr) if not isinstance(expr, (list, tuple, sp.MatrixBase))
                                    else sp.Matrix(expr)).xreplace(d.placeholder_map).xreplace(alias))
            for name, expr in graph.outputs.items()}
