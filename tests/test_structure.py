"""The Jacobian's structure recorded at compile time (codegen/structure.py) and the coloured-difference
Jacobian built on it (codegen/runtime/colored.py), on the coarse sphere scene: the structure contains every
entry the exact Jacobian ever has, its constant entries never change, and the cheap Jacobian equals the
exact one except in the rows it leaves out on purpose."""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sps

from .test_scenes import pressed


def _states(model, count=4):
    rng = np.random.default_rng(7)
    return [pressed(model, 0.002 * (k + 1), rng, stretch=3e-5 * k, velocity=0.02) for k in range(count)]


def test_structure_contains_every_entry_and_constant_entries_are_constant(coarse):
    model = coarse.Model()
    rows, cols, varying = model._structure
    n = model.x0.size
    pattern = sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    constant = sps.csr_matrix(((~varying).astype(float), (rows, cols)), shape=(n, n))
    jacobians = [sps.csr_matrix(model.jac(0.0, x)) for x in [model.x0] + _states(model)]
    for J in jacobians:
        J.eliminate_zeros()
        assert abs(J - J.multiply(pattern)).sum() == 0.0  # nothing outside the structure
    for J in jacobians[1:]:
        assert abs((J - jacobians[0]).multiply(constant)).max() == 0.0
    assert 0 < varying.sum() < rows.size  # the FEM block is constant, the contact is not


def test_coloured_jacobian_equals_the_exact_one_but_for_the_rows_it_drops(coarse):
    """By complex steps: to round-off, where forward differences were 1e-5 off (and in a mirror-symmetric
    scene that error is what breaks the symmetry)."""
    model = coarse.Model()
    approx = model.jacobian_approximation()
    assert approx.complex_step  # the generated rhs carries a complex step through
    assert approx.n_groups <= 30  # a few per contact node's states, not one per column
    dropped = {model.state_names[i].rsplit("[", 1)[0] for i in approx.dropped_rows}
    assert dropped <= {"ball.linear.p", "ball.angular.p"}  # the sphere, which every node pushes on
    keep = np.ones(model.x0.size, bool)
    keep[approx.dropped_rows] = False
    body = approx.dense_columns  # the sphere's states, read by every lane: their columns are exact, in full
    assert {model.state_names[i].rsplit("[", 1)[0] for i in body} <= {
        "ball.linear.p", "ball.angular.p", "ball.position.x", "ball.orientation.x"}
    for x in _states(model):
        full = sps.csr_matrix(model.jac(0.0, x)).toarray()
        cheap = approx(0.0, x).toarray()
        scale = np.abs(full).max()
        assert np.abs(cheap[keep] - full[keep]).max() < 1e-12 * scale
        assert np.abs(cheap[:, body] - full[:, body]).max() < 1e-12 * scale
        assert np.abs(full[np.ix_(approx.dropped_rows, body)]).max() > 0  # the sphere's own contact stiffness


def _coloured(fun, n=6):
    """A ColoredJacobian of a tridiagonal fun, every entry varying."""
    from codegen.runtime.colored import ColoredJacobian

    rows = np.concatenate([np.arange(n), np.arange(1, n), np.arange(n - 1)])
    cols = np.concatenate([np.arange(n), np.arange(n - 1), np.arange(1, n)])
    exact = lambda t, y: sps.csr_matrix((n, n))  # noqa: E731 (no constant entries)
    return ColoredJacobian(fun, exact, rows, cols, np.ones(rows.size, bool), 0.0, np.linspace(0.5, 1.5, n))


def _tridiagonal(y, exp):
    out = np.empty(y.size, dtype=y.dtype)
    out[:] = exp(y)
    out[1:] += y[:-1] ** 2
    out[:-1] -= 3.0 * y[1:]
    return out


def test_an_rhs_that_cannot_carry_a_complex_step_falls_back_to_forward_differences():
    y = np.linspace(0.2, 1.0, 6)
    expected = np.diag(np.exp(y)) + np.diag(2 * y[:-1], -1) + np.diag(-3.0 * np.ones(5), 1)
    safe = _coloured(lambda t, y: _tridiagonal(y, np.exp))
    assert safe.complex_step
    assert np.abs(safe(0.0, y).toarray() - expected).max() < 1e-14
    with_math = _coloured(lambda t, y: _tridiagonal(y, lambda v: np.array([math.exp(a) for a in v])))
    casting = _coloured(lambda t, y: _tridiagonal(y.real.copy(), np.exp))  # drops the imaginary part
    for approx in (with_math, casting):
        assert not approx.complex_step
        assert np.abs(approx(0.0, y).toarray() - expected).max() < 1e-6


def test_rosenbrock_w_follows_a_tight_reference_through_an_impact(coarse):
    """The coarse drop's first 25 ms (contact from about 3 ms): the sphere's height against DOP853 at 1e-10."""
    model = coarse.Model()
    z = model.state_names.index("ball.position.x[2]")
    t = np.linspace(0.0, 0.025, 51)
    reference = model.simulate(0.025, method="DOP853", rtol=1e-10, atol=1e-13, t_eval=t)
    ours = model.simulate(0.025, method="RosenbrockW", rtol=1e-5, atol=1e-8, t_eval=t)
    assert np.abs(ours.y[z] - reference.y[z]).max() < 5e-6  # 5 um
    assert ours.stats["nfev"] < reference.stats["nfev"]


def test_models_without_a_recorded_structure_use_the_exact_jacobian(tmp_path):
    from bondgraph.cli import import_generated
    from bondgraph.loader import load_model
    from codegen import compile_loaded

    from .conftest import MODELS

    compile_loaded(load_model(MODELS / "quarter_car.py")).write(tmp_path / "quarter_car.py")
    model = import_generated(tmp_path / "quarter_car.py").Model()
    assert model._structure is None
    assert model.jacobian_approximation() == model.jac
