"""The Torricelli tank (models/torricelli_tank.py) against its closed form, and a law evaluated outside its
domain (the sqrt of a negative pressure once a step overshoots the empty tank): rhs returns NaN, which the
integrators reject, and a run that cannot get past it ends in one line naming the element and t."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
import scipy.integrate

from bondgraph.cli import main

from .conftest import MODELS

A, a, g, h0 = 1.0, 0.01, 9.81, 1.0
K = a / A * math.sqrt(g / 2)  # sqrt(h) falls at this rate
T_EMPTY = math.sqrt(h0) / K


def level(t):
    return (math.sqrt(h0) - K * np.asarray(t)) ** 2


@pytest.mark.parametrize("method", ["DOP853", "Radau"])
def test_level_follows_the_closed_form_until_empty(compiled, method):
    model = compiled("torricelli_tank").Model()
    t = np.linspace(0.0, 0.95 * T_EMPTY, 101)
    res = model.simulate(t[-1], method=method, rtol=1e-11, atol=1e-13, t_eval=t)
    assert res.stats["complete"]
    assert np.max(np.abs(res.state("tank.q") / A - level(t))) < 1e-8 * h0


def test_a_failed_law_is_nan_and_names_its_element(compiled):
    model = compiled("torricelli_tank").Model()
    dx = model.rhs(3.0, np.array([-1e-3]))  # a negative volume: sqrt of a negative pressure
    assert dx.shape == (1,) and np.isnan(dx).all()
    failure = model.evaluation_failure()
    assert "orifice" in failure and "ValueError" in failure and "t = 3" in failure
    assert model.evaluation_failure() is None  # read once
    assert np.isfinite(model.rhs(3.0, np.array([0.5]))).all()


def test_scipy_rejects_the_failed_step_and_recovers(compiled):
    """A first step across the emptying instant evaluates the law at a negative level: scipy's own solve_ivp on
    the bare rhs rejects it (a traceback before), shrinks the step and follows the closed form."""
    model = compiled("torricelli_tank").Model()
    failed = []

    def rhs(t, x):
        dx = model.rhs(t, x)
        if not np.isfinite(dx).all():
            failed.append(t)
        return dx

    t_end = 0.99 * T_EMPTY
    sol = scipy.integrate.solve_ivp(rhs, (0.0, t_end), model.x0, method="RK45", first_step=t_end, rtol=1e-10,
                                    atol=1e-12, dense_output=True)
    assert sol.success and failed
    t = np.linspace(0.0, t_end, 50)
    assert np.max(np.abs(sol.sol(t)[0] / A - level(t))) < 1e-7


@pytest.mark.parametrize("method", ["RK45", "Radau"])
def test_a_run_past_the_emptying_instant_is_one_error_line(capsys, method):
    """Past the emptying the level approaches zero in ever smaller steps (every larger one fails): the run ends
    there with exit 2 and one line naming the orifice and the time, which is the emptying instant."""
    code = main(["run", str(MODELS / "torricelli_tank.py"), "--t-end", str(1.3 * T_EMPTY), "--method", method,
                 "--no-cache"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "orifice" in lines[0] and "math domain error" in lines[0], lines[0]
    when = float(re.search(r"failed at t = ([0-9.eE+-]+)", lines[0]).group(1))
    assert when == pytest.approx(T_EMPTY, rel=1e-3)


def test_lsoda_accepting_the_failed_evaluation_is_named_at_its_step(capsys):
    """LSODA takes a NaN derivative for a good one: the run stops at the step that did, whose interval holds
    the emptying instant, and names the orifice (not the first sample inside that step)."""
    code = main(["run", str(MODELS / "torricelli_tank.py"), "--t-end", str(1.3 * T_EMPTY), "--method", "LSODA",
                 "--no-cache"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1 and "orifice" in lines[0], lines
    start, end = map(float, re.search(r"in the step from t = ([0-9.eE+-]+) to ([0-9.eE+-]+)", lines[0]).groups())
    assert start < T_EMPTY < end
