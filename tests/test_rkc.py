"""The Runge-Kutta-Chebyshev integrator (bondgraph_runtime/rkc.py): its stability polynomial covers the real
interval its stage count is chosen for, it is second order, it integrates a stiff heat equation to its closed
form in far fewer rhs calls than RK45, its power iteration finds the spectral radius, and simulate runs it
through events."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from bondgraph_runtime.rkc import RKC, rkc_coefficients, rkc_stability, rkc_stages


def test_the_stage_count_covers_the_step_and_the_polynomial_stays_in_the_unit_disc():
    """For every h rho the rule's s has |R(x)| <= 1 on [-h rho, 0], and stays below 0.96 away from the origin
    (the damping: a stiff mode is damped, not carried at the edge of stability)."""
    for h_rho in np.concatenate([np.linspace(0.0, 50.0, 251), np.geomspace(50.0, 2e4, 60)]):
        s = rkc_stages(1.0, h_rho)
        x = np.linspace(-h_rho, 0.0, 4001)
        assert rkc_stability(s, x).max() <= 1.0 + 1e-12, (h_rho, s)
        far = x[x <= -0.05 * (s * s - 1)]
        if h_rho >= 2.0:
            assert rkc_stability(s, far).max() <= 0.96, (h_rho, s)
    # the interval grows with the square of the stages: s stages reach about 0.65 (s^2 - 1)
    for s in (2, 5, 20, 100):
        x = -0.64 * (s * s - 1)
        assert rkc_stability(s, x) <= 1.0 < rkc_stability(s, -0.70 * (s * s - 1))


@pytest.mark.parametrize("s", [2, 3, 6, 15])
def test_second_order(s):
    """R(z) = exp(z) + O(z^3); the stages' times are consistent (c_s = 1); one step of a nonlinear system has
    a local error of order h^3."""
    z = np.array([1e-2, 2e-2]) * (-1.0 + 0.3j)
    mu, nu, mu_tilde, gamma_tilde, c = rkc_coefficients(s)
    assert c[s] == pytest.approx(1.0, abs=1e-13)
    defect = np.abs(np.array([rkc_polynomial(s, zz) for zz in z]) - np.exp(z))
    assert defect[1] / defect[0] == pytest.approx(8.0, rel=0.05)

    def fun(t, y):
        return np.array([y[1], -np.sin(y[0]) + 0.3 * np.cos(t)])

    def exact(t0, y0, h):
        sol = scipy.integrate.solve_ivp(fun, (t0, t0 + h), y0, method="DOP853", rtol=1e-13, atol=1e-15)
        return sol.y[:, -1]

    y0 = np.array([0.4, -0.2])
    solver = RKC(fun, 0.0, y0, 1.0, rtol=1e-3, atol=1e-6)
    errors = [np.abs(solver._stage_sweep(0.0, y0, fun(0.0, y0), h, s) - exact(0.0, y0, h)).max()
              for h in (0.02, 0.01)]
    assert errors[0] / errors[1] == pytest.approx(8.0, rel=0.15)


def rkc_polynomial(s, z):
    """R(z) itself (rkc_stability gives its modulus): the recurrence on y' = z y, y(0) = 1, h = 1."""
    mu, nu, mu_tilde, gamma_tilde, _ = rkc_coefficients(s)
    before, last = 1.0, 1.0 + mu_tilde[1] * z
    for j in range(2, s + 1):
        before, last = last, (1 - mu[j] - nu[j]) + mu[j] * last + nu[j] * before + mu_tilde[j] * z * last \
            + gamma_tilde[j] * z
    return last


