"""From a causal bond graph to first-order state equations (an :class:`EquationSystem`).

Every bond carries effort and flow symbols. Given causality, each element defines the variables it outputs
(one definition per variable), which gives a dependency graph. Its strongly connected components are algebraic
loops: linear ones are solved, others reported. Its topological order is the ordered list of causal
assignments that the generated ``rhs`` executes, grouped by element. Storage in derivative causality outputs
the time derivative of an expression of the independent states; expanding it with the chain rule leaves a
system linear in the state derivatives, which is solved (the linear dependent storage is thereby eliminated).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from .causality import CausalityResult, assign_causality
from .elements import GY, R, Junction, Se, Sf, Zero, _Storage, _TwoPort, dot
from .errors import CausalityError, ModelError, ParameterError
from .graph import Bond, BondGraph, NumericMatrix, Parameter, initial_array
from .names import Namer
from .symbols import block_simplify, drop_unit_floats, placeholder_element, placeholder_signal, t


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
    element_kinds: dict[str, str] = field(default_factory=dict)
    components: dict[sp.Symbol, tuple[str, int, int]] = field(default_factory=dict)
    tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    static_outputs: list[str] = field(default_factory=list)
    #: symbol name -> (letter, the element or bond it belongs to, component or None): for printing
    signal_labels: dict[str, tuple[str, str, int | None]] = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return sum(b.size for b in self.states)

    @property
    def state_symbols(self) -> list[sp.Symbol]:
        return [s for b in self.states for s in b.symbols]

    @property
    def is_block_level(self) -> bool:
        return any(b.lanes > 1 for b in self.states)

    def _repr_latex_(self) -> str:
        """Jupyter shows the state equations (in the states when short, else with the causal assignments)."""
        from .latex import equations_latex

        return equations_latex(self)


class _Deriver:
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
        self.kinematic_rates: list[tuple[sp.Symbol, sp.Expr]] = []
        self.labels: dict[str, tuple[str, str, int | None]] = {}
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
                dependent = el.state_from_output(sp.Matrix(imposed))
                self.state_of[el.name] = dependent
                rates = sp.Matrix([Ddt(d) for d in dependent])
                if C_like:
                    self.define_col(f, sigma * rates, el, "dependent")
                else:
                    self.define_col(e, rates, el, "dependent")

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
            self.defs = {v: e.xreplace(mapping) for v, e in self.defs.items()}
            self.derivatives = [(s, e.xreplace(mapping), n) for s, e, n in self.derivatives]
        self.placeholder_map = mapping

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


def _dependency_graph(defs: dict[sp.Symbol, sp.Expr]) -> tuple[nx.DiGraph, list[sp.Symbol]]:
    syms = list(defs)
    index = {v: i for i, v in enumerate(syms)}
    dep = nx.DiGraph()
    dep.add_nodes_from(range(len(syms)))
    for v, expr in defs.items():
        for s in expr.free_symbols:
            if s in index:
                dep.add_edge(index[s], index[v])
    return dep, syms


def _topological(graph: nx.DiGraph, key) -> list[list]:
    """Strongly connected components of ``graph`` in a deterministic topological order."""
    cond = nx.condensation(graph)
    groups: dict[int, list] = {}
    for node, comp in cond.graph["mapping"].items():
        groups.setdefault(comp, []).append(node)
    order = nx.lexicographical_topological_sort(cond, key=lambda c: min(key(n) for n in groups[c]))
    return [sorted(groups[c], key=key) for c in order]


def _order(deriver: _Deriver) -> tuple[list[sp.Symbol], list[list[sp.Symbol]]]:
    """Topological order of the definitions, keeping the components of a vector together; strongly
    connected components (beyond a single variable without a self-dependency) are algebraic loops."""
    dep, syms = _dependency_graph(deriver.defs)
    group_of = [deriver.components.get(v, (v.name,))[0] for v in syms]
    first: dict[str, int] = {}
    for i, g in enumerate(group_of):
        first.setdefault(g, i)
    coarse = nx.DiGraph()
    coarse.add_nodes_from(first.values())
    for a, b in dep.edges:
        coarse.add_edge(first[group_of[a]], first[group_of[b]])
    members: dict[int, list[int]] = {}
    for i, g in enumerate(group_of):
        members.setdefault(first[g], []).append(i)
    flat, loops = [], []
    for comp in _topological(coarse, key=lambda n: n):
        nodes = [i for c in comp for i in members[c]]
        inner = dep.subgraph(nodes)
        if len(comp) == 1 and inner.number_of_edges() == 0:
            flat.extend(syms[i] for i in sorted(nodes))
            continue
        for scc in _topological(inner, key=lambda n: n):
            if len(scc) > 1 or dep.has_edge(scc[0], scc[0]):
                loops.append([syms[i] for i in scc])
            flat.extend(syms[i] for i in scc)
    return flat, loops


def _solve_linear(eqs: list, unknowns: list, *, nonlinear: str, singular: str) -> sp.Matrix:
    """Solve eqs = 0 for unknowns symbolically; CausalityError with the given message if it is nonlinear
    in them or singular."""
    try:
        A, b = sp.linear_eq_to_matrix(eqs, unknowns)
    except (sp.PolynomialError, ValueError, NotImplementedError):
        raise CausalityError(nonlinear) from None
    if A.det() == 0:
        raise CausalityError(singular)
    return A.LUsolve(b)


def _solve_loop(deriver: _Deriver, loop: list[sp.Symbol]) -> None:
    """Solve a linear algebraic loop by tearing: choose tear variables that cut every cycle, express the
    other loop variables through them, and solve the (small) linear system for the tear variables only."""
    elements = sorted({deriver.owner[v][0] for v in loop})
    if any(v in deriver.lanes for v in loop):
        raise CausalityError("algebraic loop at block level through " + ", ".join(elements)
                             + " (not solved at block level yet)")
    index = {v: i for i, v in enumerate(loop)}
    sub = nx.DiGraph()
    sub.add_nodes_from(range(len(loop)))
    for v in loop:
        for s in deriver.defs[v].free_symbols:
            if s in index:
                sub.add_edge(index[s], index[v])
    tear: list[int] = []
    rest = sub.copy()
    while not nx.is_directed_acyclic_graph(rest):
        pick = max(rest.nodes, key=lambda n: (rest.in_degree(n) * rest.out_degree(n), -n))
        tear.append(pick)
        rest.remove_node(pick)
    tear_syms = [loop[i] for i in sorted(tear)]
    through: dict[sp.Symbol, sp.Expr] = {}
    for i in nx.lexicographical_topological_sort(rest):
        v = loop[i]
        through[v] = deriver.defs[v].xreplace(through)
    eqs = [v - deriver.defs[v].xreplace(through) for v in tear_syms]
    solution = _solve_linear(
        eqs, tear_syms,
        nonlinear="nonlinear algebraic loop through elements " + ", ".join(elements)
                  + " (variables " + ", ".join(map(str, loop)) + ")",
        singular="singular algebraic loop through elements " + ", ".join(elements))
    for v, sol in zip(tear_syms, solution):
        deriver.defs[v] = sp.factor_terms(sp.cancel(sol))
        deriver.owner[v] = (deriver.owner[v][0], deriver.owner[v][1], "loop")


def derive(graph: BondGraph, causality: CausalityResult | None = None) -> EquationSystem:
    """Validate, assign causality and derive the state equations of ``graph``."""
    if causality is None:
        graph.validate()
        causality = assign_causality(graph)
    d = _Deriver(graph, causality)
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
    d.defs = {v: drop_unit_floats(e) for v, e in d.defs.items()}
    d.derivatives = [(s, drop_unit_floats(e), n) for s, e, n in d.derivatives]

    order, loops = _order(d)
    for loop in loops:
        _solve_loop(d, loop)
    if loops:  # re-order with the solved definitions
        order, remaining = _order(d)
        assert not remaining

    state_syms = [s for b in d.states for s in b.symbols]
    # alias elimination: a definition that is a bare symbol is substituted into its users
    alias: dict[sp.Symbol, sp.Expr] = {}
    assignments: list[Assignment] = []
    for v in order:
        expr = d.defs[v].xreplace(alias) if alias else d.defs[v]
        same_kind = (v in d.lanes) == (isinstance(expr, sp.Symbol) and expr in d.lanes)
        if same_kind and (isinstance(expr, sp.Symbol) or (expr.is_number and v not in d.components)):
            alias[v] = expr
            continue
        element, kind, role = d.owner[v]
        assignments.append(Assignment(v, expr, element, kind, role))
    derivatives = [(s, e.xreplace(alias), n) for s, e, n in d.derivatives]

    # full substitution: every quantity as a function of states, parameters and time
    full: dict[sp.Symbol, sp.Expr] = dict(alias)
    for a in assignments:
        full[a.target] = a.expr.xreplace(full)
    full = {k: v.xreplace(full) if any(s in full for s in v.free_symbols) else v for k, v in full.items()}
    full_derivatives = {s: e.xreplace(full) for s, e, _ in derivatives}
    if d.lanes:
        lane_syms = set(d.lanes)
        full_derivatives = {s: block_simplify(e, lane_syms) for s, e in full_derivatives.items()}

    eliminated = causality.derivative
    if eliminated:
        assignments, derivatives, full_derivatives = _eliminate_dependent(
            d, assignments, derivatives, full_derivatives, full, state_syms)
        full.update({a.target: a.expr for a in assignments if a.role == "dependent"})

    # energy, power and outputs, all in terms of assigned symbols (or states)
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
    outputs = {name: drop_unit_floats((sp.sympify(expr) if not isinstance(expr, (list, tuple, sp.MatrixBase))
                                       else sp.Matrix(expr)).xreplace(d.placeholder_map).xreplace(alias))
               for name, expr in graph.outputs.items()}
    _check_atoms(graph, d, assignments, derivatives, energy + power_in + dissipation, outputs)
    return EquationSystem(
        name=graph.name, states=d.states, assignments=assignments, derivatives=derivatives,
        full_derivatives=full_derivatives, parameters=graph.parameters, matrices=graph.matrices,
        lanes=d.lanes, energy=energy, power_in=power_in, dissipation=dissipation, outputs=outputs,
        constraints=d.constraints, causality=causality, eliminated=eliminated,
        loops=[sorted({d.owner[v][0] for v in loop}) for loop in loops],
        element_kinds={el.name: el.kind for el in graph.elements}, components=d.components,
        tables=graph.tables, static_outputs=list(graph.static_outputs), signal_labels=d.labels)


def _check_atoms(graph, d, assignments, derivatives, element_exprs, outputs) -> None:
    """Every symbol left in the equations is a parameter, a matrix, time, a state or an assigned variable, and
    every function is one the printers know: a model's own sympy object (a Dummy, an undefined function, an
    IndexedBase) carries a name that would be pasted into code as it is."""
    known = ({p.symbol for p in graph.parameters.values()} | {m.symbol for m in graph.matrices.values()} | {t}
             | {s for b in d.states for s in b.symbols} | {a.target for a in assignments} | set(d.lanes))
    who = ([(a.expr, f"{a.kind} '{a.element}'") for a in assignments]
           + [(e, f"the state equation of '{n}'") for _, e, n in derivatives]
           + [(e, f"'{n}'") for n, e in element_exprs]
           + [(e, f"output '{n}'") for n, e in outputs.items()]
           + [(c.expr, "a parameter requirement") for c in d.constraints])
    for expr, user in who:
        expr = sp.sympify(expr)
        for f in expr.atoms(AppliedUndef):
            raise ModelError(f"{user} uses the undefined function '{f.func}': laws and outputs may use "
                             f"sympy's functions of parameters, states, signals and time only")
        for a in expr.atoms(sp.Indexed, sp.IndexedBase, sp.Idx, sp.MatrixSymbol):
            raise ModelError(f"{user} uses '{a}' ({type(a).__name__}), which the compiler cannot evaluate")
        for s in expr.free_symbols:
            if s not in known or type(s) is not sp.Symbol:
                what = ("an unknown state or signal placeholder" if placeholder_element(s) or placeholder_signal(s)
                        else f"a {type(s).__name__} that is no parameter, state or signal")
                raise ModelError(f"{user} uses '{s}', {what}")


def _eliminate_dependent(d, assignments, derivatives, full_derivatives, full, state_syms):
    """Expand Ddt(...) by the chain rule and solve the resulting linear system for the state derivatives."""
    if any(s in d.lanes for s in state_syms):
        raise CausalityError("derivative causality at block level (elements "
                             + ", ".join(d.c.derivative) + ") is not eliminated yet")
    xdot = {s: sp.Symbol(f"xdot_{s.name}", real=True) for s in state_syms}

    def expand(expr):
        return expr.replace(lambda e: isinstance(e, Ddt), lambda e: _chain_rule(e.args[0], xdot))

    lhs = [xdot[s] for s, _, _ in derivatives]
    eqs = [xdot[s] - expand(full_derivatives[s]) for s, _, _ in derivatives]
    which = "derivative causality of " + ", ".join(d.c.derivative)
    sol = [sp.simplify(s) for s in _solve_linear(
        eqs, lhs, nonlinear=which + " is not linear in the state derivatives",
        singular=which + " gives a singular system (the dependent storage has no independent state)")]
    solved = dict(zip(lhs, sol))
    new_derivs = [(s, solved[xdot[s]], n) for s, _, n in derivatives]
    new_full = {s: solved[xdot[s]] for s, _, _ in derivatives}
    kept, dependent = [], []
    for a in assignments:
        if a.expr.has(Ddt) or any(isinstance(x, sp.Symbol) and x in {b.target for b in dependent}
                                  for x in a.expr.free_symbols):
            expr = sp.simplify(expand(full[a.target]).xreplace(solved))
            dependent.append(Assignment(a.target, expr, a.element, a.kind, "dependent"))
        else:
            kept.append(a)
    _check_differentiable(d, [e for _, e, _ in new_derivs] + [a.expr for a in dependent])
    # state derivatives no longer reference dependent variables: they are explicit in states
    return kept + dependent, [(s, e, n) for s, e, n in new_derivs], new_full


#: What a time derivative may leave that is no function to evaluate: a step's derivative (a Dirac delta), an
#: undefined function's derivative, an unexpanded Ddt.
_NOT_A_FUNCTION = (sp.DiracDelta, sp.Derivative, sp.Subs, Ddt)


def _check_differentiable(d, exprs) -> None:
    """Storage in derivative causality takes the time derivative of what imposes its co-energy variable (an Se
    on a C: the C's flow is its capacitance times d/dt of the source's effort). Refuse, naming the storage
    and the sources, when that derivative is not a function (a step source's is a Dirac delta)."""
    if not any(sp.sympify(e).has(*_NOT_A_FUNCTION) for e in exprs):
        return
    storage = ", ".join(f"{d.g.element(n).kind} '{n}'" for n in d.c.derivative)
    culprits = []
    for el in d.g.elements:
        if isinstance(el, (Se, Sf)):
            law = el.law(d.g.bonds_of(el.name)[0].size)
            if any(sp.diff(x, t).has(*_NOT_A_FUNCTION) for x in law):
                culprits.append(f"{el.kind} '{el.name}' ({'effort' if isinstance(el, Se) else 'flow'} "
                                f"{law[0] if law.rows == 1 else list(law)})")
    sources = (" of " + ", ".join(culprits)) if culprits else ""
    raise CausalityError(f"{storage} in derivative causality needs the time derivative{sources}, which is not a "
                         f"function (a step's derivative is a Dirac delta); smooth the source or put a "
                         f"resistance between it and the storage")


def _chain_rule(expr: sp.Expr, xdot: dict[sp.Symbol, sp.Symbol]) -> sp.Expr:
    total = sp.diff(expr, t)
    for s in expr.free_symbols:
        if s in xdot:
            total += sp.diff(expr, s) * xdot[s]
    return total

