"""RKC, the explicit Runge-Kutta-Chebyshev method, for models stiff along the negative real axis (numpy and
scipy only).

Why: the contact scenes are stiff through their FEM block's stiffness-proportional damping, whose fastest
modes are overdamped (real eigenvalues near -6e4 1/s on the 35x4x3 block). A method with a fixed stability
region (RK45) takes the steps that region allows whatever the tolerance. RKC's s stages reach about
-0.65 s^2 along the real axis, so the number of rhs calls grows with the square root of the stiffness. It
needs no Jacobian and no linear algebra, and as an explicit method it keeps a symmetric scene symmetric.

The formula is the damped second-order RKC of Sommeijer, Shampine and Verwer, "RKC: an explicit solver for
parabolic PDEs" (J. Comput. Appl. Math. 88, 1998), with their local error estimate, their stage count and
their step controller. The spectral radius comes from a nonlinear power iteration on f, renewed every 25
steps and after a rejection. Errors are measured in the max norm by default, as RosenbrockW's are.
`codegen/templates/bg_rkc.c` takes the same steps in C; `compile --standalone` inlines this file.
"""

import functools

import numpy
from scipy.integrate import OdeSolver

from .hermite import HermiteStep

RKC_DAMPING = 2.0 / 13.0  # eps: the stability polynomial stays below 1 - eps/3 inside its interval
RKC_MAX_STAGES = 250
RKC_RHO_SAFETY = 1.2  # the power iteration approaches the spectral radius from below
RKC_RHO_EVERY = 25  # accepted steps between estimates
_RKC_POWER_ITERATIONS, _RKC_POWER_TOLERANCE = 50, 0.01
_RKC_MIN_FACTOR, _RKC_MAX_FACTOR, _RKC_SAFETY = 0.1, 10.0, 0.8
RKC_NO_RADIUS = "no spectral radius: rhs is not finite about the state at t = {t:.6g}"


@functools.lru_cache(maxsize=None)
def rkc_coefficients(s):
    """(mu, nu, mu_tilde, gamma_tilde, c) of the s-stage recurrence, arrays indexed by stage j = 0..s:

        Y_1 = y + mu_tilde_1 h f(y)
        Y_j = (1 - mu_j - nu_j) y + mu_j Y_{j-1} + nu_j Y_{j-2} + mu_tilde_j h f(Y_{j-1}) + gamma_tilde_j h f(y)

    (the integrator runs it on Y_j - y), and c_j, the time of stage j in units of h.

    >>> mu, nu, mu_tilde, gamma_tilde, c = rkc_coefficients(4)
    >>> round(float(c[4]), 12), bool(rkc_stability(4, -9.8) < 1)
    (1.0, True)
    """
    w0 = 1.0 + RKC_DAMPING / (s * s)
    t, dt, d2t = numpy.zeros(s + 1), numpy.zeros(s + 1), numpy.zeros(s + 1)  # Chebyshev T_j and derivatives at w0
    t[0], t[1], dt[1] = 1.0, w0, 1.0
    for j in range(2, s + 1):
        t[j] = 2.0 * w0 * t[j - 1] - t[j - 2]
        dt[j] = 2.0 * t[j - 1] + 2.0 * w0 * dt[j - 1] - dt[j - 2]
        d2t[j] = 4.0 * dt[j - 1] + 2.0 * w0 * d2t[j - 1] - d2t[j - 2]
    w1 = dt[s] / d2t[s]
    b = numpy.empty(s + 1)
    b[2:] = d2t[2:] / dt[2:] ** 2
    b[0] = b[1] = b[2]
    a = 1.0 - b * t
    mu, nu, mu_tilde, gamma_tilde, c = (numpy.zeros(s + 1) for _ in range(5))
    mu_tilde[1] = b[1] * w1
    c[1] = mu_tilde[1]
    for j in range(2, s + 1):
        mu[j] = 2.0 * b[j] * w0 / b[j - 1]
        nu[j] = -b[j] / b[j - 2]
        mu_tilde[j] = 2.0 * b[j] * w1 / b[j - 1]
        gamma_tilde[j] = -a[j - 1] * mu_tilde[j]
        c[j] = mu[j] * c[j - 1] + nu[j] * c[j - 2] + mu_tilde[j] + gamma_tilde[j]
    return mu, nu, mu_tilde, gamma_tilde, c


def rkc_stability(s, z):
    """The s-stage formula's amplification factor |R(z)| for y' = lambda y, z = h lambda (array or scalar)."""
    mu, nu, mu_tilde, gamma_tilde, _ = rkc_coefficients(s)
    z = numpy.asarray(z, dtype=complex)
    before, last = numpy.ones_like(z), 1.0 + mu_tilde[1] * z
    for j in range(2, s + 1):
        before, last = last, ((1.0 - mu[j] - nu[j]) + mu[j] * last + nu[j] * before + mu_tilde[j] * z * last
                              + gamma_tilde[j] * z)
    return numpy.abs(last)


