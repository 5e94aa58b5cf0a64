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

import numpy as np
import scipy.sparse as sps
import sympy as sp

from bondgraph.equations import EquationSystem
from bondgraph.jacobian import (Col, Compose, DerivativeProgram, Diag, InvMat, Mat, Op, Row, SumOp,
                                state_offsets)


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

    def is_constant(self, partial) -> bool:
        symbols = partial.free_symbols if isinstance(partial, sp.Basic) else partial.free_symbols()
        return set(symbols) <= self.constants

    def of(self, op: Op, rows: int, cols: int) -> sps.csr_matrix:
        if isinstance(op, Diag):
            return sps.identity(rows, format="csr")
        if isinstance(op, Col):
            return _ones(rows, 1)
        if isinstance(op, Row):
            if isinstance(op.op, Diag):
                return _ones(1, cols)
            return _binary(sps.csr_matrix(self.of(op.op, cols, cols).sum(axis=0)))
        if isinstance(op, Mat):
            return _binary(self.matrices[op.name.name])
        if isinstance(op, InvMat):
            value = sps.csr_matrix(self.matrices[op.name.name])
            off_diagonal = value - sps.diags(value.diagonal())
            return (sps.identity(value.shape[0], format="csr") if _binary(off_diagonal).nnz == 0
                    else _ones(*value.shape))
        if isinstance(op, Compose):
            left, right = self.printer._shape(op.left), self.printer._shape(op.right)
            inner = left[1] if left else (right[0] if right else cols)
            return _binary(self.of(op.left, rows, inner) @ self.of(op.right, inner, cols))
        if isinstance(op, SumOp):
            return _binary(sum(self.of(term, rows, cols) for term in op.terms))
        raise TypeError(op)


def jacobian_structure(system: EquationSystem, program: DerivativeProgram, printer) \
        -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, varying) of every structurally non-zero entry of d rhs / d x, in row-major order."""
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
                local = patterns.of(partial, rows, inner)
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
    syms = system.state_symbols
    lanes = {s: b.lanes for b in system.states for s in b.symbols}
    offsets = state_offsets(system)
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
