"""Constitutive laws and junction structure as definitions: given causality, each element defines the
variables it outputs. Storage in derivative causality defines its output as Ddt of an expression of the
independent states (expanded later by derivative_causality.py)."""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from ..language.elements import GY, R, Junction, Se, Sf, Zero, _Storage, _TwoPort
from ..language.errors import CausalityError, ModelError, ParameterError
from ..language.graph import Bond, BondGraph, initial_array
from ..language.names import Namer
from ..language.symbols import drop_unit_floats, placeholder_element, placeholder_signal, xreplace_memo
from .causality import CausalityResult
from .inversion import invert_law
from .nonlinear_loop import nonlinear_loop
from .system import Constraint, Ddt, StateBlock


class Definitions:
    """Every variable's defining expression and the element that defines it, built element by element from
    the causality (one definition per variable), with the state blocks, their rates and the requirements."""

    def __init__(self, graph: BondGraph, causality: CausalityResult):
        self.g, self.c = graph, causality
        self.lanes: dict[sp.Symbol, int] = {}
        self.defs: dict[sp.Symbol, sp.Expr] = {}
        self.owner: dict[sp.Symbol, tuple[str, str, str]] = {}  # var -> (element, kind, role)
        self.e: dict[str, sp.Matrix] = {}
        self.f: dict[str, sp.Matrix] = {}
        self.namer = Namer(graph.namer.taken)  # continues the graph's: parameters and matrices keep theirs
        self.states: list[StateBlock] = []
        self.state_of: dict[str, sp.Matrix] = {}  # element -> state column (symbols, or dependent expressions)
        self.derivatives: list[tuple[sp.Symbol, sp.Expr, str]] = []
        self.constraints: list[Constraint] = []
        self.components: dict[sp.Symbol, tuple[str, int, int]] = {}  # component -> (vector, index, size)
        self.probes: dict[str, sp.Expr] = {}  # label -> expression to resolve in states (derive(probes=...))
        self.kinematic_rates: list[tuple[sp.Symbol, sp.Expr]] = []
        self.labels: dict[str, tuple[str, str, int | None]] = {}
        self.nonlinear_loops: list = []  # NonlinearLoop, solved by Newton in the module (tearing.py)
        for p in graph.parameters.values():
            if p.lanes > 1:
                self.lanes[p.symbol] = p.lanes

    # ------------------------------------------------------------------------------ symbols
    def fresh(self, base: str) -> str:
        return self.namer.fresh(base)

    def column(self, base: str, size: int, lanes: int, label: str | None = None) -> sp.Matrix:
        """Symbols ``base`` (or ``base_k``, k < size); ``label`` says whose they are, for printing."""
        names = [base] if size == 1 else [f"{base}_{k}" for k in range(size)]
        syms = [sp.Symbol(self.fresh(n), real=True) for n in names]
        letter, owner = base[0], label if label is not None else base[2:]
        for k, s in enumerate(syms):
            self.labels[s.name] = (letter, owner, k if size > 1 else None)
        if size > 1:
            vector = self.fresh(base)
            self.labels.setdefault(vector, (letter, owner, None))
            for k, s in enumerate(syms):
                self.components[s] = (vector, k, size)
        if lanes > 1:
            for s in syms:
                self.lanes[s] = lanes
        return sp.Matrix(syms)

    def bond_symbols(self) -> None:
        one_ports = {el.name for el in self.g.elements if not isinstance(el, (Junction, _TwoPort))}
        for bond in self.g.bonds.values():
            ends = [n for n in (bond.dst, bond.src) if n in one_ports]
            base = ends[0] if ends else f"{bond.src}_{bond.dst}"
            label = ends[0] if ends else bond.name
            self.e[bond.name] = self.column("e_" + base, bond.size, bond.lanes, label)
            self.f[bond.name] = self.column("f_" + base, bond.size, bond.lanes, label)

    def define(self, var: sp.Symbol, expr: sp.Expr, el, role: str) -> None:
        if var in self.defs:  # causality guarantees one definition per variable
            raise CausalityError(f"variable {var} defined twice (by {self.owner[var][0]} and {el.name})")
        self.defs[var] = sp.sympify(expr)
        self.owner[var] = (el.name, el.kind, role)

    def define_col(self, col: sp.Matrix, exprs: sp.Matrix, el, role: str) -> None:
        for var, expr in zip(col, exprs):
            self.define(var, expr, el, role)

    # ------------------------------------------------------------------------------ elements
    def sets_effort(self, bond: Bond, name: str) -> bool:
        return self.c.effort_by[bond.name] == name

    def storage_states(self) -> None:
        offset = 0
        for el in self.g.elements:
            if not isinstance(el, _Storage):
                continue
            bond = self.g.bonds_of(el.name)[0]
            if self.c.storage[el.name] == "integral":
                col = self.column(f"{el.state_letter}_{el.name}", bond.size, bond.lanes)
                initial = _initial_value(self.g.initial.get(el.name, 0.0), bond, el.name)
                block = StateBlock(el.name, el.state_letter, list(col), bond.lanes, offset, initial)
                offset += block.size
                self.states.append(block)
                self.state_of[el.name] = col
            elif el.name in self.g.initial:
                raise ParameterError(f"{el.kind} '{el.name}' is in derivative causality (its state depends on "
                                     f"others), so it takes no initial value")
        for name, (initial, rates) in self.g.kinematic.items():
            col = self.column(f"x_{name}", len(rates), 1)
            block = StateBlock(name, "x", list(col), 1, offset, initial.astype(float))
            offset += block.size
            self.states.append(block)
            self.state_of[name] = col
            self.kinematic_rates.extend(zip(col, rates))

    def kinematic_derivatives(self) -> None:
        """Rates of kinematic states (after all element definitions exist, so placeholders resolve)."""
        for sym, rate in self.kinematic_rates:
            self.derivatives.append((sym, rate, next(b.element for b in self.states if sym in b.symbols)))

    def one_port(self, el) -> None:
        bond = self.g.bonds_of(el.name)[0]
        sigma = 1 if bond.dst == el.name else -1  # flow sign into the element
        e, f = self.e[bond.name], self.f[bond.name]
        if isinstance(el, Se):
            self.define_col(e, el.law(bond.size), el, "effort")
        elif isinstance(el, Sf):
            self.define_col(f, el.law(bond.size), el, "flow")  # a source imposes its bond's value
        elif isinstance(el, R):
            if self.c.resistors[el.name] == "resistance":
                self.define_col(e, el.effort_of(sigma * f), el, "effort")
            else:
                self.define_col(f, sigma * el.flow_of(e), el, "flow")
        elif isinstance(el, _Storage):
            C_like = el.kind == "C"
            if self.c.storage[el.name] == "integral":
                x = self.state_of[el.name]
                out = el.output(x)
                if C_like:
                    self.define_col(e, out, el, "effort")
                    rates = sigma * f
                else:
                    self.define_col(f, sigma * out, el, "flow")
                    rates = e
                for s, rate in zip(x, rates):
                    self.derivatives.append((s, rate, el.name))
            else:
                imposed = e if C_like else sigma * f
                if el.modulus is None and bond.size == 1 and bond.lanes == 1:  # a scalar nonlinear law
                    values = {p.symbol: p.value for p in self.g.parameters.values()}
                    dependent = sp.Matrix([invert_law(el, imposed[0], values, lambda r, x: self._newton(el, r, x))])
                else:
                    dependent = el.state_from_output(sp.Matrix(imposed))
                self.state_of[el.name] = dependent
                rates = sp.Matrix([Ddt(d) for d in dependent])
                if C_like:
                    self.define_col(f, sigma * rates, el, "dependent")
                else:
                    self.define_col(e, rates, el, "dependent")

    def _newton(self, el, residual: sp.Expr, x: sp.Symbol) -> sp.Expr:
        """The state of storage ``el`` as the root of ``residual`` (its law minus the imposed variable, in x),
        found by Newton in the module."""
        state = sp.Symbol(self.fresh(f"{el.state_letter}_{el.name}"), real=True)
        parameters = {p.symbol for p in self.g.parameters.values()}
        loop = nonlinear_loop(len(self.nonlinear_loops), [el.name], [state], [residual.xreplace({x: state})],
                              parameters, title=f"inverse of the law of {el.kind} '{el.name}'")
        self.nonlinear_loops.append(loop)
        return loop.solution(0)

    def junction(self, el) -> None:
        bonds = self.g.bonds_of(el.name)
        sign = {b.name: (1 if b.dst == el.name else -1) for b in bonds}
        if isinstance(el, Zero):
            strong = next(b for b in bonds if not self.sets_effort(b, el.name))
            common, summed = self.e, self.f
            role_common, role_sum = "effort", "flow"
        else:
            strong = next(b for b in bonds if self.sets_effort(b, el.name))
            common, summed = self.f, self.e
            role_common, role_sum = "flow", "effort"
        for b in bonds:
            if b is not strong:
                self.define_col(common[b.name], common[strong.name], el, role_common)
        total = sp.zeros(strong.size, 1)
        for b in bonds:
            if b is not strong:
                total += sign[b.name] * summed[b.name]
        self.define_col(summed[strong.name], -sign[strong.name] * total, el, role_sum)

    def two_port(self, el) -> None:
        try:
            self._two_port(el)
        except ValueError as exc:  # a modulus that cannot be inverted in the causality it got
            raise CausalityError(f"{el.kind} '{el.name}': its modulus cannot be inverted, but causality needs "
                                 f"the inverse ({exc})") from None

    def _two_port(self, el) -> None:
        bonds = self.g.bonds_of(el.name)
        b1 = next(b for b in bonds if b.dst == el.name)
        b2 = next(b for b in bonds if b.src == el.name)
        m = el.modulus
        e1, f1, e2, f2 = self.e[b1.name], self.f[b1.name], self.e[b2.name], self.f[b2.name]
        if isinstance(el, GY):
            if self.sets_effort(b1, el.name):  # flows in: e2 = G f1, e1 = G^T f2
                self.define_col(e2, m.apply(f1), el, "effort")
                self.define_col(e1, m.apply(f2, transpose=True), el, "effort")
            else:
                self.define_col(f1, m.solve(e2), el, "flow")
                self.define_col(f2, m.solve(e1, transpose=True), el, "flow")
        elif self.sets_effort(b1, el.name):  # TF, flow in at port 1
            self.define_col(f2, m.apply(f1), el, "flow")
            self.define_col(e1, m.apply(e2, transpose=True), el, "effort")
        else:
            self.define_col(f1, m.solve(f2), el, "flow")
            self.define_col(e2, m.solve(e1, transpose=True), el, "effort")

    # ------------------------------------------------------------------------------ constraints
    def physical_constraints(self) -> None:
        for el in self.g.elements:
            mod = getattr(el, "modulus", None)
            if mod is None or mod.scalar is None:
                continue
            if isinstance(el, _Storage):
                word = "mass" if el.kind == "I" else ("compliance" if el.compliance is not None else "stiffness")
                expr = mod.scalar if word != "compliance" else 1 / mod.scalar
                self.constraints.append(Constraint(expr, ">", f"{el.kind} '{el.name}': {word} must be > 0"))
            elif isinstance(el, R):
                self.constraints.append(Constraint(mod.scalar, ">=", f"R '{el.name}': resistance must be >= 0"))
            elif isinstance(el, _TwoPort):
                self.constraints.append(Constraint(mod.scalar, "!=", f"{el.kind} '{el.name}': modulus must be "
                                                                     f"nonzero"))
        for expr, relation, message in self.g.requirements:
            self.constraints.append(Constraint(sp.sympify(expr), relation, message))
        params = {p.symbol for p in self.g.parameters.values()}
        # only parameter-only conditions are checkable once; state-modulated moduli are the model's business
        self.constraints = [c for c in self.constraints if sp.sympify(c.expr).free_symbols <= params]
        values = {p.symbol: sp.Float(p.value) for p in self.g.parameters.values() if p.lanes == 1}
        lane_values = {p.symbol: p.value for p in self.g.parameters.values() if p.lanes > 1}
        for con in self.constraints:
            if sp.sympify(con.expr).free_symbols & set(lane_values):
                every = {p.symbol: p.value for p in self.g.parameters.values()}
                value = np.asarray(sp.lambdify(list(every), con.expr, "numpy")(*every.values()))
                ok = {">": np.all(value > 0), ">=": np.all(value >= 0), "!=": np.all(value != 0)}[con.relation]
                if not ok:
                    raise ParameterError(f"{con.message} (some entries of a per-instance parameter are not)")
                continue
            value = sp.sympify(sp.sympify(con.expr).xreplace(values))
            if value.free_symbols or not value.is_number:
                continue
            v = float(value)
            ok = {">": v > 0, ">=": v >= 0, "!=": v != 0}[con.relation]
            if not ok:
                names = ", ".join(sorted(str(s) for s in con.expr.free_symbols)) or "a constant"
                raise ParameterError(f"{con.message} (got {v:g} from {names})")

    # ------------------------------------------------------------------------------ placeholders
    def replace_placeholders(self) -> None:
        mapping = {}
        users = [(self.owner[var][0], expr) for var, expr in self.defs.items()]
        users += [(element, expr) for _, expr, element in self.derivatives]
        for name, value in self.g.outputs.items():
            exprs = value if isinstance(value, (list, tuple, sp.MatrixBase)) else [value]
            users += [(f"output '{name}'", sp.sympify(e)) for e in exprs]
        users += [(label, sp.sympify(e)) for label, e in self.probes.items()]
        for user, expr in users:
            for sym in expr.free_symbols:
                if not isinstance(sym, sp.Symbol) or sym in mapping:
                    continue
                signal = placeholder_signal(sym)
                if signal is not None:
                    mapping[sym] = self._signal(user, *signal)
                    continue
                ref = placeholder_element(sym)
                if ref is None:
                    continue
                element, comp = ref
                if element not in self.state_of:
                    raise CausalityError(f"state({element}) is used by {user} but '{element}' is not a storage "
                                         f"element or a kinematic state")
                col = self.state_of[element]
                if (comp or 0) >= len(col):
                    raise CausalityError(f"state({element})[{comp}] is used by {user} but '{element}' has "
                                         f"{len(col)} components")
                mapping[sym] = col[comp or 0]
        if mapping:
            memo: dict = {}
            self.defs = {v: xreplace_memo(e, mapping, memo) for v, e in self.defs.items()}
            self.derivatives = [(s, xreplace_memo(e, mapping, memo), n) for s, e, n in self.derivatives]
        self.placeholder_map = mapping

    def drop_unit_floats(self) -> None:
        """Factors 1.0 and -1.0 (a model's gain of 1.0) dropped: exact, and no ``1.0*x`` in the code."""
        self.defs = {v: drop_unit_floats(e) for v, e in self.defs.items()}
        self.derivatives = [(s, drop_unit_floats(e), n) for s, e, n in self.derivatives]

    def _signal(self, user: str, kind: str, bond: str, comp: int | None) -> sp.Symbol:
        """The effort or flow symbol that an effort<bond>/flow<bond> placeholder stands for."""
        table = self.e if kind == "effort" else self.f
        if bond not in table:
            raise ModelError(f"{user} uses {kind}<{bond}>, but there is no bond named '{bond}'")
        col = table[bond]
        if comp is None and len(col) > 1:
            raise ModelError(f"{user} uses {kind}<{bond}> without a size, but the bond has {len(col)} "
                             f"components: use {kind}('{bond}', {len(col)})")
        if (comp or 0) >= len(col):
            raise ModelError(f"{user} uses {kind}<{bond}>[{comp}], but the bond has {len(col)} components")
        return col[comp or 0]


def _initial_value(value: Any, bond: Bond, name: str) -> np.ndarray:
    arr = initial_array(name, value)  # a direct write to graph.initial skips set_initial's check
    n, L = bond.size, bond.lanes
    if arr.ndim == 0:
        return np.full(n * L, float(arr))
    if arr.size != n * L:
        raise ParameterError(f"initial value of '{name}' has {arr.size} entries, expected {n * L}")
    # components-major layout: component k occupies [k*L, (k+1)*L)
    return arr.reshape(L, n).T.reshape(-1) if (n > 1 and L > 1 and arr.ndim == 2) else arr.reshape(-1)
