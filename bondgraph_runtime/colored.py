"""A cheap Jacobian for large models whose structure is known (numpy and scipy only).

Why: the exact forward-mode Jacobian of a contact scene costs hundreds of rhs evaluations, while most of
its entries (the FEM block's) never change. The compiler records which entries can be non-zero and which
vary; here the constant ones are taken once and the varying ones at every call, as differences over groups
of columns that share no row (Curtis, Powell and Reid), so a contact array of any size costs as
many rhs evaluations as a single contact node has states, plus one per shared state.

The differences are complex steps, Im f(y + i h e) / h, where the generated rhs carries a complex state
through (a probe checks; otherwise forward differences): exact to round-off, where forward differences are
off by 1e-6 of the largest entry, and in a mirror-symmetric scene that error is what breaks the symmetry.

Columns whose varying part is dense (a rigid body's states, which every lane reads) are groups of their
own. Rows whose varying part is dense (the body's momenta, which every lane pushes on) would join all their
columns into one group each. Where the compiler found such a row to be a weighted sum over lane variables
(``LaneTerms``: the body's force, summed over the contact lanes), its entries are recovered from those
variables, which rhs hands out: the colours are chosen so that each lane of each summed variable sees one
column of a group, so the lane's complex step is that column's derivative. Without such a recipe a dense
row's entries outside the dense columns are left out. Why recover them: left out, they leave the body's
stiffness against the contact springs explicit, and a resting sphere's steps are rejected at the stability
limit.
"""

import warnings

import numpy
import scipy.sparse

from .limits import dense_row_threshold

_SQRT_EPS = numpy.sqrt(numpy.finfo(float).eps)
_ComplexWarning = getattr(getattr(numpy, "exceptions", numpy), "ComplexWarning", Warning)
_COMPLEX_STEP = 1e-20  # relative; no cancellation, so any step far below the state's precision will do


class LaneTerms:
    """How dense scalar rows follow from lane variables: ``row = sum_k weight_k * sum(term_k) + (terms in
    scalar states only)``, one (row, term, weight) per recipe entry; and the pattern of every term: each
    (term, lane, column) where d term[lane] / d x[column] can be non-zero; ``rest_cols``: the states the rows
    read besides the sums (their columns become groups of their own, so those entries are exact in full).
    rhs(t, x, terms) appends the terms' values to the list ``terms``."""

    def __init__(self, sizes, term_index, term_lane, term_col, recipe_row, recipe_term, recipe_weight,
                 rest_cols=()):
        sizes = numpy.asarray(sizes, dtype=numpy.int64)
        self.sizes = sizes
        self.starts = numpy.concatenate([[0], numpy.cumsum(sizes)])
        self.term_index = numpy.asarray(term_index, dtype=numpy.int64)
        self.position = self.starts[self.term_index] + numpy.asarray(term_lane, dtype=numpy.int64)
        self.term_col = numpy.asarray(term_col, dtype=numpy.int64)
        self.recipe_row = numpy.asarray(recipe_row, dtype=numpy.int64)
        self.recipe_term = numpy.asarray(recipe_term, dtype=numpy.int64)
        self.recipe_weight = numpy.asarray(recipe_weight, dtype=float)
        self.rest_cols = numpy.asarray(rest_cols, dtype=numpy.int64)

    def values(self, terms):
        """The terms handed out by rhs, one array (lane variables may be printed as scalars when constant)."""
        return numpy.concatenate([numpy.broadcast_to(numpy.asarray(v), (int(k),))
                                  for v, k in zip(terms, self.sizes)])

    def weights(self, rows, cols):
        """A sparse matrix from the terms' lanes (columns) to the entries (rows[i], cols[i]): the weight of
        term k's lane l in entry (r, c) when r sums term k and its lane l reads column c."""
        by_entry = {(int(r), int(c)): i for i, (r, c) in enumerate(zip(rows, cols))}
        width = int(self.starts[-1])
        e_rows, e_cols, e_vals = [], [], []
        for r, k, w in zip(self.recipe_row, self.recipe_term, self.recipe_weight):
            mine = self.term_index == k
            for position, c in zip(self.position[mine], self.term_col[mine]):
                i = by_entry.get((int(r), int(c)))
                if i is not None:
                    e_rows.append(i)
                    e_cols.append(position)
                    e_vals.append(w)
        return scipy.sparse.csr_matrix((e_vals, (e_rows, e_cols)), shape=(len(rows), width))


