"""A linearly implicit Rosenbrock-W integrator for stiff bond-graph models (numpy and scipy only).

Why a W-method: its order does not depend on the Jacobian it is given, so the matrix ``A`` in
``W = I - h d A`` may be old. The contact scenes exploit that: their stiffness lives in the linear FEM
block and in per-node contact laws that change slowly, so one Jacobian and a handful of factorizations
serve hundreds of steps, where scipy's implicit methods re-evaluate and refactorise at every change.
The error estimate still controls the real error; a stale ``A`` only costs smaller steps, and a rejected
step with a stale ``A`` refreshes it.

The formula is the L-stable second-order pair of Shampine and Reichelt (1997) with a third-order error
estimate written for ``A`` in place of the exact Jacobian and without
the time-derivative term (a W-method treats t as a state with a zero column in ``A``). Step sizes are
snapped to a geometric ladder so that factorizations are reused when a step size recurs.

Kinematic rows are eliminated before factorising: a row i whose A-row has no entry in the other
eliminated rows (q' = M^-1 p of a C field, x' = v of a body) leaves a Schur complement about half the
size, which factorises several times faster.

This file is embedded verbatim in every generated module; it is also importable for tests.
"""

import numpy
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
from scipy.integrate import DenseOutput, OdeSolver

_D = 1.0 / (2.0 + numpy.sqrt(2.0))
_E32 = 6.0 + numpy.sqrt(2.0)
_LADDER = 2.0 ** 0.25  # step sizes are h_base * _LADDER**k
_DENSE_LIMIT = 250  # below this many states, dense LU
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 4.0


