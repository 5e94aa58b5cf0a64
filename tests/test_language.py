"""The language beyond the classic models: nonlinear laws, modulation by states, arrays with nonlinear laws."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from bondgraph import MTF, TF, BondGraph, C, CausalityError, I, ModelError, One, R, Se, state, step
from bondgraph.passes import derive

from .conftest import compile_graph, fd_jacobian, power_residual


def duffing(name="duffing", damping=0.0):
    g = BondGraph(name)
    m, k, k3 = g.parameters_from(m=1.0, k=4.0, k3=2.0)
    g.add(One("v"))
    g.add(I("mass", mass=m))
    g.add(C("spring", effort=lambda q: k * q + k3 * q ** 3))
    g.connect("v", "mass")
    g.connect("v", "spring")
    if damping:
        g.add(R("damper", r=damping))
        g.connect("v", "damper")
    g.set_initial("spring", 1.0)
    return g


def test_nonlinear_spring_energy_is_integrated_and_conserved(tmp_path):
    system = derive(duffing())
    q = next(s for s in system.state_symbols if s.name == "q_spring")
    stored = dict(system.energy)["spring"]
    k, k3 = (system.parameters[n].symbol for n in ("k", "k3"))
    assert sp.simplify(stored.args[0] - (k * q ** 2 / 2 + k3 * q ** 4 / 4)) == 0
    model = compile_graph(duffing(), tmp_path).Model()
    res = model.simulate(20.0, method="DOP853", rtol=1e-12, atol=1e-12)
    energies = [model.energy(res.y[:, i]) for i in range(res.t.size)]
    assert max(energies) - min(energies) < 1e-8 * energies[0]


def test_nonlinear_spring_power_balance_and_jacobian(tmp_path):
    model = compile_graph(duffing("duffing_damped", damping=0.3), tmp_path).Model()
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=2)
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed
        J = model.jac(0.0, x)
        fd = fd_jacobian(model, x)
        assert np.allclose(J, fd, rtol=1e-6, atol=1e-8)


def pendulum_arm():
    """Torsional spring-mass rotor whose arm tip is pulled by gravity through an MTF modulated by the angle."""
    g = BondGraph("pendulum_arm")
    J, kt, length, weight = g.parameters_from(J=0.2, kt=0.5, length=0.3, weight=2.0)
    g.add(One("omega"))
    g.add(I("rotor", mass=J))
    g.add(C("twist", stiffness=kt))
    g.add(MTF("arm", length * sp.sin(state("twist"))))  # tip height rate = l sin(theta) omega
    g.add(One("tip"))
    g.add(Se("gravity", effort=-weight))
    g.add(R("friction", r=0.05))
    g.connect("omega", "rotor")
    g.connect("omega", "twist")
    g.connect("omega", "arm")
    g.connect("arm", "tip")
    g.connect("gravity", "tip")
    g.connect("omega", "friction")
    g.set_initial("twist", 0.7)
    return g


def test_state_modulated_transformer(tmp_path):
    system = derive(pendulum_arm())
    s = {x.name: x for x in system.state_symbols}
    th, p = s["q_twist"], s["p_rotor"]
    # torque balance: J dw/dt = -kt th - b w + (l sin th) * (-W)   [e1 = M^T e2 with e2 = -(-W) ... see sign]
    expected = -0.5 * th - 0.05 * p / 0.2 - 0.3 * sp.sin(th) * 2.0
    got = system.full_derivatives[p].xreplace({prm.symbol: prm.value for prm in system.parameters.values()})
    assert sp.simplify(got - expected) == 0
    model = compile_graph(pendulum_arm(), tmp_path).Model()
    rng = np.random.default_rng(5)
    for _ in range(5):
        residual, allowed = power_residual(model, rng.normal(size=2))
        assert abs(residual) <= allowed


def test_state_feedback_source(tmp_path):
    g = BondGraph("feedback")
    m, kp = g.parameters_from(m=1.0, kp=9.0)
    g.add(One("v"))
    g.add(I("mass", mass=m))
    g.add(C("position", stiffness=1e-9))  # only integrates velocity into position
    g.add(Se("controller", effort=-kp * state("position")))
    for el in ("mass", "position"):
        g.connect("v", el)
    g.connect("controller", "v")
    g.set_initial("position", 1.0)
    model = compile_graph(g, tmp_path).Model()
    t = np.linspace(0, 3, 61)
    res = model.simulate(3.0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t)
    assert np.allclose(res.state("position.q"), np.cos(3.0 * t), atol=1e-6)


def test_array_with_nonlinear_elementwise_law_matches_scalars(tmp_path):
    N = 6
    ga = BondGraph("duffing_array")
    m, k, k3 = ga.parameters_from(m=1.0, k=4.0, k3=2.0)
    with ga.array("osc", N):
        ga.add(One("v"))
        ga.add(I("mass", mass=m))
        ga.add(C("spring", effort=lambda q: k * q + k3 * q ** 3))
        ga.add(R("damper", r=0.1))
        for el in ("mass", "spring", "damper"):
            ga.connect("v", el)
    ga.set_initial("osc.spring", np.linspace(0.2, 1.2, N))
    arr = compile_graph(ga, tmp_path).Model()
    x = np.random.default_rng(2).normal(size=2 * N)
    q, p = x[N:], x[:N]
    rhs = arr.rhs(0.0, x)
    assert np.allclose(rhs[:N], -(4 * q + 2 * q ** 3) - 0.1 * p)
    assert np.allclose(rhs[N:], p)
    J = arr.jac(0.0, x).toarray()
    fd = fd_jacobian(arr, x)
    assert np.allclose(J, fd, rtol=1e-6, atol=1e-7)
    residual, allowed = power_residual(arr, x)
    assert abs(residual) <= allowed


def test_vector_transformer_rotates_a_vector_bond(tmp_path):
    """A 3x3 rotation as a TF between two size-3 bonds: power passes through unchanged."""
    g = BondGraph("rotated")
    angle = g.parameter("angle", 0.4)
    rot = sp.Matrix([[sp.cos(angle), -sp.sin(angle), 0], [sp.sin(angle), sp.cos(angle), 0], [0, 0, 1]])
    g.add(Se("push", effort=[1.0, 0.0, 0.0]))
    g.add(One("body"))
    g.add(I("mass", mass=2.0, size=3))
    g.add(TF("frame", rot))
    g.add(One("world"))
    g.add(R("drag", r=0.5, size=3))
    g.connect("push", "body")
    g.connect("body", "mass")
    g.connect("body", "frame")
    g.connect("frame", "world")
    g.connect("world", "drag")
    model = compile_graph(g, tmp_path).Model()
    for x in np.random.default_rng(4).normal(size=(4, 3)):
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed


def test_placeholder_of_non_storage_is_reported():
    g = BondGraph("bad")
    g.add(Se("push", effort=state("drag")))
    g.add(One("j"))
    g.add(I("mass", mass=1.0))
    g.add(R("drag", r=1.0))
    g.connect("push", "j")
    g.connect("j", "mass")
    g.connect("j", "drag")
    with pytest.raises(CausalityError, match="drag"):
        derive(g)


def test_bond_to_unknown_element():
    g = BondGraph("bad")
    g.add(I("mass", mass=1.0))
    with pytest.raises(ModelError, match="ghost"):
        g.connect("mass", "ghost")


def test_step_source_switches_on_at_t0(tmp_path):
    g = BondGraph("late_push")
    g.add(Se("push", effort=3.0 * step(1.0)))
    g.add(I("mass", mass=1.0))
    g.connect("push", "mass")
    res = compile_graph(g, tmp_path).Model().simulate(2.0, method="RK45", max_step=0.01, t_eval=[0.5, 2.0])
    assert res.y[0, 0] == 0.0 and abs(res.y[0, 1] - 3.0) < 0.05


def tray_on_springs(N=5):
    """A scalar mass resting on N parallel springs and dampers (an array), joined by a spread TF."""
    from bondgraph.language.elements import Modulus

    g = BondGraph("tray")
    m = g.parameter("m", 2.0)
    k = g.parameter("k", np.linspace(100.0, 300.0, N))
    c = g.parameter("c", np.full(N, 0.5))
    g.add(One("v"))
    g.add(I("tray", mass=m))
    g.add(Se("weight", effort=-m * 9.81))
    g.connect("v", "tray")
    g.connect("weight", "v")
    g.add(TF("spread", Modulus.spread(N)))
    g.connect("v", "spread")
    with g.array("leg", N):
        g.add(One("stretch"))
        g.add(C("spring", effort=lambda q: k * q + 1e3 * q ** 3))
        g.add(R("damper", r=c))
        g.connect("stretch", "spring")
        g.connect("stretch", "damper")
    g.connect("spread", "leg.stretch")
    return g


def test_scalar_body_on_an_array_of_springs(tmp_path):
    N = 5
    model = compile_graph(tray_on_springs(N), tmp_path).Model()
    k, c = np.linspace(100.0, 300.0, N), np.full(N, 0.5)
    x = np.random.default_rng(8).normal(size=1 + N) * 0.1
    p, q = x[0], x[1:]
    v = p / 2.0
    dx = model.rhs(0.0, x)
    assert np.isclose(dx[0], -2.0 * 9.81 - np.sum(k * q + 1e3 * q ** 3 + c * v))
    assert np.allclose(dx[1:], v)
    J = model.jac(0.0, x).toarray()
    fd = fd_jacobian(model, x)
    assert np.allclose(J, fd, rtol=1e-6, atol=1e-7)
    residual, allowed = power_residual(model, x)
    assert abs(residual) <= allowed


def test_summary_names_junctions_so_their_counts_do_not_read_as_numbers():
    from bondgraph.language.loader import load_model

    from .conftest import MODELS

    text = load_model(MODELS / "mass_spring_damper.py").graph.summary()
    assert "1 1-junction" in text and "5 elements" in text and "4 bonds" in text
