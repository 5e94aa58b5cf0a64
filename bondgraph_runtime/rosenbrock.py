"""A linearly implicit Rosenbrock-W integrator for stiff bond-graph models (numpy and scipy only).

Why a W-method: its order does not depend on the Jacobian it is given, so the matrix ``A`` in
``W = I - h g A`` may be old. The contact scenes exploit that: their stiffness lives in the linear FEM
block and in per-node contact laws that change slowly, so one Jacobian and a handful of factorizations
serve hundreds of steps, where scipy's implicit methods re-evaluate and refactorise at every change.
The error estimate still controls the real error; a stale ``A`` only costs smaller steps, and a rejected
step with a stale ``A`` refreshes it.

The formula is ROS34PW2 (Rang and Angermann 2005): third order with an embedded second-order
estimate, both W-methods, so the estimate stays valid for any A. It is used without the time-derivative
term (a W-method treats t as a state with a zero column in A). Factorizations are made for steps on a
ladder of powers of two and a few are kept per Jacobian; each serves steps within a window around its own
(see ``_solver``). Errors are measured in the max norm (see ``_error_norm``), and a step right after a
rejection does not grow.

`compile --standalone` inlines this file into the module.
"""

import numpy
import scipy.linalg
import scipy.sparse
from scipy.integrate import OdeSolver

from .hermite import HermiteStep
from .limits import DENSE_LU_MAX_STATES
from .linear import ShiftedSystem

# ROS34PW2 (Rang and Angermann, 2005): four stages, order 3 with an embedded order-2 solution, both for
# any matrix A (a W-method), stiffly accurate and L-stable. Standard form:
#   (I - h g A) k_i = f(y + h sum_j ALPHA_ij k_j) + h A sum_j GAMMA_ij k_j,   y_new = y + h sum_i B_i k_i
_G = 4.3586652150845900e-01
_ALPHA = numpy.array([[0.0, 0.0, 0.0, 0.0],
                      [8.7173304301691801e-01, 0.0, 0.0, 0.0],
                      [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 0.0]])
_GAMMA = numpy.array([[_G, 0.0, 0.0, 0.0],
                      [-8.7173304301691801e-01, _G, 0.0, 0.0],
                      [-9.0338057013044082e-01, 5.4180672388095326e-02, _G, 0.0],
                      [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, _G]])
_B = numpy.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, _G])
_B_EMBEDDED = numpy.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
# In the variables u = GAMMA k no product with A is needed: (I - h g A) u_i = g f(Y_i) - g sum_j<i C_ij u_j
# with Y_i = y + h sum_j<i A_ij u_j, y_new = y + h sum M_j u_j (Hairer and Wanner, IV.7).
_GAMMA_INV = numpy.linalg.inv(_GAMMA)
_STAGE_A = _ALPHA @ _GAMMA_INV
_STAGE_C = numpy.tril(_GAMMA_INV, -1)
_M = _B @ _GAMMA_INV
_M_ERROR = (_B - _B_EMBEDDED) @ _GAMMA_INV
_TIMES = _ALPHA.sum(axis=1)
_KAPPA = (0.8, 2.5)  # a factorization for step h_lu serves steps h with h_lu / h in this range
_LADDER = 2.0  # factorizations are made for steps on the ladder h_lu = 2^k: one serves h_lu/2.5 .. h_lu/0.8
_HEADROOM = 1.25  # a new factorization is made for the first rung at or above this many times the step
_KEPT = 4  # factorizations kept per Jacobian (a step cut at a kink and regrown reuses the ones it left)
_WORTH_REFACTORING = 1.6  # a step may outgrow the factorizations only by this much more than they serve
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 4.0
GAVE_UP = "the step was rejected as often as give_up allows"