class ColoredJacobian:
    """``jac(t, y, f=None)``: the constant entries (taken once) plus coloured differences."""

    wants_rhs = True  # the integrator passes f(t, y), which it has already

    def __init__(self, fun, exact, rows, cols, varying, t0, y0, dense_row_limit=None, lane_terms=None):
        y0 = numpy.asarray(y0, dtype=float)
        n = y0.size
        self.fun, self.n = fun, n
        self.evaluations = 0
        rows, cols, varying = numpy.asarray(rows), numpy.asarray(cols), numpy.asarray(varying, dtype=bool)
        c_rows, c_cols = rows[~varying], cols[~varying]
        v_rows, v_cols = rows[varying], cols[varying]
        limit = dense_row_limit or dense_row_threshold(n)
        dense_row = numpy.bincount(v_rows, minlength=n) > limit
        dense_col = numpy.bincount(v_cols, minlength=n) > limit
        self.scale = numpy.maximum(numpy.abs(y0), 1e-6)
        constant = self._constant_values(exact, rows, cols, c_rows, c_cols, dense_row, dense_col, t0, y0)
        self.constant = scipy.sparse.csr_matrix((constant, (c_rows, c_cols)), shape=(n, n))
        summed = numpy.zeros(n, dtype=bool)
        if lane_terms is not None:
            summed[lane_terms.recipe_row] = True
        recovered_row = dense_row & summed
        self.lane_terms = lane_terms if recovered_row.any() else None
        self.recovered_rows = numpy.flatnonzero(recovered_row)
        self.dropped_rows = numpy.flatnonzero(dense_row & ~summed)
        dense_col = dense_col.copy()  # from here: the columns that are groups of their own
        if self.lane_terms is not None:
            dense_col[self.lane_terms.rest_cols] = True  # what the summed rows read besides the sums
        self.dense_columns = numpy.flatnonzero(dense_col)
        # coloured: entries outside dense rows and dense columns; a dense column (a body every lane reads) is a
        # group of its own, which gives its entries in every row, dense ones included: the body's own
        # stiffness against the lanes stays in A. Recovered: the summed dense rows' other entries, from the
        # lane terms. Left out: the other dense rows' entries in the other columns.
        colored = ~dense_row[v_rows] & ~dense_col[v_cols]
        recovered = recovered_row[v_rows] & ~dense_col[v_cols]
        alone = dense_col[v_cols]
        self.rows = numpy.concatenate([v_rows[colored], v_rows[recovered], v_rows[alone]])
        self.cols = numpy.concatenate([v_cols[colored], v_cols[recovered], v_cols[alone]])
        n_colored, n_recovered = int(colored.sum()), int(recovered.sum())
        conflict_rows, conflict_cols = self.rows[:n_colored], self.cols[:n_colored]
        if self.lane_terms is not None:  # each term's lanes are rows too: no lane may see two columns of a colour
            reads = ~dense_col[self.lane_terms.term_col]
            conflict_rows = numpy.concatenate([conflict_rows, n + self.lane_terms.position[reads]])
            conflict_cols = numpy.concatenate([conflict_cols, self.lane_terms.term_col[reads]])
            weights = self.lane_terms.weights(self.rows[n_colored:n_colored + n_recovered],
                                              self.cols[n_colored:n_colored + n_recovered])
        self.colors = _greedy_coloring(conflict_rows, conflict_cols, n)
        order = numpy.argsort(self.colors[self.cols[:n_colored]], kind="stable")
        bounds = numpy.searchsorted(self.colors[self.cols[:n_colored]][order],
                                    numpy.arange(self.colors.max(initial=-1) + 2))
        recovered_colors = self.colors[self.cols[n_colored:n_colored + n_recovered]]
        self.groups = []
        for c in range(bounds.size - 1):
            entries = order[bounds[c]:bounds[c + 1]]
            columns = numpy.unique(self.cols[entries])
            sums = None
            if n_recovered:
                mine = numpy.flatnonzero(recovered_colors == c)
                columns = numpy.union1d(columns, self.cols[n_colored + mine])
                sums = (n_colored + mine, weights[mine]) if mine.size else None
            self.groups.append((columns, entries, sums))
        for column in self.dense_columns:
            entries = n_colored + n_recovered + numpy.flatnonzero(self.cols[n_colored + n_recovered:] == column)
            self.groups.append((numpy.array([column]), entries, None))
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

    def _constant_values(self, exact, rows, cols, c_rows, c_cols, dense_row, dense_col, t0, y0):
        """The constant entries' values: by complex steps over a colouring of every entry outside the dense
        rows (a dense column is a group of its own), checked against forward differences; where that cannot
        be done (rhs takes no complex step, or a dense row has a constant entry), from ``exact(t0, y0)``.
        Why: on a contact scene the colouring costs a fraction of the exact program's first call."""
        n = self.n
        inside = ~dense_row[c_rows] & ~dense_col[c_cols]
        if c_rows.size and not (inside | dense_col[c_cols]).all():
            return self._exact_values(exact, c_rows, c_cols, t0, y0)
        keep = ~dense_row[rows] & ~dense_col[cols]
        colors = _greedy_coloring(rows[keep], cols[keep], n)
        colors[dense_col] = colors.max(initial=-1) + 1 + numpy.arange(int(dense_col.sum()))
        values = numpy.empty(c_rows.size)
        rough = numpy.empty(c_rows.size)
        f0 = self.fun(t0, y0)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", _ComplexWarning)
                for color in numpy.unique(colors[c_cols]):
                    columns = numpy.flatnonzero(colors == color)
                    at = numpy.flatnonzero(colors[c_cols] == color)
                    step = numpy.zeros(n)
                    step[columns] = _COMPLEX_STEP * self.scale[columns]
                    values[at] = self.fun(t0, y0 + 1j * step).imag[c_rows[at]] / step[c_cols[at]]
                    shifted = y0.copy()
                    shifted[columns] += _SQRT_EPS * self.scale[columns]
                    taken = shifted - y0
                    rough[at] = (self.fun(t0, shifted) - f0)[c_rows[at]] / taken[c_cols[at]]
        except (TypeError, ValueError, _ComplexWarning):
            return self._exact_values(exact, c_rows, c_cols, t0, y0)
        if not (numpy.all(numpy.isfinite(values)) and numpy.allclose(
                values, rough, rtol=1e-4, atol=1e-6 * (1 + numpy.abs(rough).max(initial=0.0)))):
            return self._exact_values(exact, c_rows, c_cols, t0, y0)
        return values

    @staticmethod
    def _exact_values(exact, c_rows, c_cols, t0, y0):
        J0 = scipy.sparse.csr_matrix(exact(t0, y0))
        return numpy.asarray(J0[c_rows, c_cols]).ravel() if c_rows.size else numpy.zeros(0)

    @property
    def n_groups(self) -> int:
        return len(self.groups)

    def __call__(self, t, y, f=None):
        values = numpy.empty(self.rows.size)
        if self.complex_step:
            for group in self.groups:
                self._complex_differences(t, y, group, values)
        else:
            base = self._base(t, y, f)
            for group in self.groups:
                self._forward_differences(t, y, base, group, values)
        self.evaluations += len(self.groups)
        data = numpy.zeros(self._indices.size)
        data[self._constant_at] = self._constant_values
        data[self._varying_at] = values  # the structure's entries are distinct
        return scipy.sparse.csr_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))

    def _evaluate(self, t, y):
        """(rhs, the lane terms' values or None)."""
        if self.lane_terms is None:
            return self.fun(t, y), None
        terms = []
        out = self.fun(t, y, terms)
        return out, self.lane_terms.values(terms)

    def _base(self, t, y, f):
        """What forward differences start from: f(t, y), and the lane terms there."""
        if self.lane_terms is None:
            return (self.fun(t, y) if f is None else f), None
        return self._evaluate(t, y)

    def _forward_differences(self, t, y, base, group, values):
        columns, entries, sums = group
        step_size = _SQRT_EPS * numpy.maximum(numpy.abs(y[columns]), self.scale[columns])
        shifted = y.copy()
        shifted[columns] += step_size
        step = numpy.zeros(self.n)
        step[columns] = shifted[columns] - y[columns]  # the step actually taken, after rounding
        out, terms = self._evaluate(t, shifted) if sums is not None else (self.fun(t, shifted), None)
        change = out - base[0] - self.constant @ step
        values[entries] = change[self.rows[entries]] / step[self.cols[entries]]
        if sums is not None:
            at, weights = sums
            values[at] = (weights @ (terms - base[1])) / step[self.cols[at]]

    def _complex_differences(self, t, y, group, values):
        """Im f(y + i h e) / h: the derivative without the cancellation of a difference, so to round-off.
        Why it matters: a forward difference turns the rhs's round-off into errors of 1e-8 in A, and in a
        mirror-symmetric scene that breaks the symmetry the exact solution keeps (Case 1's resting sphere
        then rolls off sideways: the rest state is unstable to it)."""
        columns, entries, sums = group
        step = numpy.zeros(self.n)
        step[columns] = _COMPLEX_STEP * numpy.maximum(numpy.abs(y[columns]), self.scale[columns])
        out, terms = self._evaluate(t, y + 1j * step) if sums is not None else (self.fun(t, y + 1j * step), None)
        change = out.imag - self.constant @ step
        values[entries] = change[self.rows[entries]] / step[self.cols[entries]]
        if sums is not None:
            at, weights = sums
            values[at] = (weights @ terms.imag) / step[self.cols[at]]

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
        base = self._base(t0, y0, None)
        exact, rough = numpy.zeros(self.rows.size), numpy.zeros(self.rows.size)
        for group in self.groups:
            self._complex_differences(t0, y0, group, exact)
            self._forward_differences(t0, y0, base, group, rough)
        return bool(numpy.all(numpy.isfinite(exact)) and numpy.allclose(
            exact, rough, rtol=1e-4, atol=1e-6 * (1 + numpy.abs(rough).max(initial=0.0))))


def _greedy_coloring(rows, cols, n):
    """Colour n columns so that no two of one colour share a row (largest degree first)."""
    if rows.size == 0:
        return numpy.zeros(n, dtype=numpy.int64)
    V = scipy.sparse.csc_matrix((numpy.ones(rows.size), (rows, cols)), shape=(int(rows.max()) + 1, n))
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
