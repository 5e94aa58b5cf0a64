"""The Rosenbrock-W integrator (codegen/runtime/rosenbrock.py): order under refinement with the exact and
with a wrong Jacobian (the W-property the contact scenes rely on), L-stability on a stiff system, the
continuous extension, and the Schur elimination of kinematic rows."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.integrate import solve_ivp

from codegen.runtime.linear import ShiftedSystem
from codegen.runtime.rosenbrock import _ALPHA, _B, _G, _GAMMA, _KAPPA, RosenbrockW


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
        solver.h = h  # hold h fixed
        solver.step()
    return np.abs(solver.y - reference).max()


@pytest.mark.parametrize("which", ["exact", "wrong"])
def test_third_order_with_any_jacobian(which):
    f, exact = _van_der_pol(1.0)
    jac = exact if which == "exact" else (lambda t, y: np.array([[-3.0, 0.5], [0.2, -1.0]]))
    errors = [_fixed_step_error(jac, 1.0 / n) for n in (20, 40, 80)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 2.8), orders


def _stability(z, kappa=1.0):
    """R(z) of one step on y' = lam y, z = h lam, with A = kappa lam (a factorization reused at h_lu / h)."""
    ks = []
    for i in range(4):
        stage = 1.0 + sum(_ALPHA[i, j] * ks[j] for j in range(i))
        ks.append((z * stage + kappa * z * sum(_GAMMA[i, j] * ks[j] for j in range(i))) / (1 - _G * kappa * z))
    return 1.0 + sum(_B[i] * ks[i] for i in range(4))


@pytest.mark.parametrize("kappa", [1.0, _KAPPA[0], _KAPPA[1]])
def test_stable_on_the_left_half_plane_within_the_reuse_window(kappa):
    x = -np.logspace(-3, 9, 300)
    y = np.concatenate([[0.0], np.logspace(-3, 7, 200)])
    z = x[:, None] + 1j * y[None, :]
    assert np.abs(_stability(z, kappa)).max() <= 1.0
    if kappa == 1.0:
        assert abs(_stability(-1e12)) < 1e-6  # L-stable with the exact Jacobian
    assert abs(_stability(-1e12, 0.5)) > 1.0  # the window's lower end is not arbitrary


def test_stiff_linear_system_takes_large_steps_and_is_accurate():
    """Eigenvalues -1 and -1e6: explicit steps would be held near 2e-6; here the step follows the slow mode."""
    A = np.array([[-1.0, 0.0], [1e6 - 1.0, -1e6]])  # y = (e^-t, e^-t) is the slow solution
    sol = solve_ivp(lambda t, y: A @ y, (0, 5), [1.0, 1.0], method=RosenbrockW, jac=A, rtol=1e-6, atol=1e-9)
    assert sol.success
    assert sol.nfev < 1000  # an explicit method needs about 2.5 million steps here
    assert np.abs(sol.y[:, -1] / np.exp(-5.0) - 1).max() < 1e-3


def test_dense_output_is_exact_at_the_steps_and_accurate_between_them():
    f, jac = _van_der_pol(1.0)
    sol = solve_ivp(f, (0, 3), [2.0, 0.0], method=RosenbrockW, jac=jac, rtol=1e-7, atol=1e-9, dense_output=True)
    assert np.abs(sol.sol(sol.t) - sol.y).max() < 1e-12
    middles = 0.5 * (sol.t[1:] + sol.t[:-1])
    reference = solve_ivp(f, (0, 3), [2.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    at_steps = np.abs(sol.y - reference.sol(sol.t)).max()
    between = np.abs(sol.sol(middles) - reference.sol(middles)).max()
    assert between < 1.5 * at_steps + 1e-6


def test_kinematic_rows_are_eliminated_and_the_shifted_solve_is_exact():
    """A sparse mass-spring lattice: its q rows (q' = p/m) are eliminated; the solve equals a direct one."""
    n = 300
    rng = np.random.default_rng(1)
    K = scipy.sparse.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]) * 1e4
    m = 1.0 + rng.random(n)
    A = scipy.sparse.bmat([[-0.1 * scipy.sparse.identity(n), -K],
                           [scipy.sparse.diags(1 / m), None]]).tocsr()
    system = ShiftedSystem(A)
    assert system.q.size == n
    b = rng.standard_normal(2 * n)
    for c in (1e-4, 1e-2):
        z = system.factor(c)(b)
        W = scipy.sparse.identity(2 * n) - c * A
        assert np.abs(W @ z - b).max() < 1e-10 * np.abs(b).max()


def test_needs_a_jacobian():
    with pytest.raises(ValueError, match="needs the Jacobian"):
        RosenbrockW(lambda t, y: -y, 0.0, np.ones(2), 1.0)
