"""sympy printers for generated code.

Scalar expressions print with :mod:`math` (fast on Python floats); expressions over lanes print with numpy (one
sympy expression then evaluates a whole array). The block-level operators print as sparse products (``@``),
cached factorisations (``solve``) and sums. Names are the sanitised identifiers chosen by the equations layer.
"""

from __future__ import annotations

import functools
import re

import sympy as sp
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import precedence
from sympy.printing.pycode import PythonCodePrinter

from bondgraph.language.errors import ModelError
from bondgraph.language.names import escape, literal
from bondgraph.passes.jacobian import Col, Compose, Diag, InvMat, Mat, Op, Row, SumOp
from bondgraph.language.symbols import Broadcast, LaneMax, LaneMin, LaneSum, MatVec, Solve


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class _Common:
    """Printing shared by both backends: block operators and the step function."""

    lanes: set

    def _is_lane(self, expr: sp.Expr) -> bool:
        from .optimize import Full

        return bool(expr.free_symbols & self.lanes) or expr.has(MatVec, Solve, Full, Broadcast)

    def _print_LoopRoot(self, expr):
        # a torn variable of a nonlinear loop: the module's Newton solve (codegen/loops.py) at the loop's inputs
        loop = expr.loop
        call = f"self.{loop.method}({', '.join(self._print(a) for a in expr.args)})"
        return call if len(loop.tears) == 1 else f"{call}[{expr.position}]"

    def _print_LoopSensitivity(self, expr):
        # dT_i/du_j of a loop over lanes with several torn variables: the module's solve at the root
        loop = expr.loop
        return (f"self.{loop.method}_sensitivity({', '.join(self._print(a) for a in expr.args)})"
                f"[{expr.position}, {expr.input}]")

    def _print_MatVec(self, expr):
        return f"self._mv_{self._print(expr.args[0])}({self._print(expr.args[1])})"

    def _print_Solve(self, expr):
        return f"self._solve_{self._print(expr.args[0])}({self._print(expr.args[1])})"

    def _print_Broadcast(self, expr):
        # numpy.full, not broadcast_to: cheaper per call (broadcast_to is Python-level code)
        value = "0.0" if expr.args[0] == 0 else self._print(expr.args[0])  # a float array, also for zero
        return f"numpy.full({self._print(expr.args[1])}, {value})"

    def _print_Full(self, expr):
        return f"numpy.full({self._print(expr.args[0])}, {self._print(expr.args[1])})"

    def _print_LaneSum(self, expr):
        arg = expr.args[0]
        if not self._is_lane(arg):
            return self._print(arg)
        if isinstance(arg, sp.Mul):
            lane = [a for a in arg.args if self._is_lane(a)]
            if len(lane) == 2:
                rest = sp.Mul(*[a for a in arg.args if not self._is_lane(a)])
                prod = f"(({self._print(lane[0])}) @ ({self._print(lane[1])}))"
                return prod if rest == 1 else f"({self._print(rest)})*{prod}"
        return f"numpy.sum({self._print(arg)})"

    def _print_LaneMax(self, expr):
        return f"numpy.max({self._print(expr.args[0])})" if self._is_lane(expr.args[0]) else self._print(expr.args[0])

    def _print_LaneMin(self, expr):
        return f"numpy.min({self._print(expr.args[0])})" if self._is_lane(expr.args[0]) else self._print(expr.args[0])

    def _print_Heaviside(self, expr):
        arg = self._print(expr.args[0])
        at_zero = expr.args[1] if len(expr.args) > 1 else sp.Rational(1, 2)
        if self._is_lane(expr.args[0]):
            # the real part: numpy.heaviside takes no complex input, and a lane may carry a complex step
            # (the Jacobian's complex-step differences, bondgraph_runtime/colored.py)
            return f"numpy.heaviside(({arg}).real, {self._print(at_zero)})"
        if at_zero == 1:
            return f"(1.0 if {arg} >= 0 else 0.0)"
        if at_zero == 0:
            return f"(1.0 if {arg} > 0 else 0.0)"
        return f"(1.0 if {arg} > 0 else (0.0 if {arg} < 0 else {self._print(at_zero)}))"

    def _print_Float(self, expr):
        return literal(float(expr))

    def _print_Symbol(self, expr):
        # every name reaching code was chosen by a Namer; anything else (a placeholder left unresolved) is refused
        if not _IDENTIFIER.fullmatch(expr.name):
            raise ModelError(f"'{escape(expr.name)}' is not resolved to a variable of the model")
        return super()._print_Symbol(expr)

    def _print_not_a_variable(self, expr):
        # sympy prints these by pasting their names; the equations layer refuses them, this is the backstop
        raise ModelError(f"'{escape(expr)}' ({type(expr).__name__}) is not a variable of the model")

    _print_Dummy = _print_MatrixSymbol = _print_IndexedBase = _print_Indexed = _print_Idx = _print_not_a_variable

    def _print_Rational(self, expr):
        return f"{expr.p}/{expr.q}" if expr.q != 1 else str(expr.p)


