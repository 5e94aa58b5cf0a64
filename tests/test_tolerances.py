"""Absolute tolerances that mean the same in every state: a scalar atol bounds a momentum's error as its
velocity's (atol times the mass), a displacement's as a length."""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph import C, I, BondGraph, One, R, Se
from bondgraph.fem import box_mesh, constrain, mass
from bondgraph_runtime import SimulationError, load_module

from .conftest import GENERATED, compile_graph


def _module(name):
    return load_module(GENERATED / f"{name}.py")


def test_each_momentum_is_scaled_by_its_mass():
    module = _module("mass_spring_damper")
    assert list(module.Model().atol_scale) == [1.0, 1.0]
    model = module.Model(m=2.5)
    assert model.state_names == ["mass.p", "spring.q"]
    assert list(model.atol_scale) == [2.5, 1.0]


def test_the_scene_scales_block_nodes_and_the_sphere_by_their_masses():
    model = _module("sphere_drop").Model()
    scale = dict(zip(model.state_names, model.atol_scale))
    mesh = box_mesh((0.2, 0.04, 0.03), (35, 4, 3))
    nodal = model.parameters["rho"] * constrain(mesh, ("zmin",)).reduce(mass(mesh, 1.0, lumped=True)).diagonal()
    block = np.array([scale[f"block.inertia.p[{i}]"] for i in range(nodal.size)])
    np.testing.assert_allclose(block, nodal, rtol=1e-12)
    m, r = model.parameters["mass"], model.parameters["radius"]
    for k in range(3):
        assert scale[f"ball.linear.p[{k}]"] == m
        assert scale[f"ball.angular.p[{k}]"] == pytest.approx(0.4 * m * r ** 2, rel=1e-15)
    others = [v for name, v in scale.items() if ".p[" not in name]
    assert others and set(others) == {1.0}


def test_a_consistent_mass_is_scaled_by_its_diagonal():
    model = _module("soft_block").Model()
    mesh = box_mesh((0.2, 0.04, 0.03), (35, 4, 3))
    consistent = constrain(mesh, ("zmin",)).reduce(mass(mesh, 1.0, lumped=False)).diagonal()
    n = consistent.size
    np.testing.assert_allclose(model.atol_scale[:n], model.parameters["rho"] * consistent, rtol=1e-12)
    assert set(model.atol_scale[n:]) == {1.0}


def _oscillator(flow=None):
    g = BondGraph("oscillator")
    m, k = g.parameters_from(m=0.5, k=50.0)
    g.add(Se("push", effort=1.0))
    g.add(One("v"))
    g.add(I("mass", flow=flow) if flow else I("mass", mass=m))
    g.add(C("spring", stiffness=k))
    g.add(R("damper", r=0.1))
    g.connect("push", "v")
    for element in ("mass", "spring", "damper"):
        g.connect("v", element)
    return g


def test_a_nonlinear_inertia_keeps_its_momentum_unscaled(tmp_path):
    module = compile_graph(_oscillator(flow=lambda p: p + p ** 3), tmp_path)
    assert list(module.Model().atol_scale) == [1.0, 1.0]
    assert "a nonlinear law, its momentum unscaled" in (tmp_path / "oscillator.py").read_text()


def test_a_scaled_atol_is_the_array_of_atol_times_each_mass():
    model = _module("mass_spring_damper").Model(m=0.01, k=1.0)
    scaled = model.simulate(1.0, rtol=1e-9, atol=1e-7)
    array = model.simulate(1.0, rtol=1e-9, atol=1e-7 * model.atol_scale)
    plain = model.simulate(1.0, rtol=1e-9, atol=1e-7, scale_atol=False)
    assert scaled.stats["atol_scaled"] and not plain.stats["atol_scaled"] and not array.stats["atol_scaled"]
    assert scaled.stats["nfev"] == array.stats["nfev"]
    np.testing.assert_array_equal(scaled.y, array.y)
    assert plain.stats["nfev"] != scaled.stats["nfev"]


@pytest.mark.parametrize("method", ["RK45", "RosenbrockW"])
def test_the_same_motion_is_as_accurate_whatever_the_mass(method):
    """Scale mass, stiffness, damping and force by one factor: the velocities and displacements do not change.
    Where atol dominates (tiny rtol), a scaled atol takes the same steps for both and makes the same velocity
    error; unscaled, 1e-6 on a momentum of 1e-4 kg is a looser bound on the light model's velocity."""
    module = _module("mass_spring_damper")
    samples = np.linspace(0.0, 2.0, 41)
    cost, error = {}, {}
    for label, factor in (("heavy", 1.0), ("light", 1e-4)):
        model = module.Model(m=factor, k=100 * factor, c=0.4 * factor, F=factor)
        exact = model.simulate(2.0, method="DOP853", rtol=1e-13, atol=1e-15 * model.atol_scale, t_eval=samples)
        for scaled in (True, False):
            result = model.simulate(2.0, method=method, rtol=1e-12, atol=1e-6, scale_atol=scaled, t_eval=samples)
            cost[label, scaled] = result.stats["nfev"]
            error[label, scaled] = np.abs(result.y[0] - exact.y[0]).max() / factor  # a velocity error
    assert cost["heavy", True] > 50
    assert abs(cost["light", True] - cost["heavy", True]) <= 0.01 * cost["heavy", True]
    assert error["light", True] == pytest.approx(error["heavy", True], rel=0.5)
    assert error["light", False] > 5 * error["light", True]


def test_a_bad_scale_names_the_state():
    model = _module("mass_spring_damper").Model()
    model.atol_scale[0] = 0.0
    with pytest.raises(SimulationError, match=r"state 'mass\.p' .* has the tolerance scale 0"):
        model.simulate(1.0)
    assert model.simulate(0.1, scale_atol=False).stats["complete"]


def test_a_dict_gives_an_element_its_own_tolerance():
    model = _module("mass_spring_damper").Model(m=0.01, k=1.0)
    by_element = model.simulate(1.0, rtol=1e-9, atol={"*": 1e-7, "mass": 1e-5})
    array = model.simulate(1.0, rtol=1e-9, atol=np.array([1e-5 * 0.01, 1e-7]))  # mass.p scaled by m, spring.q
    assert by_element.stats["atol"] == {"*": 1e-7, "mass": 1e-5} and by_element.stats["atol_scaled"]
    assert by_element.stats["nfev"] == array.stats["nfev"]
    np.testing.assert_array_equal(by_element.y, array.y)
    with pytest.raises(SimulationError, match=r"atol names 'damper', which has no states"):
        model.simulate(1.0, atol={"*": 1e-7, "damper": 1e-5})
    with pytest.raises(SimulationError, match=r"atol: a dict of tolerances needs '\*'"):
        model.simulate(1.0, atol={"mass": 1e-5})
    with pytest.raises(SimulationError, match=r"atol\['mass'\] = -1"):
        model.simulate(1.0, atol={"*": 1e-7, "mass": -1.0})
