"""The symbols of the equations: time, placeholders for states and bond signals, and the lane operators.

A symbol in the equations stands either for a number or, when it belongs to a *lane* (a vector bond kept at
block level, or one component of an array of components), for a numpy array of that lane's length. Element-wise
arithmetic is the same for both, so one sympy expression serves a scalar and a whole array. What goes between
lanes and scalars is an opaque sympy function, so that no numeric matrix ever becomes a sympy Matrix of
numbers:

* ``MatVec(A, x)``: the product of the numeric matrix named ``A`` with the lane expression ``x``;
* ``Solve(A, x)``: ``A^{-1} x``, with ``A`` factorised once;
* ``LaneSum(x)``, ``LaneMax(x)``, ``LaneMin(x)``: a scalar from a lane (energies, powers, outputs);
* ``Broadcast(s, n)``: a scalar spread over a lane of ``n`` entries.
"""

from __future__ import annotations

import sympy as sp

#: Simulation time.
t = sp.Symbol("t", real=True)


class MatVec(sp.Function):
    """``A @ x`` for a numeric matrix ``A`` (a Symbol naming it) and a lane expression ``x``."""

    nargs = 2

    @classmethod
    def eval(cls, matrix, x):
        if x == 0:
            return sp.S.Zero  # A 0 = 0 (a source with zero components)

    def _eval_derivative(self, s):  # d/ds (A x) = A dx/ds for an element-wise parameter s
        return MatVec(self.args[0], sp.diff(self.args[1], s))


class LaneSum(sp.Function):
    """Sum of the entries of a lane expression: a scalar."""

    nargs = 1

    def _eval_derivative(self, s):  # valid for a scalar s (the same in every entry)
        return LaneSum(sp.diff(self.args[0], s))


class LaneMax(sp.Function):
    """Largest entry of a lane expression: a scalar, for outputs (it has no derivative for the Jacobian)."""

    nargs = 1


class LaneMin(sp.Function):
    """Smallest entry of a lane expression: a scalar, for outputs."""

    nargs = 1


class Broadcast(sp.Function):
    """A scalar expression spread over a lane of ``n`` entries (a scalar bond feeding an array)."""

    nargs = 2

    def _eval_derivative(self, s):
        return Broadcast(sp.diff(self.args[0], s), self.args[1])


class Solve(sp.Function):
    """``A^{-1} x`` with a factorisation of the numeric matrix named ``A`` cached once."""

    nargs = 2

    @classmethod
    def eval(cls, matrix, x):
        if x == 0:
            return sp.S.Zero


_CODES = {"%": "%25", "(": "%28", ")": "%29", "[": "%5B", "]": "%5D", "<": "%3C", ">": "%3E"}


def _encode(name: str) -> str:
    """A name inside a placeholder's symbol name, with the brackets that delimit it percent-encoded."""
    return "".join(_CODES.get(ch, ch) for ch in str(name))


def _decode(text: str) -> str:
    for ch, code in reversed(list(_CODES.items())):  # "%25" last, so that "%2528" reads back as "%28"
        text = text.replace(code, ch)
    return text


def state(element: str, size: int | None = None):
    """Placeholder for the state of storage element ``element`` (its q or p), for modulated laws.

    ``size`` gives a vector state's length; the placeholder is then a column Matrix. The equations layer
    replaces placeholders by the actual state (or, for a storage element in derivative causality, by the
    expression of the independent states that determines it)."""
    if size is None:
        return sp.Symbol(f"state({_encode(element)})", real=True)
    return sp.Matrix([sp.Symbol(f"state({_encode(element)})[{i}]", real=True) for i in range(size)])


def placeholder_element(sym: sp.Symbol) -> tuple[str, int | None] | None:
    """Inverse of :func:`state`: (element name, component) of a placeholder symbol, or None."""
    name = sym.name
    if not name.startswith("state(") or ")" not in name:
        return None
    element, _, rest = name[len("state("):].partition(")")
    if rest.startswith("[") and rest.endswith("]"):
        return _decode(element), int(rest[1:-1])
    return _decode(element), None


def effort(bond: str, size: int | None = None):
    """Placeholder for the effort on the bond named ``bond``, for outputs (e.g. a contact force)."""
    return _signal("effort", bond, size)


def flow(bond: str, size: int | None = None):
    """Placeholder for the flow on the bond named ``bond``, for outputs (e.g. a sliding velocity)."""
    return _signal("flow", bond, size)


def _signal(kind: str, bond: str, size: int | None):
    if size is None:
        return sp.Symbol(f"{kind}<{_encode(bond)}>", real=True)
    return sp.Matrix([sp.Symbol(f"{kind}<{_encode(bond)}>[{i}]", real=True) for i in range(size)])


