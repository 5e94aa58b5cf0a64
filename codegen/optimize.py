"""Numeric specialisation done once at compile time, so the generated hot paths do less per call.

* :class:`ConstantHoister` lifts subexpressions that depend on parameters only (``c/m``, ``F*pattern``) out
  of ``rhs``: they are computed once in ``Model.__init__``.
* :func:`matvec_code` emits a product ``A @ x`` specialised to the matrix: a few diagonals become slice
  arithmetic and a matrix with at most one entry per row (a selection of nodes, or its transpose) becomes
  an indexed gather, neither with the sparse library's per-call overhead; anything else stays a CSR product.
  Measurements: docs/benchmarks/choices.md.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps
import sympy as sp
from sympy.functions.elementary.piecewise import ExprCondPair

from bondgraph.language.symbols import LaneSum, Solve, rebuild

MAX_BANDS = 4  # a matrix with at most this many nonzero diagonals gets slice arithmetic


class Full(sp.Function):
    """``numpy.full(n, value)``: a constant spread over a lane."""

    nargs = 2


class ConstantHoister:
    """Replace parameter-only subexpressions by named constants ``_k0, _k1, ...`` (shared between uses)."""

    def __init__(self, constants: set):
        self.constants = set(constants)
        self.names: dict[sp.Expr, sp.Symbol] = {}
        self.order: list[tuple[sp.Symbol, sp.Expr]] = []
        self.lane_constants: set = set()
        self.done: dict[sp.Expr, sp.Expr] = {}  # each distinct subexpression hoisted once (they share many)

    def full(self, lanes: int, expr: sp.Expr) -> sp.Expr:
        """``expr`` broadcast to a lane of ``lanes`` entries: a hoisted constant array when ``expr`` is
        parameter-only, else a per-call ``numpy.full``."""
        if self._is_constant(expr):
            key = Full(sp.Integer(lanes), expr)
            if key not in self.names:
                sym = sp.Symbol(f"_k{len(self.order)}", real=True)
                self.names[key] = sym
                self.order.append((sym, key))
                self.lane_constants.add(sym)
            return self.names[key]
        return expr + Full(sp.Integer(lanes), sp.S.Zero)

    def _is_constant(self, expr: sp.Expr) -> bool:
        return not expr.has(LaneSum, Solve) and expr.free_symbols <= self.constants

    def _name(self, expr: sp.Expr) -> sp.Expr:
        if expr.is_Atom or (isinstance(expr, sp.Mul) and len(expr.args) == 2 and expr.args[0] == -1
                            and expr.args[1].is_Atom):
            return expr  # nothing to save
        if expr not in self.names:
            sym = sp.Symbol(f"_k{len(self.order)}", real=True)
            self.names[expr] = sym
            self.order.append((sym, expr))
        return self.names[expr]

    def __call__(self, expr: sp.Expr) -> sp.Expr:
        if expr.is_Atom:
            return expr
        if expr not in self.done:
            self.done[expr] = self._hoisted(expr)
        return self.done[expr]

    def _hoisted(self, expr: sp.Expr) -> sp.Expr:
        if not isinstance(expr, sp.Expr) or isinstance(expr, ExprCondPair):
            return expr.func(*[self(a) for a in expr.args])  # conditions and pairs are not values
        if self._is_constant(expr):
            return self._name(expr)
        if isinstance(expr, (sp.Mul, sp.Add)):
            const = [a for a in expr.args if self._is_constant(a)]
            vary = [self(a) for a in expr.args if not self._is_constant(a)]
            if len(const) > 1 or (const and not const[0].is_Atom):
                folded = self._name(expr.func(*const))
                return expr.func(folded, *vary, evaluate=False)
            return expr.func(*const, *vary, evaluate=False) if const else expr.func(*vary, evaluate=False)
        return rebuild(expr.func, [self(a) for a in expr.args])


def _fmt(value: float) -> str:
    return repr(float(value))


def matvec_code(name: str, matrix: sps.csr_matrix, sidecar: dict[str, np.ndarray]) -> list[str]:
    """Body lines of ``_mv_<name>(self, x)`` returning ``matrix @ x``."""
    n_rows, n_cols = matrix.shape
    if matrix.nnz > MAX_BANDS * max(n_rows, n_cols):  # too many entries to be banded (checked in O(1))
        return _csr_code(name)
    coo = matrix.tocoo()
    offsets = np.unique(coo.col - coo.row) if coo.nnz else np.zeros(0, dtype=int)
    if coo.nnz == 0:
        return [f"return numpy.zeros({n_rows})"]
    if len(offsets) > MAX_BANDS:
        return _gather_code(name, matrix, sidecar) or _csr_code(name)
    bands = []
    for o in offsets:
        o = int(o)
        r0, r1 = max(0, -o), min(n_rows, n_cols - o)
        values = np.zeros(r1 - r0)
        mask = (coo.col - coo.row) == o
        np.add.at(values, coo.row[mask] - r0, coo.data[mask])
        bands.append((o, r0, r1, values))
    lines = []
    full = [b for b in bands if b[1] == 0 and b[2] == n_rows]
    start = full[0] if full else None

    def term(o, r0, r1, values):
        xs = f"x[{r0 + o}:{r1 + o}]"
        if np.all(values == values[0]):
            v = float(values[0])
            return xs, v
        key = f"{name}.band{o}"
        sidecar[key] = values
        return f"self._band_{name}[{o}] * {xs}", None

    if start is None:
        lines.append(f"y = numpy.zeros({n_rows}, dtype=x.dtype)")
    else:
        xs, v = term(*start)
        if v == 1.0:
            lines.append(f"y = {xs}.copy()" if not xs.startswith("self.") else f"y = {xs}")
        elif v is None:
            lines.append(f"y = {xs}")
        else:
            lines.append(f"y = {_fmt(v)} * {xs}")
    for band in bands:
        if band is start:
            continue
        o, r0, r1, values = band
        xs, v = term(*band)
        target = f"y[{r0}:{r1}]"
        if v == 1.0:
            lines.append(f"{target} += {xs}")
        elif v == -1.0:
            lines.append(f"{target} -= {xs}")
        elif v is None:
            lines.append(f"{target} += {xs}")
        else:
            lines.append(f"{target} += {_fmt(v)} * {xs}")
    lines.append("return y")
    return lines


def _csr_code(name: str) -> list[str]:
    """A CSR product; for a complex x (the complex-step Jacobian) two real ones, since scipy would copy the
    matrix to complex at every call."""
    return ['if x.dtype.kind == "c":',
            f"    return self._mat_{name} @ x.real + 1j * (self._mat_{name} @ x.imag)",
            f"return self._mat_{name} @ x"]


def _gather_code(name: str, matrix: sps.csr_matrix, sidecar: dict[str, np.ndarray]) -> list[str] | None:
    """``y[rows] = values * x[cols]`` for a matrix with at most one entry per row, else None."""
    matrix = matrix.copy()
    matrix.sum_duplicates()
    matrix.eliminate_zeros()
    per_row = np.diff(matrix.indptr)
    if per_row.max(initial=0) > 1:
        return None
    sidecar[f"{name}.gather.cols"] = matrix.indices.astype(np.int64)
    x = f"x[self._gather_{name}_cols]"
    if not np.all(matrix.data == 1.0):
        sidecar[f"{name}.gather.values"] = matrix.data.astype(float)
        x = f"self._gather_{name}_values * {x}"
    if per_row.min() == 1:
        return [f"return {x}"]
    sidecar[f"{name}.gather.rows"] = np.flatnonzero(per_row).astype(np.int64)
    return [f"y = numpy.zeros({matrix.shape[0]}, dtype=x.dtype)", f"y[self._gather_{name}_rows] = {x}", "return y"]


def _stored(prefix: str, sidecar: dict[str, np.ndarray]) -> list[str]:
    """What follows ``prefix`` in the sidecar's keys: the arrays a specialised product keeps there."""
    return [k[len(prefix):] for k in sidecar if k.startswith(prefix)]


def gather_arrays(name: str, sidecar: dict[str, np.ndarray]) -> list[str]:
    """Which of ``rows``, ``cols``, ``values`` the gather form of ``name`` keeps in the sidecar."""
    return sorted(_stored(f"{name}.gather.", sidecar))


def band_arrays(name: str, sidecar: dict[str, np.ndarray]) -> list[int]:
    """Offsets of the diagonals of ``name`` that are stored as arrays in the sidecar."""
    return sorted(int(k) for k in _stored(f"{name}.band", sidecar))

