"""Solving (I - c A) z = b for one sparse A, many shifts c and many right-hand sides (numpy and scipy only).

Why: a Rosenbrock-W step is four such solves, and a change of step size beyond the reuse window is a new
factorization. Kinematic rows (q' = M^-1 p of a C field, x' = v of a body) have no entry among
themselves, so they are eliminated exactly before factorising: their unknowns follow from the others,
and what is left for the sparse LU is about half the system (the FEM block's momenta and the contact
states), which factorises several times faster than the whole.
"""

import numpy
import scipy.sparse
import scipy.sparse.linalg


class ShiftedSystem:
    """The structure of ``I - c A`` worked out once; :meth:`factor` gives a solver for one c."""

    def __init__(self, A):
        A = scipy.sparse.csr_matrix(A, dtype=float)
        n = A.shape[0]
        self.n = n
        keep = numpy.zeros(n, dtype=bool)
        keep[A.diagonal() == 0.0] = True
        while True:  # drop rows until no eliminated row reads another eliminated row
            inner = A[keep][:, keep].tocoo()
            if inner.nnz == 0:
                break
            keep[numpy.flatnonzero(keep)[numpy.unique(inner.row)]] = False
        self.q, self.r = numpy.flatnonzero(keep), numpy.flatnonzero(~keep)
        A_r = A[self.r]
        self.A_rr = A_r[:, self.r].tocsr()
        self.A_rq = A_r[:, self.q].tocsr()
        self.A_qr = A[self.q][:, self.r].tocsr()
        self.P = (self.A_rq @ self.A_qr).tocsr()
        self.identity = scipy.sparse.identity(self.r.size, format="csr")

    def factor(self, c):
        """A function b -> (I - c A)^-1 b.

        With z_q = b_q + c A_qr z_r from the kinematic rows, the others read
        (I - c A_rr - c^2 A_rq A_qr) z_r = b_r + c A_rq b_q."""
        S = (self.identity - c * self.A_rr - (c * c) * self.P).tocsc()
        lu = scipy.sparse.linalg.splu(S, permc_spec="MMD_AT_PLUS_A")
        n, q, r, A_rq, A_qr = self.n, self.q, self.r, self.A_rq, self.A_qr

        def solve(b):
            b_q = b[q]
            z_r = lu.solve(b[r] + c * (A_rq @ b_q))
            z = numpy.empty(n)
            z[r] = z_r
            z[q] = b_q + c * (A_qr @ z_r)
            return z
        return solve
