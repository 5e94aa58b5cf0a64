"""A cheap Jacobian for large models whose structure is known (numpy and scipy only).

Why: the exact forward-mode Jacobian of a contact scene costs hundreds of rhs evaluations, while most of
its entries (the FEM block's) never change. The compiler records which entries can be non-zero and which
vary; here the constant ones are taken once from the exact Jacobian and the varying ones are forward
differences over groups of columns that share no row (Curtis, Powell and Reid), so a contact array of any
size costs as many rhs evaluations as a single contact node has states, plus one per shared state.

Rows whose varying part is dense (a rigid body that every contact node pushes on) would join all their
columns into one group each; their varying entries are left out instead. That makes the result an
approximation, which is what a W-method integrator is built to accept: its order does not depend on
the matrix, and a heavy body's coupling to light nodes is not what limits the step.
"""

import numpy
import scipy.sparse

_SQRT_EPS = numpy.sqrt(numpy.finfo(float).eps)


class ColoredJacobian:
    """``jac(t, y, f=None)``: the constant entries of ``exact(t0, y0)`` plus coloured differences."""

    wants_rhs = True  # the integrator passes f(t, y), which it has already

    def __init__(self, fun, exact, rows, cols, varying, t0, y0, dense_row_limit=None):
        y0 = numpy.asarray(y0, dtype=float)
        n = y0.size
        self.fun, self.n = fun, n
        self.evaluations = 0
        rows, cols, varying = numpy.asarray(rows), numpy.asarray(cols), numpy.asarray(varying, dtype=bool)
        J0 = scipy.sparse.csr_matrix(exact(t0, y0))
        c_rows, c_cols = rows[~varying], cols[~varying]
        constant = numpy.asarray(J0[c_rows, c_cols]).ravel() if c_rows.size else numpy.zeros(0)
        self.constant = scipy.sparse.csr_matrix((constant, (c_rows, c_cols)), shape=(n, n))
        v_rows, v_cols = rows[varying], cols[varying]
        limit = dense_row_limit or max(64, int(4 * numpy.sqrt(n)))
        per_row = numpy.bincount(v_rows, minlength=n)
        kept = per_row[v_rows] <= limit
        self.dropped_rows = numpy.flatnonzero(per_row > limit)
        self.rows, self.cols = v_rows[kept], v_cols[kept]
        self.colors = _greedy_coloring(self.rows, self.cols, n)
        order = numpy.argsort(self.colors[self.cols], kind="stable")
        bounds = numpy.searchsorted(self.colors[self.cols][order], numpy.arange(self.colors.max(initial=-1) + 2))
        self.groups = []
        for c in range(bounds.size - 1):
            entries = order[bounds[c]:bounds[c + 1]]
            self.groups.append((numpy.unique(self.cols[entries]), entries))
        self.scale = numpy.maximum(numpy.abs(y0), 1e-6)
        # the result's structure, fixed: constant entries and varying ones placed by index
        both = scipy.sparse.csr_matrix((numpy.ones(c_rows.size + self.rows.size),
                                        (numpy.concatenate([c_rows, self.rows]),
                                         numpy.concatenate([c_cols, self.cols]))), shape=(n, n))
        both.sum_duplicates()
        both.sort_indices()
        self._indptr, self._indices = both.indptr, both.indices
        self._constant_at = _positions(both, c_rows, c_cols)
        self._varying_at = _positions(both, self.rows, self.cols)
        self._constant_values = constant

    @property
    def n_groups(self) -> int:
        return len(self.groups)

    def __call__(self, t, y, f=None):
        f = self.fun(t, y) if f is None else f
        step_size = _SQRT_EPS * numpy.maximum(numpy.abs(y), self.scale)
        values = numpy.empty(self.rows.size)
        for columns, entries in self.groups:
            shifted = y.copy()
            shifted[columns] += step_size[columns]
            step = numpy.zeros(self.n)
            step[columns] = shifted[columns] - y[columns]  # the step actually taken, after rounding
            change = self.fun(t, shifted) - f - self.constant @ step
            self.evaluations += 1
            values[entries] = change[self.rows[entries]] / step[self.cols[entries]]
        data = numpy.zeros(self._indices.size)
        data[self._constant_at] = self._constant_values
        numpy.add.at(data, self._varying_at, values)
        return scipy.sparse.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))


def _greedy_coloring(rows, cols, n):
    """Colour columns so that no two of one colour share a row (largest degree first)."""
    if rows.size == 0:
        return numpy.zeros(n, dtype=numpy.int64)
    V = scipy.sparse.csc_matrix((numpy.ones(rows.size), (rows, cols)), shape=(n, n))
    conflicts = (V.T @ V).tocsr()
    degree = numpy.diff(conflicts.indptr)
    colors = numpy.full(n, -1, dtype=numpy.int64)
    used = numpy.zeros(n + 1, dtype=numpy.int64) - 1
    for j in numpy.argsort(-degree, kind="stable"):
        if degree[j] == 0:
            colors[j] = 0
            continue
        neighbours = conflicts.indices[conflicts.indptr[j]:conflicts.indptr[j + 1]]
        taken = colors[neighbours]
        used[taken[taken >= 0]] = j
        c = 0
        while used[c] == j:
            c += 1
        colors[j] = c
    return colors


def _positions(matrix, rows, cols):
    """Index into ``matrix.data`` of each (row, col) entry (all present, indices sorted)."""
    starts = matrix.indptr[rows]
    lengths = matrix.indptr[rows + 1] - starts
    # binary search of each column within its row's sorted indices
    lo, hi = starts.copy(), starts + lengths
    while True:
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) // 2
        go_right = active & (matrix.indices[numpy.minimum(mid, matrix.indices.size - 1)] < cols)
        lo = numpy.where(go_right, mid + 1, lo)
        hi = numpy.where(active & ~go_right, mid, hi)
    return lo
