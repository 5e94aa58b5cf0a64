"""Solving (I - c A) z = b for one sparse A, many shifts c and many right-hand sides (numpy and scipy only).

Why: a Rosenbrock-W step is four such solves, and a change of step size beyond the reuse window is a new
factorization. Kinematic rows (q' = M^-1 p of a C field, x' = v of a body) have no entry among
themselves, so they are eliminated exactly before factorising: their unknowns follow from the others,
and what is left for the sparse LU is about half the system (the FEM block's momenta and the contact
states), which factorises several times faster than the whole.

A new Jacobian of the same sparsity pattern (the structured Jacobian's always is) reuses the previous
system's partition, slicing positions and column ordering (``ShiftedSystem(A, like=previous)``): a
refresh then only gathers values.
"""

import numpy
import scipy.sparse
import scipy.sparse.linalg

# SuperLU column orderings tried on the first factorization; the one with the least fill is kept. Why not
# one: neither wins on every scene (docs/benchmarks/choices.md).
_ORDERINGS = ("MMD_AT_PLUS_A", "COLAMD")


class ShiftedSystem:
    """The structure of ``I - c A`` worked out once; :meth:`factor` gives a solver for one c."""

    def __init__(self, A, like=None):
        A = scipy.sparse.csr_matrix(A, dtype=float)
        A.sort_indices()
        n = A.shape[0]
        self.n = n
        keep = _kinematic_rows(A)
        if like is not None and like._fits(A, keep):
            self._structure = like._structure
        else:
            self._structure = _Structure(A, keep)
        s = self._structure
        self.q, self.r = s.q, s.r
        self.A_rr = s.block(s.rr, A.data)
        self.A_rq = s.block(s.rq, A.data)
        self.A_qr = s.block(s.qr, A.data)
        self.P = (self.A_rq @ self.A_qr).tocsr()
        self.identity = scipy.sparse.identity(self.r.size, format="csr")

    def _fits(self, A, keep) -> bool:
        """Whether A has this system's sparsity pattern and kinematic rows."""
        s = self._structure
        return (A.shape[0] == self.n and numpy.array_equal(A.indptr, s.indptr)
                and numpy.array_equal(A.indices, s.indices) and numpy.array_equal(keep, s.keep))

    def factor(self, c):
        """A function b -> (I - c A)^-1 b.

        With z_q = b_q + c A_qr z_r from the kinematic rows, the others read
        (I - c A_rr - c^2 A_rq A_qr) z_r = b_r + c A_rq b_q."""
        S = (self.identity - c * self.A_rr - (c * c) * self.P).tocsc()
        lu = self._structure.splu(S)
        n, q, r, A_rq, A_qr = self.n, self.q, self.r, self.A_rq, self.A_qr

        def solve(b):
            b_q = b[q]
            z_r = lu.solve(b[r] + c * (A_rq @ b_q))
            z = numpy.empty(n)
            z[r] = z_r
            z[q] = b_q + c * (A_qr @ z_r)
            return z
        return solve


class _Structure:
    """What depends on A's pattern only: the partition, where each block's entries sit in A.data, and the
    LU's column ordering (chosen by fill at the first factorization)."""

    def __init__(self, A, keep):
        self.indptr, self.indices, self.keep = A.indptr.copy(), A.indices.copy(), keep
        self.q, self.r = numpy.flatnonzero(keep), numpy.flatnonzero(~keep)
        # a copy of A whose values are the positions of its entries: slicing it slices the positions
        where = scipy.sparse.csr_matrix((numpy.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr),
                                        shape=A.shape)
        self.rr = self._positions(where[self.r][:, self.r])
        self.rq = self._positions(where[self.r][:, self.q])
        self.qr = self._positions(where[self.q][:, self.r])
        self.ordering = None

    @staticmethod
    def _positions(block):
        block = block.tocsr()
        block.sort_indices()
        return block.shape, block.indptr, block.indices, block.data.astype(numpy.int64) - 1

    @staticmethod
    def block(positions, data):
        shape, indptr, indices, at = positions
        return scipy.sparse.csr_matrix((data[at], indices, indptr), shape=shape)

    def splu(self, S):
        if self.ordering is None:
            trials = [(scipy.sparse.linalg.splu(S, permc_spec=o), o) for o in _ORDERINGS]
            best, self.ordering = min(trials, key=lambda t: t[0].L.nnz + t[0].U.nnz)
            return best
        return scipy.sparse.linalg.splu(S, permc_spec=self.ordering)


def _kinematic_rows(A):
    """Rows with a zero diagonal that read no other such row, found by dropping rows until none does."""
    keep = numpy.zeros(A.shape[0], dtype=bool)
    keep[A.diagonal() == 0.0] = True
    while True:
        inner = A[keep][:, keep].tocoo()
        if inner.nnz == 0:
            return keep
        keep[numpy.flatnonzero(keep)[numpy.unique(inner.row)]] = False
