"""A cheap Jacobian for large models whose structure is known (numpy and scipy only).

Why: the exact forward-mode Jacobian of a contact scene costs hundreds of rhs evaluations, while most of
its entries (the FEM block's) never change. The compiler records which entries can be non-zero and which
vary; here the constant ones are taken once from the exact Jacobian and the varying ones are differences
over groups of columns that share no row (Curtis, Powell and Reid), so a contact array of any size costs as
many rhs evaluations as a single contact node has states, plus one per shared state.

The differences are complex steps, Im f(y + i h e) / h, where the generated rhs carries a complex state
through (a probe checks; otherwise forward differences): exact to round-off, where forward differences are
off by 1e-6 of the largest entry, and in a mirror-symmetric scene that error is what breaks the symmetry.

Columns whose varying part is dense (a rigid body's states, which every lane reads) are groups of their
own. Rows whose varying part is dense (the body's momenta, which every lane pushes on) would join all their
columns into one group each; their entries outside the dense columns are left out instead. That makes the
result an approximation, which is what a W-method integrator is built to accept: its order does not depend
on the matrix, and a heavy body's coupling to light nodes is not what limits the step.
"""

import warnings

import numpy
import scipy.sparse

_SQRT_EPS = numpy.sqrt(numpy.finfo(float).eps)
_ComplexWarning = getattr(getattr(numpy, "exceptions", numpy), "ComplexWarning", Warning)
_COMPLEX_STEP = 1e-20  # relative; no cancellation, so any step far below the state's precision will do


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
        dense_row = numpy.bincount(v_rows, minlength=n) > limit
        dense_col = numpy.bincount(v_cols, minlength=n) > limit
        self.dropped_rows = numpy.flatnonzero(dense_row)
        self.dense_columns = numpy.flatnonzero(dense_col)
        # coloured: entries outside dense rows and dense columns; a dense column (a body every lane reads) is a
        # group of its own, which gives its entries in every row, dense ones included: the body's own
        # stiffness against the lanes stays in A. Left out: dense rows' entries in the other columns.
        colored = ~dense_row[v_rows] & ~dense_col[v_cols]
        alone = dense_col[v_cols]
        self.rows = numpy.concatenate([v_rows[colored], v_rows[alone]])
        self.cols = numpy.concatenate([v_cols[colored], v_cols[alone]])
        n_colored = int(colored.sum())
        self.colors = _greedy_coloring(self.rows[:n_colored], self.cols[:n_colored], n)
        order = numpy.argsort(self.colors[self.cols[:n_colored]], kind="stable")
        bounds = numpy.searchsorted(self.colors[self.cols[:n_colored]][order],
                                    numpy.arange(self.colors.max(initial=-1) + 2))
        self.groups = []
        for c in range(bounds.size - 1):
            entries = order[bounds[c]:bounds[c + 1]]
            self.groups.append((numpy.unique(self.cols[entries]), entries))
        for column in self.dense_columns:
            entries = n_colored + numpy.flatnonzero(self.cols[n_colored:] == column)
            self.groups.append((numpy.array([column]), entries))
        self.scale = numpy.maximum(numpy.abs(y0), 1e-6)
        self.complex_step = self._complex_step_works(t0, y0)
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
        values = numpy.empty(self.rows.size)
        if self.complex_step:
            for columns, entries in self.groups:
                values[entries] = self._complex_differences(t, y, columns, entries)
        else:
            f = self.fun(t, y) if f is None else f
            for columns, entries in self.groups:
                values[entries] = self._forward_differences(t, y, f, columns, entries)
        self.evaluations += len(self.groups)
        data = numpy.zeros(self._indices.size)
        data[self._constant_at] = self._constant_values
        data[self._varying_at] = values  # the structure's entries are distinct
        return scipy.sparse.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))

    def _forward_differences(self, t, y, f, columns, entries):
        step_size = _SQRT_EPS * numpy.maximum(numpy.abs(y[columns]), self.scale[columns])
        shifted = y.copy()
        shifted[columns] += step_size
        step = numpy.zeros(self.n)
        step[columns] = shifted[columns] - y[columns]  # the step actually taken, after rounding
        change = self.fun(t, shifted) - f - self.constant @ step
        return change[self.rows[entries]] / step[self.cols[entries]]

    def _complex_differences(self, t, y, columns, entries):
        """Im f(y + i h e) / h: the derivative without the cancellation of a difference, so to round-off.
        Why it matters: a forward difference turns the rhs's round-off into errors of 1e-8 in A, and in a
        mirror-symmetric scene that breaks the symmetry the exact solution keeps (Case 1's resting sphere
        then rolls off sideways: the rest state is unstable to it)."""
        step = numpy.zeros(self.n)
        step[columns] = _COMPLEX_STEP * numpy.maximum(numpy.abs(y[columns]), self.scale[columns])
        change = self.fun(t, y + 1j * step).imag - self.constant @ step
        return change[self.rows[entries]] / step[self.cols[entries]]

    def _complex_step_works(self, t0, y0):
        """Whether the rhs carries a complex step through (numpy kinks take the real part; math does
        not): every group's complex differences must match its forward differences."""
        if not self.groups:
            return False
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", _ComplexWarning)  # a complex value cast to real fails it
                return self._complex_matches_forward(t0, y0)
        except (TypeError, ValueError, _ComplexWarning):  # math, or a comparison, met a complex number
            return False

    def _complex_matches_forward(self, t0, y0):
        f0 = self.fun(t0, y0)
        for columns, entries in self.groups:
            exact = self._complex_differences(t0, y0, columns, entries)
            rough = self._forward_differences(t0, y0, f0, columns, entries)
            if not numpy.all(numpy.isfinite(exact)) or not numpy.allclose(
                    exact, rough, rtol=1e-4, atol=1e-6 * (1 + numpy.abs(rough).max(initial=0.0))):
                return False
        return True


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