class ScalarPrinter(_Common, PythonCodePrinter):
    """Python floats and the math module."""

    def __init__(self, lanes: set | None = None):
        super().__init__({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
        self.lanes = lanes or set()

    def _print_Pow(self, expr, rational=False):
        if expr.exp == sp.Rational(1, 2):
            return f"math.sqrt({self._print(expr.base)})"
        if expr.exp == -1:
            return f"1/{self.parenthesize(expr.base, 100)}"
        return super()._print_Pow(expr, rational=rational)


class LanePrinter(_Common, NumPyPrinter):
    """numpy arrays: the same expression evaluated element-wise over a lane."""

    def __init__(self, lanes: set | None = None):
        super().__init__({"fully_qualified_modules": True, "inline": True, "allow_unknown_functions": False})
        self.lanes = lanes or set()

    def _print_Pow(self, expr, rational=False):
        if expr.exp == -1:
            return f"1/{self.parenthesize(expr.base, 100)}"
        return super()._print_Pow(expr, rational=rational)

    def _print_Mul(self, expr):
        return self._scalars_first(expr, sp.Mul, super()._print_Mul)

    def _print_Add(self, expr, order=None):
        return self._scalars_first(expr, sp.Add, lambda e: super(LanePrinter, self)._print_Add(e, order))

    def _scalars_first(self, expr, kind, default):
        """Combine the scalar factors (terms) of a lane product (sum) before any array operation.

        Why: Python evaluates ``a*x*b*c`` left to right, so with ``a`` an array every later scalar is another
        pass over the lane; ``(x*b*c)*a`` is one. A contact lane's arm terms carry three or four scalar
        factors (quaternion entries, the radius)."""
        scalars = [a for a in expr.args if not self._is_lane(a)]
        if len(scalars) < 2 or len(scalars) == len(expr.args):
            return default(expr)
        grouped = f"({self._print(kind(*scalars))})"
        rest = kind(*[a for a in expr.args if self._is_lane(a)])
        if kind is sp.Add:  # the rest prints as a sum whose leading sign joins it: (a + b) - x + y
            text = self._print(rest)
            return grouped + (f" - {text[1:]}" if text.startswith("-") else f" + {text}")
        return grouped + "*" + (self._print(rest) if isinstance(rest, sp.Mul)
                                else self.parenthesize(rest, precedence(expr)))

    def _fold(self, name, args):
        out = self._print(args[-1])
        for a in reversed(args[:-1]):
            out = f"numpy.{name}({self._print(a)}, {out})"
        return out

    def _print_Abs(self, expr):
        arg = self._print(expr.args[0])
        return f"(({arg}) * numpy.sign(({arg}).real))"  # |x| for real x; keeps a complex step's derivative

    def _print_Max(self, expr):
        return self._fold("maximum", expr.args)

    def _print_Min(self, expr):
        return self._fold("minimum", expr.args)


class CodePrinter:
    """Chooses the backend per expression: math for scalars, numpy for anything touching a lane."""

    def __init__(self, lanes: set, shapes: dict | None = None):
        self.lanes = set(lanes)
        self.shapes = dict(shapes or {})  # numeric matrix name -> (rows, cols), to size identities
        self.scalar = ScalarPrinter(self.lanes)
        self.lane = LanePrinter(self.lanes)

    def is_lane(self, expr) -> bool:
        from .optimize import Full

        expr = sp.sympify(expr)
        return bool(expr.free_symbols & self.lanes) or expr.has(MatVec, Solve, Full, Broadcast)

    def __call__(self, expr) -> str:
        expr = sp.sympify(expr)
        if self.is_lane(expr) or expr.has(LaneSum, LaneMax, LaneMin):
            return self.lane.doprint(expr)
        return self.scalar.doprint(expr)

    def op(self, op: Op, size: int, cols: int | None = None) -> str:
        """Print a lane operator (a Jacobian block, ``size`` rows by ``cols`` columns) as scipy.sparse code."""
        negative, code = self._signed_op(op, size, size if cols is None else cols)
        return f"(-{code})" if negative else code

    def _signed_op(self, op: Op, size: int, cols: int) -> tuple[bool, str]:
        """(whether the operator is minus the printed code, the code): a scale of 1 or -1 prints as none, and a
        sign joins the scalar it multiplies."""
        if isinstance(op, Diag) and not self.is_lane(op.d) and _unit(op.d):
            return _unit(op.d) < 0, f"scipy.sparse.identity({size}, format='csr')"
        scaled = self._scaled(op)
        if scaled is not None:
            scale, other = scaled
            if not _unit(scale):
                return False, f"(({self(scale)})*{self.op(other, size, cols)})"
            inner = self._scaled(other)
            if _unit(scale) < 0 and inner is not None and not _unit(inner[0]):
                return False, f"(({self(-inner[0])})*{self.op(inner[1], size, cols)})"
            negative, code = self._signed_op(other, size, cols)
            return negative != (_unit(scale) < 0), code
        if isinstance(op, Compose):
            inner = op.inner(self.shapes, size, cols)
            return False, f"({self.op(op.left, size, inner)} @ {self.op(op.right, inner, cols)})"
        if isinstance(op, SumOp):
            terms = [self._signed_op(term, size, cols) for term in op.terms]
            text = "".join((" - " if negative else " + ") + code for negative, code in terms)
            return False, "(" + (f"-{text[3:]}" if text.startswith(" - ") else text[3:]) + ")"
        return False, self._plain_op(op, size, cols)

    def _scaled(self, op: Op) -> tuple[sp.Expr, Op] | None:
        """(c, rest) when ``op`` is the scalar ``c`` (no lane in it) composed with ``rest``, else None."""
        if isinstance(op, Compose):
            for scale, other in ((op.left, op.right), (op.right, op.left)):
                if isinstance(scale, Diag) and not self.is_lane(scale.d):
                    return scale.d, other
        return None

    @functools.singledispatchmethod
    def _plain_op(self, op: Op, size: int, cols: int) -> str:
        raise TypeError(op)

    @_plain_op.register
    def _(self, op: Col, size: int, cols: int) -> str:
        return f"scipy.sparse.csr_matrix(numpy.broadcast_to({self(op.d)}, ({size},)).reshape(-1, 1))"

    @_plain_op.register
    def _(self, op: Row, size: int, cols: int) -> str:
        if isinstance(op.op, Diag):  # the derivative of a lane sum of an element-wise expression: one row
            return f"scipy.sparse.csr_matrix(numpy.broadcast_to({self(op.op.d)}, ({cols},)).reshape(1, -1))"
        return f"scipy.sparse.csr_matrix(({self.op(op.op, cols, cols)}).sum(axis=0))"

    @_plain_op.register
    def _(self, op: Mat, size: int, cols: int) -> str:
        return op.name.name

    @_plain_op.register
    def _(self, op: InvMat, size: int, cols: int) -> str:
        return f"self._inverse({op.name.name!r})"

    @_plain_op.register
    def _(self, op: Diag, size: int, cols: int) -> str:
        if self.is_lane(op.d):
            return f"scipy.sparse.diags({self(op.d)})"
        return f"(({self(op.d)})*scipy.sparse.identity({size}, format='csr'))"


def _unit(d) -> int:
    """1 or -1 when ``d`` is that number, else 0."""
    d = sp.sympify(d)
    if d.is_Number and abs(float(d)) == 1.0:
        return 1 if float(d) > 0 else -1
    return 0
