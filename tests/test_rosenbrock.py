"""The Rosenbrock-W integrator (bondgraph_runtime/rosenbrock.py): order under refinement with the exact and
with a wrong Jacobian (the W-property the contact scenes rely on), L-stability on a stiff system, the
continuous extension, and the Schur elimination of kinematic rows."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.integrate import solve_ivp

from bondgraph_runtime.linear import ShiftedSystem
from bondgraph_runtime.rosenbrock import _ALPHA, _B, _G, _GAMMA, _KAPPA, RosenbrockW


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


def _kinked(t, y):
    """A damped oscillator that hits a stiff one-sided spring at y[0] < 0: a kink at every contact."""
    contact = -1e4 * np.minimum(y[0], 0.0)
    return np.array([y[1], -y[0] - 0.1 * y[1] + contact - 0.5])


def _kinked_jac(t, y):
    return np.array([[0.0, 1.0], [-1.0 - (1e4 if y[0] < 0 else 0.0), -0.1]])


def _run_recording(monkeypatch, kept=None):
    """Integrate the kinked oscillator, recording every (step, factorization rung) pair a stage solve used."""
    import bondgraph_runtime.rosenbrock as rosenbrock

    if kept is not None:
        monkeypatch.setattr(rosenbrock, "_KEPT", kept)
    used, original = [], RosenbrockW._solver

    def solver(self, h):
        solve = original(self, h)
        used.append((h, next(k for k, v in self._factors.items() if v is solve)))
        return solve
    monkeypatch.setattr(RosenbrockW, "_solver", solver)
    sol = solve_ivp(_kinked, (0, 20), [1.0, 0.0], method=RosenbrockW, jac=_kinked_jac, rtol=1e-6, atol=1e-9)
    monkeypatch.undo()
    return sol, used


def test_factorizations_serve_only_steps_within_the_window_and_are_reused_across_cuts(monkeypatch):
    sol, used = _run_recording(monkeypatch)
    assert sol.success
    for h, level in used:
        assert _KAPPA[0] * h * (1 - 1e-12) <= 2.0 ** level <= _KAPPA[1] * h * (1 + 1e-12)
    rungs = [level for _, level in used]
    returns = sum(1 for i in range(2, len(rungs)) if rungs[i] != rungs[i - 1] and rungs[i] in rungs[:i - 1])
    assert returns > 10  # steps cut at a kink and grown back come back to rungs they used before
    one_kept, _ = _run_recording(monkeypatch, kept=1)
    assert sol.nlu < 0.8 * one_kept.nlu  # and keeping a few factorizations saves refactorising


def test_a_step_after_a_rejection_does_not_grow(monkeypatch):
    solver = RosenbrockW(_kinked, 0.0, np.array([1.0, 0.0]), 20.0, rtol=1e-6, atol=1e-9, jac=_kinked_jac)
    checked = 0
    while solver.status == "running":
        rejected, h_before = solver.n_rejected, solver.h
        solver.step()
        if solver.n_rejected > rejected:
            taken = abs(solver.t - solver.t_old)  # t - t_old is the step to round-off
            assert solver.h <= taken * (1 + 1e-9) and taken <= h_before * (1 + 1e-9)
            checked += 1
    assert checked > 5


def test_a_is_renewed_only_as_the_policy_says(monkeypatch):
    """Every renewal of A follows a rejection that the policy names: `repeats` in a row, two in a row with an A
    that served `settled` steps, or one after `reuse`; and the kinked oscillator meets each kind."""
    kinds = []
    original = RosenbrockW._refresh

    def refresh(self, t, y):
        if self.n_accepted or self.n_rejected:  # not the first evaluation
            failures, age = self._failures, self._age
            assert (failures >= self.repeats or (failures >= 2 and age >= self.settled) or age >= self.reuse)
            kinds.append("repeats" if failures >= self.repeats else "settled" if failures >= 2 else "reuse")
        original(self, t, y)
    monkeypatch.setattr(RosenbrockW, "_refresh", refresh)
    sol = solve_ivp(_kinked, (0, 20), [1.0, 0.0], method=RosenbrockW, jac=_kinked_jac, rtol=1e-6, atol=1e-9)
    assert sol.success
    assert {"settled", "reuse", "repeats"} <= set(kinds), kinds


def test_the_max_norm_holds_every_state_to_its_tolerance():
    """One state of a thousand carries the error: the max norm sees it at full size, the RMS diluted by
    sqrt(n) (why max is the default: the few states of a rigid body are what a contact scene is judged by)."""
    n = 1000
    error = np.zeros(n)
    error[7] = 2e-6
    for norm, expected in (("max", 2.0), ("rms", 2.0 / np.sqrt(n))):
        solver = RosenbrockW(lambda t, y: -y, 0.0, np.zeros(n), 1.0, rtol=1e-3, atol=1e-6, jac=-np.eye(n),
                             norm=norm)
        assert solver._error_norm(error, np.zeros(n)) == pytest.approx(expected)
    with pytest.raises(ValueError, match="norm must be"):
        RosenbrockW(lambda t, y: -y, 0.0, np.zeros(2), 1.0, jac=-np.eye(2), norm="l1")


def test_give_up_fails_a_rejected_step_and_keeps_the_state():
    """With give_up = 1 (AutoRKC's probe) a step too long for the tolerance fails at its first rejection, the
    state and the counters of accepted steps unchanged; with give_up None the same step is retried and taken."""
    from bondgraph_runtime.rosenbrock import GAVE_UP

    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    y0 = np.array([1.0, 0.0])
    probe = RosenbrockW(lambda t, y: A @ y, 0.0, y0, 10.0, jac=A, rtol=1e-8, atol=1e-10, first_step=2.0)
    probe.give_up = 1
    assert probe.step() == GAVE_UP and probe.status == "failed"
    assert probe.t == 0.0 and np.array_equal(probe.y, y0) and probe.n_accepted == 0 and probe.n_rejected == 1
    retried = RosenbrockW(lambda t, y: A @ y, 0.0, y0, 10.0, jac=A, rtol=1e-8, atol=1e-10, first_step=2.0)
    assert retried.step() is None and retried.n_accepted == 1 and retried.n_rejected >= 1 and retried.t < 2.0


def test_a_remnant_of_a_few_ulps_before_t_bound_is_a_step_that_lands_on_it():
    """The step control's step is what meets the resolution of t, as in scipy and RKC: a step that ends a few
    ulps short of t_bound leaves a remnant that the next step covers, landing on t_bound exactly."""
    solver = RosenbrockW(lambda t, y: np.ones(1), 0.0, np.zeros(1), 1.0, jac=np.zeros((1, 1)), rtol=1e-6,
                         atol=1e-9, first_step=1.0 - 4e-16)
    assert solver.step() is None and 0.0 < 1.0 - solver.t < 1e-15
    assert solver.step() is None and solver.status == "finished" and solver.t == 1.0
    assert solver.y[0] == pytest.approx(1.0, abs=1e-15)
