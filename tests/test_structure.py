"""The Jacobian's structure recorded at compile time (codegen/structure.py) and the coloured-difference
Jacobian built on it (bondgraph_runtime/colored.py), on the coarse sphere scene: the structure contains every
entry the exact Jacobian ever has, its constant entries never change, and the cheap Jacobian equals the
exact one, its dense summed rows recovered from the lane terms (or, without them, left out on purpose)."""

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


def test_coloured_jacobian_equals_the_exact_one_with_the_summed_rows_recovered(coarse):
    """By complex steps, to round-off (forward differences were 1e-5 off, and in a mirror-symmetric scene that
    error is what breaks the symmetry), and in every row: the sphere's momentum rows, which sum every contact
    lane's force, come from the lanes' own derivatives (LaneTerms)."""
    model = coarse.Model()
    approx = model.jacobian_approximation()
    assert approx.complex_step  # the generated rhs carries a complex step through
    assert approx.n_groups <= 30  # a few per contact node's states, not one per column
    recovered = {model.state_names[i].rsplit("[", 1)[0] for i in approx.recovered_rows}
    assert recovered == {"ball.linear.p", "ball.angular.p"} and approx.dropped_rows.size == 0
    body = approx.dense_columns  # the sphere's states, read by every lane: groups of their own
    assert {model.state_names[i].rsplit("[", 1)[0] for i in body} <= {
        "ball.linear.p", "ball.angular.p", "ball.position.x", "ball.orientation.x"}
    lanes = np.setdiff1d(np.arange(model.x0.size), body)
    for x in _states(model):
        full = sps.csr_matrix(model.jac(0.0, x)).toarray()
        cheap = approx(0.0, x).toarray()
        scale = np.abs(full).max()
        assert np.abs(cheap - full).max() < 1e-12 * scale
        # what was recovered is there: the sphere's stiffness against the nodes and the contact springs
        assert np.abs(full[np.ix_(approx.recovered_rows, lanes)]).max() > 1e-6 * scale


def test_forward_differences_recover_the_summed_rows_too(coarse):
    """Where rhs takes no complex step, the lane terms' forward differences give the same rows, to the
    differences' own accuracy."""
    model = coarse.Model()
    approx = model.jacobian_approximation()
    approx.complex_step = False
    for x in _states(model, count=2):
        full = sps.csr_matrix(model.jac(0.0, x)).toarray()
        cheap = approx(0.0, x).toarray()
        rows = approx.recovered_rows
        assert np.abs(cheap[rows] - full[rows]).max() < 1e-5 * np.abs(full[rows]).max()


def test_without_lane_terms_the_summed_rows_are_left_out_and_the_rest_is_exact(coarse):
    """The fallback for a dense row with no recipe: its entries outside the body's columns are dropped."""
    from bondgraph_runtime.colored import ColoredJacobian

    model = coarse.Model()
    rows, cols, varying = model._structure
    approx = ColoredJacobian(model.rhs, model.jac, rows, cols, varying, 0.0, model.x0)
    dropped = {model.state_names[i].rsplit("[", 1)[0] for i in approx.dropped_rows}
    assert dropped == {"ball.linear.p", "ball.angular.p"} and approx.recovered_rows.size == 0
    keep = np.ones(model.x0.size, bool)
    keep[approx.dropped_rows] = False
    body = approx.dense_columns
    for x in _states(model):
        full = sps.csr_matrix(model.jac(0.0, x)).toarray()
        cheap = approx(0.0, x).toarray()
        scale = np.abs(full).max()
        assert np.abs(cheap[keep] - full[keep]).max() < 1e-12 * scale
        assert np.abs(cheap[:, body] - full[:, body]).max() < 1e-12 * scale
        assert np.abs(full[np.ix_(approx.dropped_rows, body)]).max() > 0  # the sphere's own contact stiffness


def test_lane_sum_recipes_take_constant_weighted_lane_sums_only():
    """The recipe is structural: a row that is a constant-weighted lane sum plus scalar-state terms qualifies;
    one whose lane sum is scaled by a state does not."""
    from types import SimpleNamespace

    import sympy as sp

    import codegen.structure as structure
    from bondgraph.passes import Assignment
    from bondgraph.language.symbols import LaneSum

    lane, other, p, q, k = sp.symbols("lane other p q k")
    s_sum, s_twice, s_other = sp.symbols("s_sum s_twice s_other")
    system = SimpleNamespace(
        lanes={lane: 4, other: 4}, parameters={},
        assignments=[Assignment(s_sum, LaneSum(lane), "a", "TF", "effort"),
                     Assignment(s_twice, 2 * s_sum + q, "b", "1", "effort"),
                     Assignment(s_other, LaneSum(other), "c", "TF", "effort")],
        derivatives=[(p, -s_twice + k * q, "body"), (q, s_other * q, "other")], offsets={p: 7, q: 8})
    terms, recipes, rest_cols = structure.lane_sum_recipes(system)
    assert terms == [lane]
    assert recipes == [(7, [(0, -2.0)])]
    assert rest_cols == [8]  # the row's k q - q + ... reads q besides its lane sum


