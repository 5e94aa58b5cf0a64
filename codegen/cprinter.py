"""sympy's C99 printer for the C backend: one expression, evaluated for one lane entry ``i`` or once.

Every model variable is printed as ``b_<identifier>`` (the identifiers the equations layer chose): a prefix
that no C keyword, libm function or name of the backend's own (``bg_...``) has, so no model can shadow one.
A symbol over lanes prints as ``b_<identifier>[i]``; the kernel binds each to its array.
"""

from __future__ import annotations

import re

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.codeprinter import PrintMethodNotImplementedError

from bondgraph.language.errors import ModelError
from bondgraph.language.names import escape
from bondgraph.language.symbols import Broadcast, LaneMax, LaneMin, LaneSum, MatVec, Solve

from .optimize import Full


class NoNewtonInC(ModelError):
    """The model has a Newton solve (a nonlinear loop), which the C backend does not have: the numpy module
    computes it (a driver that picks the C kernel when it can falls back to numpy on this)."""

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
PREFIX = "b_"


def c_name(symbol: sp.Symbol) -> str:
    """The C identifier of a model variable."""
    if not _IDENTIFIER.fullmatch(symbol.name):
        raise ModelError(f"'{escape(symbol.name)}' is not resolved to a variable of the model")
    return PREFIX + symbol.name


class CPrinter(C99CodePrinter):
    """C99 with libm; ``lanes``: the symbols that are arrays (printed indexed by ``i``)."""

    def __init__(self, lanes: set):
        super().__init__({"strict": True})
        self.lanes = lanes

    def doprint(self, expr, assign_to=None):
        try:
            return super().doprint(expr, assign_to)
        except PrintMethodNotImplementedError as exc:
            raise ModelError(f"the C backend cannot print {escape(exc)}") from None

    def _print_Symbol(self, expr):
        if expr.name == "t":
            return "t"
        name = c_name(expr)
        return f"{name}[i]" if expr in self.lanes else name

    def _print_Float(self, expr):
        value = float(expr)
        if value != value or value in (float("inf"), float("-inf")):
            return {True: "INFINITY", False: "(-INFINITY)"}[value > 0] if value == value else "NAN"
        return repr(value)

    def _print_NumberSymbol(self, expr):
        return repr(float(expr))  # pi, E: strict C99 has no M_PI

    _print_Pi = _print_Exp1 = _print_EulerGamma = _print_GoldenRatio = _print_NumberSymbol

    def _print_Rational(self, expr):
        return f"{expr.p}.0/{expr.q}.0" if expr.q != 1 else f"{expr.p}.0"

    def _print_Integer(self, expr):
        return f"{int(expr)}.0"

    def _print_Pow(self, expr):
        base, exp = expr.base, expr.exp
        if exp.is_Integer and 2 <= abs(int(exp)) <= 3:
            b = self.parenthesize(base, 100)
            prod = "*".join([b] * abs(int(exp)))
            return f"({prod})" if exp > 0 else f"(1.0/({prod}))"
        if exp == -1:
            return f"(1.0/{self.parenthesize(base, 100)})"
        if exp == sp.Rational(1, 2):
            return f"sqrt({self._print(base)})"
        if exp == -sp.Rational(1, 2):
            return f"(1.0/sqrt({self._print(base)}))"
        twice = 2 * float(exp) if (exp.is_Rational or exp.is_Float) and exp.is_finite else 0.0
        if twice == int(twice) and int(twice) % 2 and 3 <= abs(twice) <= 5:  # x**1.5 (Hertz), x**2.5: no pow
            b = self.parenthesize(base, 100)
            prod = "*".join([b] * (abs(int(twice)) // 2) + [f"sqrt({self._print(base)})"])
            return f"({prod})" if twice > 0 else f"(1.0/({prod}))"
        return f"pow({self._print(base)}, {self._print(exp)})"

    def _print_Piecewise(self, expr):
        if expr.args[-1].cond != True:  # noqa: E712 (a sympy true)
            raise ModelError("a Piecewise without an otherwise branch cannot be printed")
        out = self._print(expr.args[-1].expr)
        for e, c in reversed(expr.args[:-1]):
            out = f"(({self._print(c)}) ? ({self._print(e)}) : ({out}))"
        return out

    def _print_Heaviside(self, expr):
        arg = self._print(expr.args[0])
        at_zero = expr.args[1] if len(expr.args) > 1 else sp.Rational(1, 2)
        if at_zero == 1:
            return f"(({arg}) >= 0 ? 1.0 : 0.0)"
        if at_zero == 0:
            return f"(({arg}) > 0 ? 1.0 : 0.0)"
        return f"(({arg}) > 0 ? 1.0 : (({arg}) < 0 ? 0.0 : {self._print(at_zero)}))"

    def _print_sign(self, expr):
        arg = self._print(expr.args[0])
        return f"(({arg}) > 0 ? 1.0 : (({arg}) < 0 ? -1.0 : 0.0))"

    def _fold(self, name, args):
        out = self._print(args[-1])
        for a in reversed(args[:-1]):
            out = f"{name}({self._print(a)}, {out})"
        return out

    def _print_Max(self, expr):  # bg_max, bg_min: numpy's maximum and minimum (a NaN wins), inlined
        return self._fold("bg_max", expr.args)

    def _print_Min(self, expr):
        return self._fold("bg_min", expr.args)

    def _print_BooleanTrue(self, expr):
        return "1"

    def _print_BooleanFalse(self, expr):
        return "0"

    def _print_LoopRoot(self, expr):
        raise NoNewtonInC(f"the C backend has no Newton solve yet: the {expr.loop.describe()} is solved by the "
                         "Python module only (FMU export and --kernel c take models without one)")

    def _refuse(self, expr):
        # the kernel takes these out of an expression before printing it (codegen/ckernel.py)
        raise ModelError(f"internal error: {type(expr).__name__} reached the C printer")

    _print_MatVec = _print_Solve = _print_LaneSum = _print_LaneMax = _print_LaneMin = _refuse
    _print_Broadcast = _print_Full = _refuse

    def _print_not_a_variable(self, expr):
        raise ModelError(f"'{escape(expr)}' ({type(expr).__name__}) is not a variable of the model")

    _print_Dummy = _print_MatrixSymbol = _print_IndexedBase = _print_Indexed = _print_Idx = _print_not_a_variable


BLOCK_OPERATORS = (MatVec, Solve, LaneSum, LaneMax, LaneMin, Broadcast, Full)