def _heat(n):
    """u_t = u_xx on (0, 1), zero at both ends, n interior points; its exact semi-discrete solution from
    two sine modes (eigenvectors of the discrete Laplacian)."""
    dx = 1.0 / (n + 1)
    x = dx * np.arange(1, n + 1)

    def fun(t, u):
        out = -2.0 * u
        out[1:] += u[:-1]
        out[:-1] += u[1:]
        return out / dx ** 2

    modes = [(1, 1.0), (n // 2, 0.5)]
    rates = {k: 4.0 / dx ** 2 * np.sin(k * np.pi * dx / 2) ** 2 for k, _ in modes}

    def exact(t):
        return sum(a * np.exp(-rates[k] * t) * np.sin(k * np.pi * x) for k, a in modes)

    return fun, exact, 4.0 / dx ** 2 * np.sin(n * np.pi * dx / 2) ** 2


def test_a_stiff_heat_equation_to_its_closed_form_in_few_rhs_calls():
    fun, exact, radius = _heat(200)
    t_end = 0.05
    rkc = scipy.integrate.solve_ivp(fun, (0.0, t_end), exact(0.0), method=RKC, rtol=1e-6, atol=1e-9)
    rk45 = scipy.integrate.solve_ivp(fun, (0.0, t_end), exact(0.0), method="RK45", rtol=1e-6, atol=1e-9)
    assert rkc.status == 0 and rk45.status == 0
    for result in (rkc, rk45):
        assert np.abs(result.y[:, -1] - exact(t_end)).max() <= 1e-5
    assert rkc.nfev * 5 < rk45.nfev  # RK45 takes the steps its stability region allows: about h = 3.3 / radius
    # the power iteration found the spectral radius (the estimate carries a safety factor of 1.2)
    solver = RKC(fun, 0.0, exact(0.0), t_end, rtol=1e-6, atol=1e-9)
    assert 1.0 * radius <= solver.spectral_radius <= 1.25 * radius
    assert solver.nfev_spectral <= 50


def test_rkc_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="forward in time only"):
        RKC(lambda t, y: -y, 1.0, np.ones(2), 0.0)
    with pytest.raises(ValueError, match="norm must be"):
        RKC(lambda t, y: -y, 0.0, np.ones(2), 1.0, norm="l1")


def test_simulate_runs_rkc_through_events_and_dense_output(compiled):
    """bouncing_ball's impacts are events that simulate locates on the step's dense output: with RKC's cubic
    Hermite interpolant they land where RK45's do."""
    module = compiled("bouncing_ball")
    t_eval = np.linspace(0.0, 2.0, 201)
    rkc = module.Model().simulate(2.0, method="RKC", rtol=1e-8, atol=1e-10, t_eval=t_eval)
    rk45 = module.Model().simulate(2.0, method="RK45", rtol=1e-10, atol=1e-12, t_eval=t_eval)
    assert len(rkc.events["t"]) == len(rk45.events["t"]) >= 3
    assert np.abs(np.asarray(rkc.events["t"]) - np.asarray(rk45.events["t"])).max() <= 1e-6
    assert np.abs(rkc.y - rk45.y).max() <= 1e-5 * np.abs(rk45.y).max()


def test_a_state_at_rest_stays_where_it_is_to_the_last_bit():
    """The stages run on increments: a state whose rate is zero is not moved by round-off (the recurrence on
    the stage values themselves moves it by ulps, and that breaks a mirror-symmetric scene's symmetry)."""
    fun, exact, _ = _heat(50)

    def with_a_resting_coordinate(t, y):
        return np.concatenate([[0.0], fun(t, y[1:])])

    y0 = np.concatenate([[0.1 + 0.2], exact(0.0)])
    result = scipy.integrate.solve_ivp(with_a_resting_coordinate, (0.0, 0.01), y0, method=RKC, rtol=1e-4,
                                       atol=1e-7)
    assert result.status == 0 and result.nfev > 50
    assert np.all(result.y[0] == y0[0])


@pytest.mark.parametrize("span, max_step", [((0.0, 1.0), 0.1), ((0.10592123670732445, 1.6045967018685714), 10.0),
                                            ((0.03959287666420286, 5.757303369340195), 10.0)])
def test_the_last_step_lands_on_t_bound(span, max_step):
    """Steps of max_step that add up to a few ulps short of t_bound, or a step whose t + h rounds past it, end
    exactly at t_bound, as scipy's solvers do."""
    for fun in (lambda t, y: -y, lambda t, y: 0.0 * y):
        result = scipy.integrate.solve_ivp(fun, span, [1.0], method=RKC, max_step=max_step, rtol=0.1, atol=0.1)
        assert result.status == 0 and result.t[-1] == span[1]


def test_a_free_fall_and_an_rhs_that_is_not_finite():
    """Free fall has a nilpotent Jacobian: the power iteration does not converge and keeps the largest estimate
    (bounded), and the second-order steps are exact for it. An rhs that is not finite about the initial state
    has no spectral radius: refused at the start."""
    def fall(t, y):
        return np.array([y[1], -9.81])

    result = scipy.integrate.solve_ivp(fall, (0.0, 1.0), [2.0, 0.0], method=RKC, rtol=1e-6, atol=1e-9)
    assert result.status == 0
    assert result.y[0, -1] == pytest.approx(2.0 - 9.81 / 2, abs=1e-12)
    solver = RKC(fall, 0.0, np.array([2.0, 0.0]), 1.0)
    assert solver.nfev_spectral == 50 and 0.0 < solver.spectral_radius < 10.0

    def poisoned(t, y):
        return -y if np.array_equal(y, [1.0, 1.0]) else np.full(2, np.nan)

    with pytest.raises(ValueError, match="no spectral radius"):
        RKC(poisoned, 0.0, np.ones(2), 1.0)


def test_settings_are_checked_as_scipys():
    fun = lambda t, y: -y  # noqa: E731
    for bad, match in (({"first_step": 0.0}, "first_step"), ({"first_step": 2.0}, "first_step"),
                       ({"max_step": 0.0}, "max_step"), ({"atol": [1.0, 2.0, 3.0]}, "atol"),
                       ({"atol": -1.0}, "atol")):
        with pytest.raises(ValueError, match=match):
            RKC(fun, 0.0, np.ones(2), 1.0, **bad)
    assert RKC(fun, 0.0, np.ones(2), 1.0, rtol=1e-30).rtol == 100 * np.finfo(float).eps
