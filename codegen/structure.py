"""The Jacobian's structure, worked out at compile time: which entries can be non-zero, and which of them
change with the state.

Why: an implicit integrator of a contact scene needs a Jacobian often, and the exact forward-mode one
costs hundreds of rhs evaluations. Knowing the structure, the generated module can instead keep the
constant part (the FEM block: stiffness, mass, damping) once and difference only the varying part, whose
columns group into a few colours. The structure is a superset by construction: every local partial's
pattern is propagated through the same derivative program the exact Jacobian runs, with ones for values,
so no gate (a contact that is open at the state where one might sample) can hide an entry.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sps
import sympy as sp

from bondgraph.passes import EquationSystem
from bondgraph.passes.jacobian import Col, Compose, DerivativeProgram, Diag, InvMat, Mat, Op, Row, SumOp
from bondgraph.language.symbols import LaneMax, LaneMin, LaneSum, free_symbols_memo


def _ones(rows: int, cols: int) -> sps.csr_matrix:
    return sps.csr_matrix(np.ones((rows, cols)))


def _binary(m) -> sps.csr_matrix:
    m = sps.csr_matrix(m)
    m.data = np.ones_like(m.data)
    m.eliminate_zeros()
    return m


class _Patterns:
    """Patterns (0/1 csr) of lane operators, sized like the printer sizes them."""

    def __init__(self, system: EquationSystem, printer):
        self.matrices = {m.symbol.name: m.value for m in system.matrices.values()}
        self.constants = {p.symbol for p in system.parameters.values()}
        self.printer = printer
        self._constant: dict = {}  # a program has few distinct partials: each is looked at once
        self._free: dict = {}  # subexpression -> its free symbols
        self._patterns: dict = {}

    def is_constant(self, partial) -> bool:
        if partial not in self._constant:
            symbols = (free_symbols_memo(partial, self._free) if isinstance(partial, sp.Basic)
                       else partial.free_symbols(self._free))
            self._constant[partial] = set(symbols) <= self.constants
        return self._constant[partial]

    def pattern(self, op: Op, rows: int, cols: int) -> sps.csr_matrix:
        """``of``, once per distinct operator and size (the result is only read)."""
        key = (op, rows, cols)
        if key not in self._patterns:
            self._patterns[key] = self.of(op, rows, cols)
        return self._patterns[key]

    @functools.singledispatchmethod
    def of(self, op: Op, rows: int, cols: int) -> sps.csr_matrix:
        raise TypeError(op)

    @of.register
    def _(self, op: Diag, rows: int, cols: int) -> sps.csr_matrix:
        return sps.identity(rows, format="csr")

    @of.register
    def _(self, op: Col, rows: int, cols: int) -> sps.csr_matrix:
        return _ones(rows, 1)

    @of.register
    def _(self, op: Row, rows: int, cols: int) -> sps.csr_matrix:
        if isinstance(op.op, Diag):
            return _ones(1, cols)
        return _binary(sps.csr_matrix(self.of(op.op, cols, cols).sum(axis=0)))

    @of.register
    def _(self, op: Mat, rows: int, cols: int) -> sps.csr_matrix:
        return _binary(self.matrices[op.name.name])

    @of.register
    def _(self, op: InvMat, rows: int, cols: int) -> sps.csr_matrix:
        value = sps.csr_matrix(self.matrices[op.name.name])
        off_diagonal = value - sps.diags(value.diagonal())
        return (sps.identity(value.shape[0], format="csr") if _binary(off_diagonal).nnz == 0
                else _ones(*value.shape))

    @of.register
    def _(self, op: Compose, rows: int, cols: int) -> sps.csr_matrix:
        inner = op.inner(self.printer.shapes, rows, cols)
        return _binary(self.of(op.left, rows, inner) @ self.of(op.right, inner, cols))

    @of.register
    def _(self, op: SumOp, rows: int, cols: int) -> sps.csr_matrix:
        return _binary(sum(self.of(term, rows, cols) for term in op.terms))


def statement_patterns(system: EquationSystem, program: DerivativeProgram, printer) \
        -> tuple[dict[str, sps.csr_matrix], dict[str, sps.csr_matrix]]:
    """The pattern of every statement of the program, and of its varying part."""
    patterns = _Patterns(system, printer)
    every: dict[str, sps.csr_matrix] = {}
    moving: dict[str, sps.csr_matrix] = {}
    for name, terms, rows, cols in program.statements:
        total = sps.csr_matrix((rows, cols))
        varying = sps.csr_matrix((rows, cols))
        for partial, source, inner in terms:
            constant = patterns.is_constant(partial)
            if isinstance(partial, sp.Basic):  # a scalar factor
                local = None
            else:
                local = patterns.pattern(partial, rows, inner)
            if source is None:
                part = local if local is not None else _ones(rows, cols)
                total = total + part
                if not constant:
                    varying = varying + part
                continue
            reach = every[source] if local is None else local @ every[source]
            total = total + reach
            if not constant:
                varying = varying + reach
            elif moving[source].nnz:
                varying = varying + (moving[source] if local is None else local @ moving[source])
        every[name], moving[name] = _binary(total), _binary(varying)
    return every, moving


def jacobian_structure(system: EquationSystem, program: DerivativeProgram, printer, patterns=None) \
        -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, varying) of every structurally non-zero entry of d rhs / d x, in row-major order.
    ``patterns``: statement_patterns(...) if computed already."""
    every, moving = patterns or statement_patterns(system, program, printer)
    syms = system.state_symbols
    lanes = {s: b.lanes for b in system.states for s in b.symbols}
    offsets = system.offsets
    all_rows, all_cols, all_vary = [], [], []
    for (i, j), name in sorted(program.blocks.items()):
        block, vary = every[name].tocoo(), moving[name].tocsr()
        r0, c0 = offsets[syms[i]], offsets[syms[j]]
        assert block.shape == (lanes[syms[i]], lanes[syms[j]]), name
        all_rows.append(block.row + r0)
        all_cols.append(block.col + c0)
        all_vary.append(np.asarray(vary[block.row, block.col]).ravel() > 0)
    if not all_rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool)
    rows, cols, vary = (np.concatenate(all_rows), np.concatenate(all_cols), np.concatenate(all_vary))
    order = np.lexsort((cols, rows))  # the blocks are disjoint: sorting is all that is left
    return rows[order].astype(np.int64), cols[order].astype(np.int64), vary[order]