def rkc_start_vector(n, shift=0):
    """A deterministic vector with a share in every mode, the power iteration's start: (i + shift) times the
    golden ratio, modulo 1, minus a half (a smooth start such as f would find a mesh's fastest modes slowly).

    >>> rkc_start_vector(3).round(3).tolist()
    [-0.5, 0.118, -0.264]
    """
    return numpy.fmod((numpy.arange(n) + shift) * 0.6180339887498949, 1.0) - 0.5


def rkc_stages(h, rho):
    """The stage count for step h at spectral radius rho (the paper's: s^2 about 1.54 h rho, at least 2, at
    most RKC_MAX_STAGES)."""
    return min(RKC_MAX_STAGES, max(2, 1 + int(numpy.sqrt(1.0 + 1.54 * h * rho))))


def rkc_stage_cap(rho):
    """The longest step RKC_MAX_STAGES stages span at spectral radius rho."""
    return 0.99 * (RKC_MAX_STAGES * RKC_MAX_STAGES - 1.0) / (1.54 * rho)


def rkc_settings(rtol, atol, n, max_step, first_step, t0, t_bound, norm):
    """(rtol, atol as n floats, max_step, first_step) checked as scipy's solvers check them: rtol at least
    100 machine epsilons, atol non-negative, max_step and first_step positive, first_step within the interval;
    and the norm "max" or "rms"."""
    if norm not in ("max", "rms"):
        raise ValueError(f"norm must be 'max' or 'rms', got {norm!r}")
    rtol = max(float(rtol), 100 * numpy.finfo(float).eps)
    atol = numpy.asarray(atol, dtype=float)
    if atol.ndim > 0 and atol.shape != (n,):
        raise ValueError(f"atol must be a number or {n} numbers, got shape {atol.shape}")
    if numpy.any(atol < 0):
        raise ValueError("atol must be non-negative")
    max_step = float(max_step)
    if not max_step > 0:
        raise ValueError("max_step must be positive")
    if first_step is not None:
        first_step = float(first_step)
        if not first_step > 0 or first_step > abs(t_bound - t0):
            raise ValueError("first_step must be positive and within the interval")
    return rtol, numpy.ascontiguousarray(numpy.broadcast_to(atol, (n,))), max_step, first_step


def rkc_norm2(v):
    """The Euclidean norm summed in order, as bg_rkc.c sums it (numpy's sums are pairwise or BLAS's)."""
    return float(numpy.sqrt(numpy.add.accumulate(v * v)[-1])) if v.size else 0.0


