"""Exact Jacobian of the state equations, symbolic for scalar states and block-level for lanes.

For scalar states the Jacobian is a sparse set of sympy entries. For lane states (block-level vectors) the
derivative of a lane expression with respect to a lane state is a linear *operator*: element-wise parts give
diagonal operators, ``MatVec(A, h)`` gives ``A`` composed with the derivative of ``h``. The operator IR below is
tiny on purpose: diagonal, numeric matrix and its inverse, column, row, composition and sum, which print
directly as scipy.sparse code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import sympy as sp

from .system import EquationSystem
from ..language.errors import ModelError
from ..language.limits import SYMBOLIC_JACOBIAN_MAX_OPS
from ..language.symbols import Broadcast, LaneSum, MatVec, Solve, free_symbols_memo, t, xreplace_memo


class Op:
    """A linear operator between two lanes. Each node knows its sympy expressions (``exprs``, and
    ``rebuild`` with new ones in the same order) and its shape where a numeric matrix fixes it."""

    def is_constant(self, states: set, memo: dict | None = None) -> bool:
        return not (self.free_symbols(memo) & (states | {t}))

    def free_symbols(self, memo: dict | None = None) -> set:
        """The free symbols of its expressions (``memo``: subexpression -> its free symbols, kept by the caller)."""
        memo = {} if memo is None else memo
        out: set = set()
        for expr in self.exprs():
            out |= free_symbols_memo(sp.sympify(expr), memo)
        return out

    def exprs(self) -> list[sp.Expr]:
        """The sympy expressions inside, in a fixed order."""
        return []

    def rebuild(self, feed) -> "Op":
        """This operator with its expressions replaced, in ``exprs`` order, by the next items of ``feed``."""
        return self

    def shape(self, shapes: dict) -> tuple[int, int] | None:
        """(rows, cols) when a numeric matrix in it fixes them (``shapes``: matrix name -> shape), else None."""
        return None


class _OfExpr(Op):
    """An operator given by one sympy expression ``d``."""

    def exprs(self) -> list[sp.Expr]:
        return [self.d]

    def rebuild(self, feed) -> Op:
        return type(self)(next(feed))


class _OfMatrix(Op):
    """An operator given by a named numeric matrix ``name``: no expressions, its shape the matrix's."""

    def shape(self, shapes: dict) -> tuple[int, int] | None:
        return shapes.get(self.name.name)


@dataclass(frozen=True)
class Diag(_OfExpr):
    """Element-wise multiplication by ``d`` (a scalar or a lane expression)."""

    d: sp.Expr


@dataclass(frozen=True)
class Col(_OfExpr):
    """A column (lane x 1): the derivative of a lane expression with respect to a scalar state."""

    d: sp.Expr


@dataclass(frozen=True)
class Mat(_OfMatrix):
    """A named numeric matrix."""

    name: sp.Symbol


@dataclass(frozen=True)
class InvMat(_OfMatrix):
    """The inverse of a named numeric matrix (dense when materialised: see CompiledModel._inverse)."""

    name: sp.Symbol


@dataclass(frozen=True)
class Row(Op):
    """ones^T op (1 x lane): the derivative of a lane sum with respect to a lane state."""

    op: Op

    def exprs(self) -> list[sp.Expr]:
        return self.op.exprs()

    def rebuild(self, feed) -> Op:
        return Row(self.op.rebuild(feed))


@dataclass(frozen=True)
class Compose(Op):
    """``left @ right``."""

    left: Op
    right: Op

    def exprs(self) -> list[sp.Expr]:
        return self.left.exprs() + self.right.exprs()

    def rebuild(self, feed) -> Op:
        left = self.left.rebuild(feed)
        return Compose(left, self.right.rebuild(feed))

    def shape(self, shapes: dict) -> tuple[int, int] | None:
        left, right = self.left.shape(shapes), self.right.shape(shapes)
        return (left[0], right[1]) if left and right else None

    def inner(self, shapes: dict, rows: int, cols: int) -> int:
        """The size between left and right, for a product of ``rows`` x ``cols``."""
        left, right = self.left.shape(shapes), self.right.shape(shapes)
        return left[1] if left else (right[0] if right else cols)


