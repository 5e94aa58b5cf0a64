"""A nonlinear C or I in derivative causality: its law inverted symbolically (the branch that gives the state
back), checked against root finding on the conserved quantity; laws without a unique inverse are refused,
naming the element."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
import sympy as sp

from bondgraph import C, I, BondGraph, One, Se, step
from bondgraph.cli import main
from bondgraph.language.errors import CausalityError
from bondgraph.passes import derive

from .conftest import MODELS, compile_graph


def test_vessels_level_solves_the_volume_balance(compiled):
    """Cylinder and cone share the level h: A h + c h^3 = A h0 + c h0^3 + Q t, solved by brentq at each t."""
    A, half_angle, Q, h0 = 0.5, 0.6, 0.01, 0.5
    c = math.pi * math.tan(half_angle) ** 2 / 3
    model = compiled("vessels").Model()
    assert model.state_names == ["cylinder.q"]  # the cone is eliminated
    t = np.linspace(0.0, 300.0, 31)
    res = model.simulate(t[-1], method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    volume = A * h0 + c * h0 ** 3 + Q * t
    level = [scipy.optimize.brentq(lambda h, v=v: A * h + c * h ** 3 - v, 0.0, 10.0, xtol=1e-15) for v in volume]
    assert np.max(np.abs(res.state("cylinder.q") / A - level)) < 1e-9
    # the cone's volume is c h^3 at the common pressure: the stored energy is both tanks' at level h
    rho_g = 1000.0 * 9.81
    energy = [model.energy(x) for x in res.y.T]
    exact = [rho_g * (A * h ** 2 / 2 + 3 * c * h ** 4 / 4) for h in level]
    assert np.allclose(energy, exact, rtol=1e-8)


def rigid_pair(flow_law, name="pair"):
    """A force on two inertias on one 1-junction: a linear one and one with a nonlinear law (in derivative
    causality, being second)."""
    g = BondGraph(name)
    m1, F, v0, p0 = g.parameters_from(m1=2.0, F=3.0, v0=1.5, p0=0.8)
    g.add(Se("push", effort=F * step(0)))
    g.add(One("common"))
    g.add(I("first", mass=m1))
    g.add(I("second", flow=lambda p: flow_law(p, v0, p0)))
    g.connect("push", "common")
    g.connect("common", "first")
    g.connect("common", "second")
    return g


def test_a_nonlinear_inertia_in_derivative_causality(tmp_path):
    """second: v = v0 sinh(p / p0), so p = p0 asinh(v / v0); the total momentum F t = m1 v + p0 asinh(v / v0)."""
    graph = rigid_pair(lambda p, v0, p0: v0 * sp.sinh(p / p0))
    assert derive(graph).eliminated == ["second"]
    model = compile_graph(graph, tmp_path).Model()
    t = np.linspace(0.0, 4.0, 21)
    res = model.simulate(t[-1], method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    m1, F, v0, p0 = 2.0, 3.0, 1.5, 0.8
    v = [scipy.optimize.brentq(lambda u, tk=tk: m1 * u + p0 * math.asinh(u / v0) - F * tk, -10, 10, xtol=1e-15)
         for tk in t]
    assert np.max(np.abs(res.state("first.p") / m1 - v)) < 1e-9


def test_an_odd_power_law_takes_the_real_root(tmp_path):
    """v = (p / p0)^3 is monotone; sympy's cube root of a negative momentum is complex, the real one is kept.
    Moving backwards (v = -0.5) and pushed backwards, m1 v + p0 cbrt(v) = m1 v_i + p0 cbrt(v_i) + F t."""
    m1, p0, F, v_i = 2.0, 0.8, -3.0, -0.5
    graph = rigid_pair(lambda p, v0, p0: (p / p0) ** 3)
    graph.set_initial("first", m1 * v_i)
    model = compile_graph(graph, tmp_path).Model(F=F)
    t = np.linspace(0.0, 2.0, 11)
    res = model.simulate(t[-1], method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    total = m1 * v_i + p0 * np.cbrt(v_i) + F * t
    v = [scipy.optimize.brentq(lambda u, pk=pk: m1 * u + p0 * np.cbrt(u) - pk, -20, 0, xtol=1e-15) for pk in total]
    assert np.max(np.abs(res.state("first.p") / m1 - v)) < 1e-8


def test_a_law_that_is_not_monotone_is_refused_naming_the_element():
    graph = rigid_pair(lambda p, v0, p0: v0 * (p / p0) ** 2)
    with pytest.raises(CausalityError, match=r"I 'second' is in derivative causality.*not monotone"):
        derive(graph)


def test_a_law_sympy_cannot_invert_is_solved_by_newton(tmp_path):
    """v = v0 (p / p0 + sin(p / p0) / 2) is monotone but has no closed inverse: the module finds p by Newton.
    The total momentum F t = m1 v + p(v), with p(v) and v each found by brentq."""
    graph = rigid_pair(lambda p, v0, p0: v0 * (p / p0 + sp.sin(p / p0) / 2))
    system = derive(graph)
    assert system.eliminated == ["second"] and system.nonlinear_loops[0].describe() == "inverse of the law of I 'second'"
    model = compile_graph(graph, tmp_path).Model()
    t = np.linspace(0.0, 4.0, 21)
    res = model.simulate(t[-1], method="Radau", rtol=1e-11, atol=1e-13, t_eval=t)  # Radau: the exact Jacobian
    m1, F, v0, p0 = 2.0, 3.0, 1.5, 0.8

    def momentum(u):
        return scipy.optimize.brentq(lambda p: v0 * (p / p0 + math.sin(p / p0) / 2) - u, -50, 50, xtol=1e-15)

    v = [scipy.optimize.brentq(lambda u, tk=tk: m1 * u + momentum(u) - F * tk, -10, 10, xtol=1e-14) for tk in t]
    assert np.max(np.abs(res.state("first.p") / m1 - v)) < 1e-8
    x = res.y[:, 10]
    h = 1e-6
    fd = (model.rhs(2.0, x + h) - model.rhs(2.0, x - h)) / (2 * h)
    assert model.jac(2.0, x)[0, 0] == pytest.approx(fd[0], rel=1e-6, abs=1e-9)
    from bondgraph.report import to_text

    assert "Inverse of the law of I 'second': solved by Newton on p_second" in to_text(system)


def test_the_refusal_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "tanks.py"
    path.write_text((MODELS / "vessels.py").read_text().replace("(q / c) ** sp.Rational(1, 3)", "(q / c) ** 2"))
    assert main(["check", str(path)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "C 'cone'" in lines[0], lines