class RKC(OdeSolver):
    """Runge-Kutta-Chebyshev (second order, damped); an ``OdeSolver`` for ``scipy.integrate.solve_ivp``.

    ``norm``: "max" (the default) or "rms", over the states' errors scaled by atol + rtol |y|. Extra counters:
    ``n_rejected``, ``n_spectral`` (spectral radius estimates), ``nfev_spectral`` (their rhs calls, in nfev too),
    ``most_stages``. ``spectral_radius`` is the last estimate, safety factor included.
    """

    def __init__(self, fun, t0, y0, t_bound, max_step=numpy.inf, rtol=1e-3, atol=1e-6, first_step=None,
                 vectorized=False, norm="max", **extraneous):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        if self.direction < 0:
            raise ValueError("RKC integrates forward in time only")
        self.rtol, self.atol, self.max_step, first_step = rkc_settings(rtol, atol, self.n, max_step, first_step,
                                                                       t0, t_bound, norm)
        self._norm = norm
        self.n_rejected = self.n_spectral = self.nfev_spectral = self.most_stages = 0
        self.f = self.fun(self.t, self.y)
        self._direction_vector = None
        self._since = RKC_RHO_EVERY  # accepted steps since the last estimate
        self.spectral_radius = self._estimate_radius(self.t, self.y, self.f)
        if self.spectral_radius is None:
            raise ValueError(RKC_NO_RADIUS.format(t=t0))
        self.h = first_step if first_step is not None else self._first_step()
        self._previous = None  # (h, error) of the last accepted step, for the step controller
        self._ends = None

    def _first_step(self):
        """At most 1/rho (the paper's start), and at most the step whose Euler error h^2 |y''| / 2 is a tenth of
        the tolerance, with y'' from one difference of f."""
        h = min(self.max_step, self.t_bound - self.t, 1.0 / self.spectral_radius)
        h = max(h, 10 * numpy.abs(numpy.nextafter(self.t, numpy.inf) - self.t))
        scale = self.atol + self.rtol * numpy.abs(self.y)
        curvature = self._norm_of((self.fun(self.t + h, self.y + h * self.f) - self.f) / scale) / h
        if curvature > 0.0 and numpy.isfinite(curvature):
            h = min(h, float(numpy.sqrt(0.2 / curvature)))
        return float(h)

    def _norm_of(self, scaled):
        if self._norm == "max":
            return float(numpy.max(numpy.abs(scaled)))
        return float(numpy.sqrt(numpy.add.accumulate(scaled * scaled)[-1] / self.n))

    def _estimate_radius(self, t, y, f):
        """A nonlinear power iteration on f about (t, y): |f(y + v) - f(y)| / |v| for a small v turned towards
        the dominant eigenvector, started from the last estimate's vector (rkc_start_vector the first time).
        Converged, the last estimate; not (a defective or nilpotent Jacobian), the largest one seen; None when
        rhs is never finite there."""
        v = self._direction_vector if self._direction_vector is not None else rkc_start_vector(self.n)
        size = rkc_norm2(v)
        y_norm = rkc_norm2(y)
        small = numpy.sqrt(numpy.finfo(float).eps)
        radius = y_norm * small if y_norm > 0.0 else small  # |v|
        v = v * (radius / size)
        estimate, largest, converged, seen = 0.0, 0.0, False, False
        for iteration in range(_RKC_POWER_ITERATIONS):
            difference = self.fun(t, y + v) - f
            self.nfev_spectral += 1
            length = rkc_norm2(difference)
            if numpy.isfinite(length):
                previous, estimate, seen = estimate, length / radius, True
                largest = max(largest, estimate)
                if iteration >= 1 and abs(estimate - previous) <= _RKC_POWER_TOLERANCE * estimate:
                    converged = True
                    break
            if length == 0.0 or not numpy.isfinite(length):  # a direction f does not see: try another one
                difference = rkc_start_vector(self.n, iteration + 1)
                length = rkc_norm2(difference)
            v = difference * (radius / length)
        self._direction_vector = v
        self.n_spectral += 1
        self._since = 0
        if not seen:
            return None
        return RKC_RHO_SAFETY * max(estimate if converged else largest, 1e-300)

    def _stage_sweep(self, t, y, f0, h, s):
        """The new state after one step of s stages, the recurrence run on the increments D_j = Y_j - y:
        a state whose rate is zero stays exactly where it is (the affine combination of Y_j would move it by
        round-off, which breaks a scene's mirror symmetry in the sphere's absolute position)."""
        mu, nu, mu_tilde, gamma_tilde, c = rkc_coefficients(s)
        hf0 = h * f0
        before, last = 0.0, mu_tilde[1] * hf0
        for j in range(2, s + 1):
            f_last = self.fun(t + c[j - 1] * h, y + last)
            before, last = last, (mu[j] * last + nu[j] * before + (mu_tilde[j] * h) * f_last
                                  + gamma_tilde[j] * hf0)
        return y + last

    def _step_impl(self):
        t, y, f0 = self.t, self.y, self.f
        min_step = 10 * numpy.abs(numpy.nextafter(t, numpy.inf) - t)
        rejected = False
        while True:
            if self._since >= RKC_RHO_EVERY:
                radius = self._estimate_radius(t, y, f0)
                if radius is None:
                    return False, RKC_NO_RADIUS.format(t=t)
                self.spectral_radius = radius
            h = min(self.h, self.max_step, rkc_stage_cap(self.spectral_radius))
            if not rejected:
                h = max(h, min_step)  # as scipy's: a remnant of a few ulps is still a step
            elif h < min_step:
                return False, f"step size fell below the resolution of t at t = {t:.6g}"
            t_new = t + h
            if t_new > self.t_bound:
                t_new = self.t_bound
            h = t_new - t  # the step's end lands on t_bound exactly
            s = rkc_stages(h, self.spectral_radius)
            self.most_stages = max(self.most_stages, s)
            y_new = self._stage_sweep(t, y, f0, h, s)
            f_new = self.fun(t_new, y_new)
            estimate = 0.8 * (y - y_new) + 0.4 * h * (f0 + f_new)
            scale = self.atol + self.rtol * numpy.maximum(numpy.abs(y), numpy.abs(y_new))
            error = self._norm_of(estimate / scale)
            if error <= 1.0 and numpy.isfinite(error):
                break
            self.n_rejected += 1
            rejected = True
            self.h = h * (_RKC_MIN_FACTOR if not numpy.isfinite(error) else max(
                _RKC_MIN_FACTOR, _RKC_SAFETY * error ** (-1.0 / 3.0)))
            if self._since > 0:
                self._since = RKC_RHO_EVERY  # a rejection may mean a stiffer state: estimate again
        self._since += 1
        if error == 0.0:
            factor = _RKC_MAX_FACTOR
        elif self._previous is None or self._previous[1] == 0.0:
            factor = _RKC_SAFETY * error ** (-1.0 / 3.0)
        else:  # the paper's predictive controller, from this step's error and the last one's
            h_old, error_old = self._previous
            factor = _RKC_SAFETY * (h / h_old) * error_old ** (1.0 / 3.0) / error ** (2.0 / 3.0)
        factor = min(_RKC_MAX_FACTOR, max(_RKC_MIN_FACTOR, factor))
        if rejected:
            factor = min(1.0, factor)
        self._previous = (h, error)
        self.h = h * factor
        self._ends = (y, f0)
        self.t, self.y, self.f = t_new, y_new, f_new
        return True, None

    def _dense_output_impl(self):
        y_old, f_old = self._ends
        return HermiteStep(self.t_old, self.t, y_old, f_old, self.y, self.f)