def placeholder_signal(sym: sp.Symbol) -> tuple[str, str, int | None] | None:
    """Inverse of :func:`effort` and :func:`flow`: (kind, bond name, component) of a placeholder, or None."""
    for kind in ("effort", "flow"):
        head = kind + "<"
        if sym.name.startswith(head) and ">" in sym.name:
            bond, _, rest = sym.name[len(head):].rpartition(">")
            return kind, _decode(bond), int(rest[1:-1]) if rest.startswith("[") else None
    return None


def step(t0=0) -> sp.Expr:
    """Unit step at ``t0`` (1 for t >= t0)."""
    return sp.Heaviside(t - t0, 1)


def drop_unit_floats(expr):
    """``expr`` with its factors 1.0 left out and its factors -1.0 made signs (a model's gain of 1.0 makes
    ``1.0*x``): exact, since multiplying by 1.0 or -1.0 rounds nothing. A matrix is folded entry by entry."""
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(drop_unit_floats)

    def unit(e) -> bool:
        return isinstance(e, sp.Mul) and isinstance(e.args[0], sp.Float) and abs(float(e.args[0])) == 1.0

    def fold(e):
        rest = sp.Mul(*e.args[1:])
        return -rest if float(e.args[0]) < 0 else rest

    return expr.replace(unit, fold) if expr.has(sp.Float) else expr


def block_simplify(expr: sp.Expr, lanes: set, memo: dict | None = None) -> sp.Expr:
    """Pull scalar factors out of ``MatVec``/``Solve`` and cancel ``MatVec(A, Solve(A, x)) = x``.

    This keeps products such as ``alpha * M * M^{-1} p`` from turning into a dense Jacobian. ``memo`` (a dict
    kept across calls with the same ``lanes``) rebuilds each distinct subexpression once: the substituted
    equations share large subtrees, and rebuilding a ``Max`` of them is slow."""
    memo = {} if memo is None else memo

    def is_scalar(e) -> bool:
        return not (e.free_symbols & lanes) and not e.has(MatVec, Solve, LaneSum, Broadcast)

    def split(arg):
        factors = sp.Mul.make_args(arg)
        scalars = [f for f in factors if is_scalar(f)]
        rest = [f for f in factors if not is_scalar(f)]
        return sp.Mul(*scalars), sp.Mul(*rest)

    def walk(e):
        if e.is_Atom:
            return e
        if e not in memo:
            memo[e] = rebuild(e)
        return memo[e]

    def rebuild(e):
        args = [walk(a) for a in e.args]
        if isinstance(e, (MatVec, Solve)):
            op, arg = args
            scale, rest = split(arg)
            if isinstance(e, MatVec) and isinstance(rest, Solve) and rest.args[0] == op:
                return scale * rest.args[1]
            return scale * e.func(op, rest)
        return e.func(*args) if args != list(e.args) else e

    return walk(expr)


def free_symbols_memo(expr: sp.Basic, memo: dict) -> frozenset:
    """``expr.free_symbols``, each distinct subexpression's found once (kept in ``memo``): sympy finds them
    afresh on every call, which for the many partials of a large Jacobian costs seconds."""
    found = memo.get(expr)
    if found is None:
        if expr.args and type(expr).free_symbols is sp.Basic.free_symbols:  # the union over the arguments
            found = frozenset().union(*(free_symbols_memo(a, memo) for a in expr.args))
        else:  # a symbol, or a node with symbols of its own or bound ones (Derivative, Lambda, ...)
            found = frozenset(expr.free_symbols)
        memo[expr] = found
    return found


def xreplace_memo(expr: sp.Basic, rule, memo: dict) -> sp.Basic:
    """``expr.xreplace(rule)``, each distinct subexpression rebuilt once: ``memo`` is kept across calls for as
    long as no subexpression it has seen gains a replacement (``rule`` may grow by keys new to them)."""
    return _xreplace(expr, rule, memo)[0]


def _xreplace(expr, rule, memo):
    """(result, whether anything was replaced), as sympy's own ``_xreplace`` gives them."""
    if expr in rule:
        return rule[expr], True
    if not expr.args:
        return expr, False
    if expr not in memo:
        args, changed = [], False
        for a in expr.args:
            value, hit = _xreplace(a, rule, memo)
            args.append(value)
            changed |= hit
        memo[expr] = (rebuild(expr.func, args), True) if changed else (expr, False)
    return memo[expr]


def rebuild(func, args):
    """``func(*args)``, except that a Max or Min of distinct expressions, at most one a number and none itself a
    Max or Min, is kept as it is: sympy's evaluation compares every pair of its arguments (seconds for a
    contact law), and would only drop an argument that another dominates everywhere."""
    if func in (sp.Max, sp.Min) and len(args) == len(set(args)) > 1 and sum(a.is_number for a in args) <= 1 \
            and not any(isinstance(a, (sp.Max, sp.Min)) for a in args):
        return func(*args, evaluate=False)
    return func(*args)