class RosenbrockW(OdeSolver):
    """Rosenbrock-W (3,2) with a reused Jacobian; an ``OdeSolver`` for ``scipy.integrate.solve_ivp``.

    ``jac`` is a callable ``jac(t, y)`` returning a dense array or a scipy.sparse matrix (or a constant
    matrix). ``like``: an earlier RosenbrockW on the same Jacobian, whose linear system's structure this one
    reuses. Extra counters: ``n_accepted``, ``n_rejected``.
    """

    # When a rejected step renews A (``_stale``): one rejection after ``reuse`` accepted steps (a stale A limits
    # the step), two in a row after ``settled``, ``repeats`` in a row always (two in a row mostly mark a contact
    # kink inside the step, which a new A does not help). Measurements: docs/benchmarks/choices.md.
    reuse = 30
    settled = 10
    repeats = 3
    #: rejections of one step after which the step fails (GAVE_UP) instead of being retried; None: never
    #: (AutoRKC's probe asks whether one step of a given size is accepted)
    give_up = None

    def __init__(self, fun, t0, y0, t_bound, max_step=numpy.inf, rtol=1e-3, atol=1e-6, jac=None,
                 first_step=None, vectorized=False, norm="max", like=None, **extraneous):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        if jac is None:
            raise ValueError("RosenbrockW needs the Jacobian (jac=...)")
        if like is not None and getattr(like, "_system", None) is not None:
            self._system = like._system
        self.max_step = float(max_step)
        if norm not in ("max", "rms"):
            raise ValueError(f"norm must be 'max' or 'rms', got {norm!r}")
        self._norm = norm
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
        self.h = float(first_step)
        self._ends = None
        self._failures = 0

    # ------------------------------------------------------------------ linear algebra
    def _refresh(self, t, y):
        """Evaluate A = J(t, y) and work out the structure of I - c A (see linear.py)."""
        A = self._jac(t, y, self.f) if getattr(self._jac, "wants_rhs", False) else self._jac(t, y)
        self.njev += 1
        self._factors = {}  # ladder level k -> solver for W = I - 2^k g A; insertion order is recency
        self._fresh = True
        self._age = 0
        if not scipy.sparse.issparse(A) and self.n <= DENSE_LU_MAX_STATES:
            self._dense = numpy.asarray(A, dtype=float)
            return
        self._dense = None
        self._system = ShiftedSystem(A, like=getattr(self, "_system", None))  # same pattern: reuse its structure

    def _solver(self, h):
        """A function b -> W^-1 b, W = I - h_lu g A, with h_lu / h within _KAPPA.

        Reusing W built for another step h_lu is the W-method with A scaled by h_lu / h: still third
        order, with a valid error estimate, and stable: the formula's stability function stays in the unit
        disc of the left half-plane for scales from 0.8 to 3 (checked in the tests). Factorizations are made
        for h_lu on a ladder of powers of two and a few are kept, so a step cut short at a contact kink and
        grown again finds the factorizations it used before."""
        for level in reversed(self._factors):
            if _KAPPA[0] * h <= _LADDER ** level <= _KAPPA[1] * h:
                solve = self._factors.pop(level)
                self._factors[level] = solve  # most recently used last
                return solve
        # the rung at or above 1.25 h (below 2.5 h): it serves this step, smaller ones down to h / 2 and
        # larger ones, as the step grows back after a cut, up to 1.56 h at least
        level = int(numpy.ceil(numpy.log(_HEADROOM * h) / numpy.log(_LADDER)))
        c = _LADDER ** level * _G
        self.nlu += 1
        if self._dense is not None:
            factor = scipy.linalg.lu_factor(numpy.eye(self.n) - c * self._dense)

            def solve(b, _f=factor):
                return scipy.linalg.lu_solve(_f, b)
        else:
            solve = self._system.factor(c)
        if len(self._factors) >= _KEPT:
            del self._factors[next(iter(self._factors))]
        self._factors[level] = solve
        return solve

    def _largest_served(self):
        """The largest step a kept factorization serves."""
        return max(_LADDER ** level for level in self._factors) / _KAPPA[0] if self._factors else 0.0

    # ------------------------------------------------------------------ stepping
    def _error_norm(self, err, y_new):
        """The max norm by default. Why: an RMS over thousands of FEM states lets the few states of a rigid
        body, which a contact scene is judged by, carry errors sqrt(n) times their tolerance."""
        scaled = err / (self.atol + self.rtol * numpy.maximum(numpy.abs(self.y), numpy.abs(y_new)))
        if self._norm == "max":
            return float(numpy.max(numpy.abs(scaled)))
        return float(numpy.sqrt(numpy.mean(scaled ** 2)))

    def _step_impl(self):
        t, y, f0 = self.t, self.y, self.f
        while True:
            h = min(self.h, self.max_step)  # the controller's step; a remnant before t_bound may be shorter
            if h < 10 * numpy.abs(numpy.nextafter(t, self.direction * numpy.inf) - t):
                return False, f"step size fell below the resolution of t at t = {t:.6g}"
            last = h >= abs(self.t_bound - t)
            if last:
                h = abs(self.t_bound - t)
            hs = self.direction * h
            t_new = self.t_bound if last else t + hs  # the last step ends on t_bound exactly
            solve = self._solver(h)
            u = numpy.empty((4, self.n))  # the stages; combinations of them are single matrix products
            for i in range(4):
                if i == 0:
                    f_i = f0
                else:
                    f_i = self.fun(t + _TIMES[i] * hs, y + hs * (_STAGE_A[i, :i] @ u[:i]))
                u[i] = solve(_G * (f_i - _STAGE_C[i, :i] @ u[:i]))
            y_new = y + hs * (_M @ u)
            error = self._error_norm(hs * (_M_ERROR @ u), y_new)
            if error <= 1.0 and numpy.all(numpy.isfinite(y_new)):
                f_new = self.fun(t + hs, y_new)  # the next step's first stage, and the interpolant's end slope
                if numpy.isfinite(f_new.sum()) or numpy.all(numpy.isfinite(f_new)):
                    break
                error = numpy.inf  # rhs fails at the new state (e.g. outside its domain): reject the step
            self.n_rejected += 1
            self._failures += 1
            if self.give_up is not None and self._failures >= self.give_up:
                self._failures = 0
                return False, GAVE_UP
            if self._stale():
                self._refresh(t, y)
                continue
            self.h = h * (_MIN_FACTOR if not numpy.isfinite(error) else max(
                _MIN_FACTOR, _SAFETY * error ** (-1.0 / 3.0)))
        self.n_accepted += 1
        self._fresh = False
        rejected = self._failures > 0
        self._failures = 0
        self._age += 1
        proposed = h * (_MAX_FACTOR if error == 0.0 else min(_MAX_FACTOR, _SAFETY * error ** (-1.0 / 3.0)))
        if rejected:
            proposed = min(proposed, h)  # just past a rejection (a kink, usually): do not grow into the next
        top = self._largest_served()
        if proposed > top and proposed < _WORTH_REFACTORING * top:
            proposed = top  # a factorization costs several steps: grow only when it pays
        self.h = proposed
        self._ends = (y, f0)
        self.t, self.y = t_new, y_new
        self.f = f_new
        return True, None

    def _stale(self) -> bool:
        """Whether the rejections so far of this step call for a new A (see ``reuse``)."""
        if self._fresh:
            return False
        return (self._failures >= self.repeats or (self._failures >= 2 and self._age >= self.settled)
                or self._age >= self.reuse)

    def _dense_output_impl(self):
        # Hermite, not the formula's own continuous extension: that one is second order only with the exact A
        y_old, f_old = self._ends
        return HermiteStep(self.t_old, self.t, y_old, f_old, self.y, self.f)