@dataclass(frozen=True)
class SumOp(Op):
    terms: tuple[Op, ...]

    def exprs(self) -> list[sp.Expr]:
        return [e for term in self.terms for e in term.exprs()]

    def rebuild(self, feed) -> Op:
        return SumOp(tuple(term.rebuild(feed) for term in self.terms))

    def shape(self, shapes: dict) -> tuple[int, int] | None:
        return next((s for s in (term.shape(shapes) for term in self.terms) if s), None)


def compose(left: Op | None, right: Op | None) -> Op | None:
    """``left @ right``, with diagonal factors multiplied together and identities left out."""
    if left is None or right is None:
        return None
    if isinstance(left, Diag) and isinstance(right, Diag):
        return _diag(left.d * right.d)
    if isinstance(left, Diag) and isinstance(right, Compose) and isinstance(right.left, Diag):
        return compose(_diag(left.d * right.left.d), right.right)
    if isinstance(left, Diag) and left.d == 1:
        return right
    if isinstance(right, Diag) and right.d == 1:
        return left
    return Compose(left, right)


def add(ops: list[Op | None]) -> Op | None:
    terms = [op for op in ops if op is not None]
    if not terms:
        return None
    diags = [op for op in terms if isinstance(op, Diag)]
    others = [op for op in terms if not isinstance(op, Diag)]
    if len(diags) > 1:
        merged = _diag(sp.Add(*[op.d for op in diags]))
        diags = [merged] if merged is not None else []
    terms = diags + others
    if not terms:
        return None
    return terms[0] if len(terms) == 1 else SumOp(tuple(terms))


def _diag(d: sp.Expr) -> Diag | None:
    d = sp.sympify(d)
    return None if d == 0 else Diag(d)


class Memo:
    """What the derivatives of one system share: each (subexpression, symbol) is differentiated once (by
    ``fast_diff`` and by ``sympy_diff``, which differ in form) and each subexpression's free symbols are found
    once; each lane node has one stand-in symbol, so that sympy's cache serves a step or maximum that several
    assignments share, and putting the nodes back rebuilds each subexpression once."""

    def __init__(self):
        self.derivatives: dict = {}
        self.sympy_forms: dict = {}
        self.free: dict = {}
        self.stand_in: dict = {}  # lane node -> its stand-in
        self.node: dict = {}  # stand-in -> its lane node
        self.restored: dict = {}

    def free_symbols(self, expr) -> frozenset:
        return free_symbols_memo(expr, self.free)

    def stand_ins(self, nodes) -> dict:
        for n in nodes:
            if n not in self.stand_in:
                self.stand_in[n] = sp.Dummy(f"m{len(self.stand_in)}")
                self.node[self.stand_in[n]] = n
        return {n: self.stand_in[n] for n in nodes}

    def restore(self, expr):
        """``expr`` with the lane nodes in place of their stand-ins."""
        return xreplace_memo(expr, self.node, self.restored)


def fast_diff(expr: sp.Expr, s: sp.Symbol, memo: Memo | None = None) -> sp.Expr:
    """d expr / d s by the sum, product and power rules, falling back to sympy for functions.

    Exact, like ``sympy.diff``, but it skips sympy's Derivative machinery and assumption queries, which
    dominate compile time for the thousands of small entries of a large Jacobian. The derivative of a step
    (a switch in a law) is taken as zero: it is a Dirac delta only on the switching surface, where the
    Jacobian is not defined anyway."""
    return _no_delta(_fast_diff(expr, s, memo or Memo()))


def _no_delta(expr: sp.Expr) -> sp.Expr:
    if expr.has(sp.DiracDelta):
        return expr.replace(lambda e: isinstance(e, sp.DiracDelta), lambda e: sp.S.Zero)
    return expr