class RosenbrockW(OdeSolver):
    """Rosenbrock-W (2,3) with a reused Jacobian; an ``OdeSolver`` for ``scipy.integrate.solve_ivp``.

    ``jac`` is a callable ``jac(t, y)`` returning a dense array or a scipy.sparse matrix (or a constant
    matrix). Extra counters: ``n_accepted``, ``n_rejected``.
    """

    reuse = 8  # accepted steps after which one rejected step renews A (two in a row always do)

    def __init__(self, fun, t0, y0, t_bound, max_step=numpy.inf, rtol=1e-3, atol=1e-6, jac=None,
                 first_step=None, vectorized=False, **extraneous):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        if jac is None:
            raise ValueError("RosenbrockW needs the Jacobian (jac=...)")
        self.max_step = float(max_step)
        self.rtol, self.atol = float(rtol), numpy.asarray(atol, dtype=float)
        self._jac = jac if callable(jac) else (lambda t, y, _m=jac: _m)
        self.n_accepted = 0
        self.n_rejected = 0
        self.f = self.fun(self.t, self.y)
        self._refresh(self.t, self.y)
        if first_step is None:
            scale = self.atol + self.rtol * numpy.abs(self.y)
            d0 = numpy.sqrt(numpy.mean((self.y / scale) ** 2))
            d1 = numpy.sqrt(numpy.mean((self.f / scale) ** 2))
            h = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
            first_step = min(h, self.max_step, abs(t_bound - t0))
        self._h_base = float(first_step)
        self._rung = 0
        self._ends = None
        self._failures = 0

    # ------------------------------------------------------------------ linear algebra
    def _refresh(self, t, y):
        """Evaluate A = J(t, y) and split off the kinematic rows."""
        A = self._jac(t, y)
        self.njev += 1
        self._lu = {}
        self._fresh = True
        self._age = 0
        if not scipy.sparse.issparse(A) and self.n <= _DENSE_LIMIT:
            self._dense = numpy.asarray(A, dtype=float)
            return
        self._dense = None
        A = scipy.sparse.csr_matrix(A, dtype=float)
        candidates = numpy.flatnonzero(A.diagonal() == 0.0)
        keep = numpy.zeros(self.n, dtype=bool)
        keep[candidates] = True
        while True:  # drop rows until no eliminated row reads another eliminated row
            inner = A[keep][:, keep].tocoo()
            if inner.nnz == 0:
                break
            rows = numpy.flatnonzero(keep)
            keep[rows[numpy.unique(inner.row)]] = False
        self._q = numpy.flatnonzero(keep)
        self._r = numpy.flatnonzero(~keep)
        A_r = A[self._r]
        self._A_rr = A_r[:, self._r].tocsc()
        self._A_rq = A_r[:, self._q].tocsr()
        self._A_qr = A[self._q][:, self._r].tocsr()
        self._P = (self._A_rq @ self._A_qr).tocsc()
        self._I = scipy.sparse.identity(self._r.size, format="csc")

    def _solver(self, h):
        """A function b -> (I - h d A)^-1 b, cached per step size for the current A."""
        key = round(h, 15)
        solve = self._lu.get(key)
        if solve is not None:
            return solve
        c = h * _D
        self.nlu += 1
        if self._dense is not None:
            factor = scipy.linalg.lu_factor(numpy.eye(self.n) - c * self._dense)

            def solve(b, _f=factor):
                return scipy.linalg.lu_solve(_f, b)
        else:
            S = (self._I - c * self._A_rr - (c * c) * self._P).tocsc()
            lu = scipy.sparse.linalg.splu(S, permc_spec="MMD_AT_PLUS_A")
            r, q, A_rq, A_qr, n = self._r, self._q, self._A_rq, self._A_qr, self.n

            def solve(b, _lu=lu):
                z = numpy.empty(n)
                b_q = b[q]
                z_r = _lu.solve(b[r] + c * (A_rq @ b_q))
                z[r] = z_r
                z[q] = b_q + c * (A_qr @ z_r)
                return z
        if len(self._lu) >= 6:
            self._lu.pop(next(iter(self._lu)))
        self._lu[key] = solve
        return solve

    # ------------------------------------------------------------------ stepping
    def _error_norm(self, err, y_new):
        scale = self.atol + self.rtol * numpy.maximum(numpy.abs(self.y), numpy.abs(y_new))
        return float(numpy.sqrt(numpy.mean((err / scale) ** 2)))

    def _step_impl(self):
        t, y, f0 = self.t, self.y, self.f
        span = self.t_bound - t
        while True:
            h = min(self._h_base * _LADDER ** self._rung, self.max_step, abs(span))
            if h < 10 * numpy.abs(numpy.nextafter(t, self.direction * numpy.inf) - t):
                return False, f"step size fell below the resolution of t at t = {t:.6g}"
            hs = self.direction * h
            solve = self._solver(h)
            k1 = solve(f0)
            f1 = self.fun(t + 0.5 * hs, y + 0.5 * hs * k1)
            k2 = solve(f1 - k1) + k1
            y_new = y + hs * k2
            f2 = self.fun(t + hs, y_new)
            k3 = solve(f2 - _E32 * (k2 - f1) - 2.0 * (k1 - f0))
            error = self._error_norm(hs / 6.0 * (k1 - 2.0 * k2 + k3), y_new)
            if error <= 1.0 and numpy.all(numpy.isfinite(y_new)):
                break
            self.n_rejected += 1
            self._failures += 1
            if not self._fresh and (self._failures >= 2 or self._age >= self.reuse):  # an old A may fail
                self._refresh(t, y)
                continue
            factor = _MIN_FACTOR if not numpy.isfinite(error) else max(
                _MIN_FACTOR, _SAFETY * error ** (-1.0 / 3.0))
            self._rung += int(numpy.floor(numpy.log(factor) / numpy.log(_LADDER)))
        self.n_accepted += 1
        self._fresh = False
        self._failures = 0
        self._age += 1
        factor = _MAX_FACTOR if error == 0.0 else min(_MAX_FACTOR, _SAFETY * error ** (-1.0 / 3.0))
        step = int(numpy.floor(numpy.log(factor) / numpy.log(_LADDER)))
        if step < 0 or step >= 2:  # hysteresis: a step size (and its factorization) is kept a while
            self._rung += step
        self._ends = (y, f0)
        self.t, self.y, self.f = t + hs, y_new, f2
        return True, None

    def _dense_output_impl(self):
        y_old, f_old = self._ends
        return _Extension(self.t_old, self.t, y_old, f_old, self.y, self.f)


class _Extension(DenseOutput):
    """Cubic Hermite interpolation between the step's ends. The formula's own continuous extension is
    second order only with the exact Jacobian; this one needs none (f at both ends is computed anyway)."""

    def __init__(self, t_old, t, y_old, f_old, y_new, f_new):
        super().__init__(t_old, t)
        self.hs = t - t_old
        self.y_old, self.y_new = y_old, y_new
        self.slope_old, self.slope_new = self.hs * f_old, self.hs * f_new

    def _call_impl(self, t):
        s = (numpy.asarray(t) - self.t_old) / self.hs
        s2, s3 = s * s, s * s * s
        c_y0, c_f0 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
        c_y1, c_f1 = 3 * s2 - 2 * s3, s3 - s2
        if numpy.ndim(s) == 0:
            return c_y0 * self.y_old + c_f0 * self.slope_old + c_y1 * self.y_new + c_f1 * self.slope_new
        return (numpy.outer(self.y_old, c_y0) + numpy.outer(self.slope_old, c_f0)
                + numpy.outer(self.y_new, c_y1) + numpy.outer(self.slope_new, c_f1))