def _coloured(fun, n=6):
    """A ColoredJacobian of a tridiagonal fun, every entry varying."""
    from bondgraph_runtime.colored import ColoredJacobian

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
    # atol on the states as they are, as the scenes run RosenbrockW (docs/integrators.md)
    ours = model.simulate(0.025, method="RosenbrockW", rtol=1e-5, atol=1e-8, t_eval=t, scale_atol=False)
    assert np.abs(ours.y[z] - reference.y[z]).max() < 5e-6  # 5 um
    assert ours.stats["nfev"] < reference.stats["nfev"]


def test_models_without_a_recorded_structure_use_the_exact_jacobian(tmp_path):
    from bondgraph.cli import import_generated
    from bondgraph.language.loader import load_model
    from codegen import compile_loaded

    from .conftest import MODELS

    compile_loaded(load_model(MODELS / "quarter_car.py")).write(tmp_path / "quarter_car.py")
    model = import_generated(tmp_path / "quarter_car.py").Model()
    assert model._structure is None
    assert model.jacobian_approximation() == model.jac


def test_a_wrapped_rhs_without_terms_falls_back_to_leaving_the_rows_out(coarse):
    """A caller may replace rhs by a function of (t, x) (a counter, a watchdog): the structured Jacobian then
    works without the lane terms instead of failing."""
    model = coarse.Model()
    rhs = model.rhs
    model.rhs = lambda t, x: rhs(t, x)
    approx = model.jacobian_approximation()
    assert approx.recovered_rows.size == 0 and approx.dropped_rows.size > 0
    approx(0.0, _states(model, count=1)[0])


def test_constant_entries_come_from_complex_steps_not_the_exact_program(coarse):
    """The exact program is the fallback only (its first call costs half a second on Case 1's half scene)."""
    model = coarse.Model()
    exact = model.jac
    calls = []
    model.jac = lambda t, x: calls.append(t) or exact(t, x)
    approx = model.jacobian_approximation()
    assert calls == []
    x = _states(model, count=1)[0]
    full = sps.csr_matrix(exact(0.0, x)).toarray()
    assert np.abs(approx(0.0, x).toarray() - full).max() < 1e-12 * np.abs(full).max()


def test_a_rhs_without_complex_steps_takes_the_constants_from_the_exact_program(coarse):
    from bondgraph_runtime.colored import ColoredJacobian

    model = coarse.Model()
    rows, cols, varying = model._structure
    calls = []

    def real_only(t, x):
        return model.rhs(t, np.asarray(x, dtype=float))  # drops a complex step (a warning, made an error)

    def exact(t, x):
        calls.append(t)
        return model.jac(t, x)
    approx = ColoredJacobian(real_only, exact, rows, cols, varying, 0.0, model.x0)
    assert calls == [0.0] and not approx.complex_step
    x = _states(model, count=1)[0]
    full = sps.csr_matrix(model.jac(0.0, x)).toarray()
    keep = np.ones(x.size, bool)
    keep[approx.dropped_rows] = False
    assert np.abs(approx(0.0, x).toarray()[keep] - full[keep]).max() < 1e-5 * np.abs(full).max()


def test_a_summed_row_that_also_reads_a_scalar_state_is_exact_in_that_column():
    """p' = -sum(a^2) + s^2 with 100 lanes a: the row is dense and recovered from the lanes; its entry in the
    scalar state s comes from s's own group (LaneTerms.rest_cols), not from the lanes, which do not read s."""
    from bondgraph_runtime.colored import ColoredJacobian, LaneTerms

    lanes = 100
    n = lanes + 2  # a (lanes), p, s
    p, s = lanes, lanes + 1

    def fun(t, y, terms=None):
        a = y[:lanes]
        out = np.empty(n, dtype=y.dtype)
        out[:lanes] = -a + y[p]
        squares = a * a
        out[p] = -np.sum(squares) + y[s] ** 2
        out[s] = -y[s]
        if terms is not None:
            terms.append(squares)
        return out

    def exact(t, y):
        J = np.zeros((n, n))
        J[np.arange(lanes), np.arange(lanes)] = -1.0
        J[:lanes, p] = 1.0
        J[p, :lanes] = -2.0 * y[:lanes]
        J[p, s] = 2.0 * y[s]
        J[s, s] = -1.0
        return J

    y0 = np.concatenate([np.linspace(0.1, 1.0, lanes), [0.3, 0.7]])
    pattern = exact(0.0, y0) != 0
    rows, cols = np.nonzero(pattern)
    varying = (rows == p)
    terms = LaneTerms([lanes], np.zeros(lanes, int), np.arange(lanes), np.arange(lanes), [p], [0], [-1.0],
                      rest_cols=[s])
    approx = ColoredJacobian(fun, exact, rows, cols, varying, 0.0, y0, lane_terms=terms)
    assert list(approx.recovered_rows) == [p] and s in approx.dense_columns
    y = y0 * 1.3
    assert np.abs(approx(0.0, y).toarray() - exact(0.0, y)).max() < 1e-12
