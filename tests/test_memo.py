"""The compile-time memos give what the plain sympy calls give: sympy_diff is sympy.diff, xreplace_memo is
xreplace, free_symbols_memo is free_symbols, the lazy full substitution is the eager one (same expressions, same
printed form)."""

from __future__ import annotations

import sympy as sp

from bondgraph.language.loader import load_model
from bondgraph.language.symbols import MatVec, block_simplify, free_symbols_memo, rebuild, xreplace_memo
from bondgraph.passes.jacobian import Memo, sympy_diff

from .conftest import MODELS

x, y, z = sp.symbols("x y z", real=True)
a, b = sp.symbols("a b")


def _same(got, want):
    assert got == want and sp.srepr(got) == sp.srepr(want)


def test_sympy_diff_is_sympy_diff():
    d = sp.sqrt(x ** 2 + y ** 2 + z ** 2)
    exprs = [
        3 * (x + y) * z, 2.5 * (x - 1) ** 1.5 * (y + 2), (x + y) ** sp.Rational(-1, 2) * (x - z), x ** y * z,
        sp.Max(x / d - a, 0) * sp.Min(y, 2 * x), sp.Max(0, x) ** 1.5 * sp.Heaviside(x, 0),
        sp.sqrt((a - x / d) ** 2 + (b - y / d) ** 2 + sp.Float(1e-30)) * sp.Max(d - 1, -y), sp.exp(x * y) / d,
        MatVec(sp.Symbol("A"), x * y + 2 * (x - y)) * x,
    ]
    memo = Memo()  # one memo across all of them, as the derivative program keeps it
    for expr in exprs:
        for s in (x, y, z, a):
            _same(sympy_diff(expr, s, memo), sp.diff(expr, s))


def test_xreplace_memo_is_xreplace():
    rule = {x: y + 1, a: sp.Max(y, z)}
    memo: dict = {}
    for expr in [sp.Max(x ** 2, a) + x, sp.Heaviside(x - a) * sp.sqrt(x), sp.Max(x ** 2, a) * z, a]:
        _same(xreplace_memo(expr, rule, memo), expr.xreplace(rule))


def test_free_symbols_memo_is_free_symbols():
    f = sp.Function("f")
    exprs = [sp.Max(x / (y + 1), 0) * z + a, sp.Derivative(f(x), x) * y, sp.Lambda(x, x + y)(z) + b,
             sp.Integral(x * y, (x, 0, 1)), sp.Piecewise((x, y > 0), (a, True)), MatVec(sp.Symbol("A"), x * b), x]
    memo: dict = {}
    for expr in exprs:
        assert free_symbols_memo(expr, memo) == expr.free_symbols


def test_a_rebuilt_max_is_the_evaluated_one_in_value():
    """rebuild keeps a Max or Min of distinct arguments, at most one a number, as it is (sympy would compare
    every pair); numbers only, or a Max inside, are evaluated as sympy evaluates them."""
    kept = rebuild(sp.Max, [x - a, sp.S.Zero])
    assert isinstance(kept, sp.Max) and set(kept.args) == {x - a, sp.S.Zero}
    for values in ({x: 2.0, a: 0.5}, {x: -1.0, a: 0.5}):
        assert kept.subs(values) == sp.Max(x - a, 0).subs(values)
    assert rebuild(sp.Max, [sp.Integer(1), sp.Integer(3)]) == 3
    assert rebuild(sp.Min, [x, sp.Min(x, z)]) == sp.Min(x, z)


def test_lazy_substitution_is_the_eager_one():
    from bondgraph.passes import derive

    for name in ("quarter_car", "chain", "soft_block"):
        system = derive(load_model(MODELS / f"{name}.py").graph)
        full = {}
        for assignment in system.assignments:
            full[assignment.target] = assignment.expr.xreplace(full)
        lanes = set(system.lanes)
        for s, expr, _ in system.derivatives:
            want = expr.xreplace(full)
            _same(system.full_derivatives[s], block_simplify(want, lanes) if lanes else want)
