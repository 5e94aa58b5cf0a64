"""The named structures the passes hand on: a storage element's state block, a causal assignment, a
parameter requirement, and the EquationSystem that code generation receives."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from ..language.display import latex_of
from ..language.graph import NumericMatrix, Parameter
from .causality import CausalityResult


class Ddt(sp.Function):
    """Time derivative of an expression of the states (derivative causality), expanded by the chain rule."""

    nargs = 1

    @classmethod
    def eval(cls, arg):
        if arg.is_number:  # a constant source on a storage: its flow is zero (and it is no alias to keep)
            return sp.S.Zero


@dataclass
class StateBlock:
    """The state of one storage element: ``len(symbols)`` components, each over ``lanes`` entries."""

    element: str
    letter: str  # "q" or "p"
    symbols: list[sp.Symbol]
    lanes: int
    offset: int
    initial: np.ndarray

    @property
    def size(self) -> int:
        return len(self.symbols) * self.lanes

    def names(self) -> list[str]:
        base = f"{self.element}.{self.letter}"
        n, L = len(self.symbols), self.lanes
        if n == 1 and L == 1:
            return [base]
        if L == 1:
            return [f"{base}[{k}]" for k in range(n)]
        if n == 1:
            return [f"{base}[{i}]" for i in range(L)]
        return [f"{base}[{i},{k}]" for k in range(n) for i in range(L)]


@dataclass
class Assignment:
    """``target = expr``, computed by ``element``."""

    target: sp.Symbol
    expr: sp.Expr
    element: str
    kind: str  # element kind, for comments
    role: str  # "effort" | "flow" | "loop" | "dependent"


@dataclass
class Constraint:
    """A physical condition on a parameter expression, checked at compile time and in ``Model(...)``."""

    expr: sp.Expr
    relation: str  # ">" | ">=" | "!="
    message: str


@dataclass
class EquationSystem:
    """The derived model, handed to code generation. Symbols in ``lanes`` stand for numpy arrays."""

    name: str
    states: list[StateBlock]
    assignments: list[Assignment]
    derivatives: list[tuple[sp.Symbol, sp.Expr, str]]  # (state symbol, d/dt expression, element)
    full_derivatives: dict[sp.Symbol, sp.Expr]  # the same, in states, parameters and time only
    parameters: dict[str, Parameter]
    matrices: dict[str, NumericMatrix]
    lanes: dict[sp.Symbol, int]
    energy: list[tuple[str, sp.Expr]]
    power_in: list[tuple[str, sp.Expr]]
    dissipation: list[tuple[str, sp.Expr]]
    outputs: dict[str, Any]
    constraints: list[Constraint]
    causality: CausalityResult
    eliminated: list[str] = field(default_factory=list)
    loops: list[list[str]] = field(default_factory=list)
    nonlinear_loops: list = field(default_factory=list)  # NonlinearLoop: solved by Newton in the module
    element_kinds: dict[str, str] = field(default_factory=dict)
    components: dict[sp.Symbol, tuple[str, int, int]] = field(default_factory=dict)
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    static_outputs: list[str] = field(default_factory=list)
    #: symbol name -> (letter, the element or bond it belongs to, component or None): for printing
    signal_labels: dict[str, tuple[str, str, int | None]] = field(default_factory=dict)
    events: list = field(default_factory=list)  # EventEquations (events.py): guards and jumps
    probes: dict = field(default_factory=dict)  # derive(probes=...) in states, parameters and time
    dependent_states: dict = field(default_factory=dict)  # storage in derivative causality -> its state
    switched: Any = None  # a switched graph's modes (modes.py SwitchedModes); this system is its initial mode

    @functools.cached_property
    def offsets(self) -> dict[sp.Symbol, int]:
        """Position of each state symbol's first entry in the state vector (components-major in a block)."""
        return {s: block.offset + k * block.lanes for block in self.states for k, s in enumerate(block.symbols)}

    @property
    def n_states(self) -> int:
        return sum(b.size for b in self.states)

    @property
    def state_symbols(self) -> list[sp.Symbol]:
        return [s for b in self.states for s in b.symbols]

    @property
    def is_block_level(self) -> bool:
        return any(b.lanes > 1 for b in self.states)

    def _repr_latex_(self) -> str | None:
        """Jupyter shows the state equations (in the states when short, else with the causal assignments)."""
        return latex_of(self)
