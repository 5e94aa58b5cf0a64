"""The Rosenbrock-W integrator (codegen/runtime/rosenbrock.py): order under refinement with the exact and
with a wrong Jacobian (the W-property the contact scenes rely on), L-stability on a stiff system, the
continuous extension, and the Schur elimination of kinematic rows."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.integrate import solve_ivp

from codegen.runtime.rosenbrock import _D, RosenbrockW


def _van_der_pol(mu):
    def f(t, y):
        return np.array([y[1], mu * (1 - y[0] ** 2) * y[1] - y[0]])

    def jac(t, y):
        return np.array([[0.0, 1.0], [-2 * mu * y[0] * y[1] - 1.0, mu * (1 - y[0] ** 2)]])
    return f, jac


def _fixed_step_error(jac, h, t_end=1.0):
    """Global error of fixed steps (huge tolerances keep the controller from rejecting or growing)."""
    f, _ = _van_der_pol(1.0)
    reference = solve_ivp(f, (0, t_end), [2.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    solver = RosenbrockW(f, 0.0, np.array([2.0, 0.0]), t_end, rtol=1e9, atol=1e9, jac=jac, first_step=h)
    while solver.status == "running":
        solver._rung = 0  # hold h fixed
        solver.step()
    return np.abs(solver.y - reference).max()


@pytest.mark.parametrize("which", ["exact", "wrong"])
def test_second_order_with_any_jacobian(which):
    f, exact = _van_der_pol(1.0)
    jac = exact if which == "exact" else (lambda t, y: np.array([[-3.0, 0.5], [0.2, -1.0]]))
    errors = [_fixed_step_error(jac, 1.0 / n) for n in (40, 80, 160)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.85), orders


def test_stability_function_is_l_stable():
    """For y' = lam y with A = lam: |R(z)| <= 1 on the left half-plane and R(-inf) = 0."""
    def R(z):
        w = 1.0 / (1.0 - _D * z)
        k1 = w * z
        f1 = z * (1 + 0.5 * k1)
        k2 = w * (f1 - k1) + k1
        return 1 + k2
    for z in (-1e-3, -1.0, -10.0, -1e3, -1e8, -1 + 5j, -0.01 + 100j, 50j):
        assert abs(R(z)) <= 1.0 + 1e-12, z
    assert abs(R(-1e12)) < 1e-6


def test_stiff_linear_system_takes_large_steps_and_is_accurate():
    """Eigenvalues -1 and -1e6: explicit steps would be held near 2e-6; here the step follows the slow mode."""
    A = np.array([[-1.0, 0.0], [1e6 - 1.0, -1e6]])  # y = (e^-t, e^-t) is the slow solution
    sol = solve_ivp(lambda t, y: A @ y, (0, 5), [1.0, 1.0], method=RosenbrockW, jac=A, rtol=1e-6, atol=1e-9)
    assert sol.success
    assert sol.nfev < 1000  # an explicit method needs about 2.5 million steps here
    assert np.abs(sol.y[:, -1] - np.exp(-5.0)).max() < 1e-6


def test_dense_output_is_exact_at_the_steps_and_accurate_between_them():
    f, jac = _van_der_pol(1.0)
    sol = solve_ivp(f, (0, 3), [2.0, 0.0], method=RosenbrockW, jac=jac, rtol=1e-7, atol=1e-9, dense_output=True)
    assert np.abs(sol.sol(sol.t) - sol.y).max() < 1e-12
    middles = 0.5 * (sol.t[1:] + sol.t[:-1])
    reference = solve_ivp(f, (0, 3), [2.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    at_steps = np.abs(sol.y - reference.sol(sol.t)).max()
    between = np.abs(sol.sol(middles) - reference.sol(middles)).max()
    assert between < 1.5 * at_steps + 1e-6


def test_kinematic_rows_are_eliminated_and_the_solve_is_exact():
    """A sparse mass-spring lattice: q rows (q' = p/m) are eliminated; the Schur solve equals a direct one."""
    n = 300
    rng = np.random.default_rng(1)
    K = scipy.sparse.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]) * 1e4
    m = 1.0 + rng.random(n)
    A = scipy.sparse.bmat([[-0.1 * scipy.sparse.identity(n), -K],
                           [scipy.sparse.diags(1 / m), None]]).tocsr()
    y0 = rng.standard_normal(2 * n)
    solver = RosenbrockW(lambda t, y: A @ y, 0.0, y0, 1.0, jac=A, rtol=1e-6, atol=1e-9)
    assert solver._q.size == n
    h = 1e-3
    b = rng.standard_normal(2 * n)
    z = solver._solver(h)(b)
    W = scipy.sparse.identity(2 * n) - h * _D * A
    assert np.abs(W @ z - b).max() < 1e-10 * np.abs(b).max()


def test_needs_a_jacobian():
    with pytest.raises(ValueError, match="needs the Jacobian"):
        RosenbrockW(lambda t, y: -y, 0.0, np.ones(2), 1.0)