def _memoised(table: dict, rule, expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    """d expr / ds by ``rule``, each distinct (subexpression, symbol) once (kept in ``table``)."""
    if expr is s:
        return sp.S.One
    if s not in memo.free_symbols(expr):
        return sp.S.Zero
    key = (expr, s)
    if key not in table:
        table[key] = rule(expr, s, memo)
    return table[key]


def _fast_diff(expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    return _memoised(memo.derivatives, _derivative, expr, s, memo)


def _derivative(expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    if isinstance(expr, sp.Add):
        return sp.Add(*[_fast_diff(a, s, memo) for a in expr.args])
    if isinstance(expr, sp.Mul):
        args = expr.args
        terms = []
        for i, a in enumerate(args):
            if s in memo.free_symbols(a):
                terms.append(sp.Mul(*args[:i], _fast_diff(a, s, memo), *args[i + 1:]))
        return sp.Add(*terms)
    if isinstance(expr, sp.Pow) and s not in memo.free_symbols(expr.exp):
        base, exp = expr.args
        return exp * base ** (exp - 1) * _fast_diff(base, s, memo)
    if isinstance(expr, (sp.Max, sp.Min)) and len(expr.args) == 2:
        return _switch_derivative(expr, s, memo)
    return sp.diff(expr, s)


def sympy_diff(expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    """``sympy.diff(expr, s)``, the same expression, but each distinct (subexpression, symbol) differentiated
    once: sums, products and powers by sympy's own rules in sympy's own form, a Max or Min as
    :func:`_switch_derivative`, anything else by sympy."""
    return _memoised(memo.sympy_forms, _sympy_form, expr, s, memo)


def _sympy_form(expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    if isinstance(expr, sp.Add):
        return sp.Add(*[sympy_diff(a, s, memo) for a in expr.args])
    if isinstance(expr, sp.Mul):  # the general Leibniz rule for one derivative; zero terms left out
        args = expr.args
        return sp.Add(*[sp.Mul(*args[:i], sympy_diff(a, s, memo), *args[i + 1:])
                        for i, a in enumerate(args) if s in memo.free_symbols(a)])
    if isinstance(expr, sp.Pow) and s not in memo.free_symbols(expr.exp):
        return expr * (sympy_diff(expr.base, s, memo) * expr.exp / expr.base)  # b^e (db e / b)
    if isinstance(expr, (sp.Max, sp.Min)) and len(expr.args) == 2:
        return _switch_derivative(expr, s, memo)
    return sp.diff(expr, s)


def _switch_derivative(expr: sp.Expr, s: sp.Symbol, memo: Memo) -> sp.Expr:
    """d Max(a, b) = H(a - b) da + H(b - a) db, the steps swapped for Min, as sympy differentiates it, but
    each step made on the lane nodes rather than their stand-ins: sympy evaluates a step once per distinct
    argument (slowly when it is large), and the scalar derivatives need the same steps of the nodes."""
    terms = []
    for this, other in (expr.args, expr.args[::-1]):
        d = sympy_diff(this, s, memo)
        if d.is_zero:
            continue
        step = this - other if isinstance(expr, sp.Max) else other - this
        terms.append(_step(memo.restore(step)) * d)
    return sp.Add(*terms)


def _step(arg: sp.Expr) -> sp.Expr:
    """sp.Heaviside(arg), less sympy's check that ``arg`` is real: that check splits the argument into real and
    imaginary parts (seconds for a contact law's large argument) and can only raise, so the step is the same."""
    if arg.is_extended_negative:
        return sp.S.Zero
    if arg.is_extended_positive:
        return sp.S.One
    if arg.is_zero:
        return sp.S.Half
    if arg is sp.S.NaN:
        return sp.S.NaN
    return sp.Heaviside(arg, evaluate=False)


def lane_derivative(expr: sp.Expr, s: sp.Symbol, row_lane: bool = True, memo: Memo | None = None) -> Op | None:
    """d expr / d s for a lane state ``s``: an operator (lane x lane, or 1 x lane when ``expr`` is a scalar
    that depends on s through lane sums), or None when zero. A lane sum inside a lane expression would make a
    dense block and is reported. ``memo`` is what the derivatives of one system share."""
    memo = memo or Memo()
    if s not in memo.free_symbols(expr):
        return None
    nodes = sorted({n for n in expr.atoms(MatVec, Solve, LaneSum, Broadcast) if s in memo.free_symbols(n)},
                   key=sp.default_sort_key)
    # keep only outermost nodes (inner ones are reached through recursion)
    outer = [n for n in nodes if not any(m != n and m.has(n) for m in nodes)]
    stand_in = memo.stand_ins(outer)
    flat = xreplace_memo(expr, stand_in, {})  # sympy's xreplace would evaluate every Max and Min anew
    terms: list[Op | None] = [_diag(memo.restore(fast_diff(flat, s, memo)))]
    for node, dummy in stand_in.items():
        outer_factor = _diag(memo.restore(fast_diff(flat, dummy, memo)))
        if outer_factor is None:
            continue
        if isinstance(node, MatVec):
            inner = compose(Mat(node.args[0]), lane_derivative(node.args[1], s, memo=memo))
        elif isinstance(node, Solve):
            inner = compose(InvMat(node.args[0]), lane_derivative(node.args[1], s, memo=memo))
        elif isinstance(node, LaneSum) and not row_lane:
            inner = Row(lane_derivative(node.args[0], s, memo=memo))  # scalar row, lane column
        else:
            raise ModelError(f"exact Jacobian through {type(node).__name__} is not supported yet "
                             f"(in d/d{s} of {node})")
        terms.append(compose(outer_factor, inner))
    return add(terms)


def scalar_derivative(expr: sp.Expr, s: sp.Symbol, memo: Memo | None = None) -> Op | None:
    """d expr / d s for a lane expression and a scalar state: a column."""
    d = _no_delta(sympy_diff(expr, s, memo or Memo()))
    return None if d == 0 else Col(d)


@dataclass
class JacobianSpec:
    """Scalar entries (row, col) -> expr for scalar states; lane blocks (row state, col state) -> Op."""

    entries: dict[tuple[int, int], sp.Expr]
    blocks: dict[tuple[int, int], Op]  # keys index ``system.state_symbols``


def jacobian(system: EquationSystem) -> JacobianSpec:
    """Exact Jacobian of ``system.full_derivatives``."""
    syms = system.state_symbols
    lanes = system.lanes
    index = {s: i for i, s in enumerate(syms)}
    entries: dict[tuple[int, int], sp.Expr] = {}
    blocks: dict[tuple[int, int], Op] = {}
    offsets = system.offsets
    memo = Memo()
    for s_row in syms:
        expr = system.full_derivatives[s_row]
        row_lane = s_row in lanes
        for s_col in sorted((s for s in expr.free_symbols if s in index), key=lambda s: index[s]):
            col_lane = s_col in lanes
            if not row_lane and not col_lane:
                value = fast_diff(expr, s_col, memo)
                if value != 0:
                    entries[(offsets[s_row], offsets[s_col])] = value
            else:
                op = (scalar_derivative(expr, s_col, memo) if not col_lane
                      else lane_derivative(expr, s_col, row_lane=row_lane, memo=memo))
                if op is not None:
                    blocks[(index[s_row], index[s_col])] = op
    return JacobianSpec(entries, blocks)



class Term(NamedTuple):
    """One term of a statement: ``partial`` (an Op, or a sympy scalar that scales) applied to ``source`` (a
    statement's name, or None for the state itself), whose value has ``inner`` lanes."""

    partial: object
    source: str | None
    inner: int


class Statement(NamedTuple):
    """``name = sum of terms``: the derivative of one variable (``rows`` lanes) by one state (``cols`` lanes)."""

    name: str
    terms: list[Term]
    rows: int
    cols: int


@dataclass
class DerivativeProgram:
    """The Jacobian as a forward-mode program over the causal assignments.

    Each statement ``name = sum(partial @ source)`` is the derivative of one intermediate variable (or state
    rate) with respect to one state, built from the small local partials of its own assignment and the
    derivatives of the variables it reads. Nothing is substituted, so the program grows with the number of
    assignments, not with the size of the substituted expressions (contact geometry, say)."""

    statements: list[Statement]
    blocks: dict[tuple[int, int], str]  # (row state index, col state index) -> statement name
    #: every assigned variable's statements: variable -> {state: statement name}
    variables: dict[sp.Symbol, dict[sp.Symbol, str]] = field(default_factory=dict)


def derivative_program(system: EquationSystem) -> DerivativeProgram:
    """Forward-mode derivative program of ``system`` (see :class:`DerivativeProgram`)."""
    states = system.state_symbols
    state_set = set(states)
    lanes = system.lanes
    index = {s: i for i, s in enumerate(states)}
    derivs: dict[sp.Symbol, dict[sp.Symbol, str]] = {}
    statements: list[Statement] = []
    memo = Memo()

    def width(sym) -> int:
        return lanes.get(sym, 1)

    def partial(expr, a, row_lane):
        if not row_lane and a not in lanes:
            d = fast_diff(expr, a, memo)
            return None if d == 0 else d
        if a not in lanes:
            return scalar_derivative(expr, a, memo)
        return lane_derivative(expr, a, row_lane=row_lane, memo=memo)

    def process(expr, row_sym) -> dict[sp.Symbol, str]:
        row_lane = row_sym in lanes
        terms: dict[sp.Symbol, list] = {}
        reads = sorted((a for a in expr.free_symbols if a in derivs or a in state_set), key=lambda a: a.name)
        for a in reads:
            p = partial(expr, a, row_lane)
            if p is None:
                continue
            if a in state_set:
                terms.setdefault(a, []).append(Term(p, None, width(a)))
            for x, source in derivs.get(a, {}).items():
                terms.setdefault(x, []).append(Term(p, source, width(a)))
        out = {}
        for x in sorted(terms, key=lambda s: index[s]):
            name = f"_d{len(statements)}"
            statements.append(Statement(name, terms[x], width(row_sym), width(x)))
            out[x] = name
        return out

    for a in system.assignments:
        derivs[a.target] = process(a.expr, a.target)
    blocks = {}
    for s, expr, _ in system.derivatives:
        for x, name in process(expr, s).items():
            blocks[(index[s], index[x])] = name
    return _fold_scalings(DerivativeProgram(statements, blocks, derivs), set(lanes))


def _fold_scalings(program: DerivativeProgram, lanes: set) -> DerivativeProgram:
    """The program with its identities folded out: a partial that is a scalar times the identity scales its
    source instead (``c*_d3``, not ``(c*I) @ _d3``), and a statement that only copies another (``1*_d3``) or
    negates a negation is dropped, its readers reading the original."""
    same: dict[str, str] = {}  # dropped statement -> the statement that has its value
    negated: dict[str, str] = {}  # statement -> the statement it is minus
    scales: dict = {}  # partial -> its scale: a program has few distinct partials
    statements = []
    for name, terms, rows, cols in program.statements:
        folded = []
        for partial, source, inner in terms:
            if source is not None:
                source = same.get(source, source)
                if rows == inner and partial not in scales:
                    scales[partial] = _scale_of(partial, lanes)
                scale = scales[partial] if rows == inner else None
                partial = partial if scale is None else scale
            folded.append(Term(partial, source, inner))
        if len(folded) == 1 and folded[0].source is not None and isinstance(folded[0].partial, sp.Basic):
            scale, source, _ = folded[0]
            if _is_number(scale, 1.0):
                same[name] = source
                continue
            if _is_number(scale, -1.0):
                if source in negated:
                    same[name] = negated[source]
                    continue
                negated[name] = source
        statements.append(Statement(name, folded, rows, cols))
    blocks = {key: same.get(name, name) for key, name in program.blocks.items()}
    variables = {v: {x: same.get(name, name) for x, name in by_state.items()}
                 for v, by_state in program.variables.items()}
    return DerivativeProgram(statements, blocks, variables)


def _scale_of(partial, lanes: set) -> sp.Expr | None:
    """``c`` when ``partial`` is the scalar ``c`` or ``c`` times the identity (a diagonal with no lane in
    it), else None."""
    if isinstance(partial, sp.Basic):
        return partial
    if (isinstance(partial, Diag) and not (partial.d.free_symbols & lanes)
            and not partial.d.has(MatVec, Solve, Broadcast)):
        return partial.d
    return None


def _is_number(expr: sp.Expr, value: float) -> bool:
    return bool(expr.is_Number) and float(expr) == value


def is_large(system: EquationSystem, limit: int = SYMBOLIC_JACOBIAN_MAX_OPS) -> bool:
    """Whether the substituted equations are too large to differentiate directly (use the program). Their
    operations are counted from the equation that reads the fewest assignments up, and only until the count
    passes ``limit``: substituting the largest equations of a large model is slow, and the program needs none."""
    reads = _assignments_read(system)
    total = 0
    for s in sorted(system.full_derivatives, key=lambda s: reads.get(s, 0)):
        total += sp.count_ops(system.full_derivatives[s])
        if total > limit:
            return True
    return False


def _assignments_read(system: EquationSystem) -> dict[sp.Symbol, int]:
    """How many assignments each state's derivative reads, directly or through other assignments."""
    targets = {a.target for a in system.assignments}
    reads: dict[sp.Symbol, set] = {}

    def closure(expr) -> set:
        direct = {s for s in expr.free_symbols if s in targets}
        return direct.union(*(reads.get(s, ()) for s in direct))

    for a in system.assignments:  # in causal order: each reads only earlier targets
        reads[a.target] = closure(a.expr)
    return {s: len(closure(e)) for s, e, _ in system.derivatives}