def lane_term_patterns(system: EquationSystem, program: DerivativeProgram, every: dict[str, sps.csr_matrix],
                       terms: list[sp.Symbol]) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each lane variable in ``terms``: (lane, column) of every entry of d term / d x that can be non-zero.
    Why: a scalar row that sums a lane variable (a body's force from every contact lane) is dense, and its
    entries are recovered from the lanes' own derivatives (see lane_sum_recipes). ``every``: the first of
    statement_patterns(...)."""
    offsets = system.offsets
    out = []
    for term in terms:
        lanes, cols = [], []
        sources = dict(program.variables.get(term, {}))
        if term in offsets:  # a lane state summed directly
            size = system.lanes[term]
            lanes.append(np.arange(size))
            cols.append(np.arange(size) + offsets[term])
        for state, name in sources.items():
            block = every[name].tocoo()
            lanes.append(block.row)
            cols.append(block.col + offsets[state])
        lane = np.concatenate(lanes) if lanes else np.zeros(0, np.int64)
        col = np.concatenate(cols) if cols else np.zeros(0, np.int64)
        order = np.lexsort((col, lane))
        out.append((lane[order].astype(np.int64), col[order].astype(np.int64)))
    return out


def lane_sum_recipes(system: EquationSystem) \
        -> tuple[list[sp.Symbol], list[tuple[int, list[tuple[int, float]]]], list[int]]:
    """Scalar state rows that are constant-weighted sums of lane sums: (the summed lane variables; per such
    row, (row offset, [(term index, weight)]); and the offsets of the states the rest of those rows reads,
    whose columns the Jacobian takes on their own).

    Why: a rigid body's momentum rate sums every contact lane's force, so its Jacobian row is dense and a
    coloured difference cannot separate its entries. The lanes' own values can: each lane's force depends on
    its own states, so the complex step of one colour gives every lane's derivative at once. A row qualifies
    when, with every scalar assignment substituted, it reads lanes only through ``LaneSum(v)`` of named lane
    variables, each with a constant weight; the rest of it reads scalar states only."""
    sums = {a.target: a.expr.args[0] for a in system.assignments
            if isinstance(a.expr, LaneSum) and isinstance(a.expr.args[0], sp.Symbol)}
    scalar = {a.target: a.expr for a in system.assignments if a.target not in system.lanes and a.target not in sums}
    lane_symbols = set(system.lanes) | {p.symbol for p in system.parameters.values() if p.lanes > 1}
    offsets = system.offsets
    terms: list[sp.Symbol] = []
    recipes = []
    rest_reads: set[int] = set()
    for state, expr, _ in system.derivatives:
        if state in system.lanes:
            continue
        for _ in range(len(scalar) + 1):  # substitute scalar assignments down to lane sums and states
            reach = expr.free_symbols & scalar.keys()
            if not reach:
                break
            expr = expr.xreplace({v: scalar[v] for v in reach})
        used = sorted(expr.free_symbols & sums.keys(), key=lambda s: s.name)
        if not used:
            continue
        weights = [sp.diff(expr, s) for s in used]
        if not all(w.is_number for w in weights):
            continue
        rest = sp.expand(expr - sum(w * s for w, s in zip(weights, used)))
        if rest.free_symbols & (lane_symbols | sums.keys()) or rest.has(LaneSum, LaneMax, LaneMin):
            continue
        row = []
        for s, w in zip(used, weights):
            if sums[s] not in terms:
                terms.append(sums[s])
            row.append((terms.index(sums[s]), float(w)))
        recipes.append((offsets[state], row))
        rest_reads |= {offsets[s] for s in rest.free_symbols if s in offsets}
    return terms, recipes, sorted(rest_reads)
