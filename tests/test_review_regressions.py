"""Regressions for bugs found in review: each builds the smallest graph that used to fail."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import sympy as sp

from bondgraph import GY, TF, BondGraph, C, CausalityError, I, One, ParameterError, R, Se, Sf, Zero
from bondgraph.passes.causality import assign_causality
from bondgraph.passes import derive
from models.chain import incidence

from .conftest import compile_graph, fd_jacobian, power_residual


def chain_with(damper=None, N=4, energy=None, drive=None):
    g = BondGraph("chain_variant")
    with g.array("cell", N):
        g.add(One("v"))
        g.add(I("mass", mass=1.0))
        g.add(One("stretch"))
        g.add(C("spring", stiffness=10.0) if energy is None else C("spring", energy=energy))
        g.add(R("damper", r=0.4) if damper is None else R("damper", effort=damper))
        g.connect("v", "mass")
        g.connect("stretch", "spring")
        g.connect("stretch", "damper")
        if drive is not None:
            g.add(Sf("drive", flow=drive))
    g.add(TF("coupling", incidence(N)))
    g.connect("cell.v", "coupling")
    g.connect("coupling", "cell.stretch")
    return g


def test_nonlinear_array_law_through_a_matrix_has_an_exact_jacobian(tmp_path):
    model = compile_graph(chain_with(damper=lambda f: 0.5 * f ** 3), tmp_path).Model()
    x = np.random.default_rng(0).normal(size=8)
    assert np.allclose(model.jac(0.0, x).toarray(), fd_jacobian(model, x), rtol=1e-6, atol=1e-7)


def test_lane_energy_sums_print_with_parentheses(tmp_path):
    model = compile_graph(chain_with(energy=lambda q: q ** 2 * (1 + q)), tmp_path).Model()
    q = np.array([0.1, 0.2, 0.3, 0.4])
    x = np.concatenate([np.zeros(4), q])
    assert model.energy(x) == pytest.approx(np.sum(q ** 2 * (1 + q)))
    residual, allowed = power_residual(model, np.concatenate([np.ones(4) * 0.3, q]))
    assert abs(residual) <= allowed


def test_constant_flow_source_in_an_array_feeds_a_matrix(tmp_path):
    g = BondGraph("driven")
    with g.array("cell", 3):
        g.add(Sf("drive", flow=1.5))
        g.add(One("v"))
        g.connect("drive", "v")
    g.add(TF("map", incidence(3)))
    g.add(C("springs", stiffness=2.0, lanes=3))
    g.connect("cell.v", "map")
    g.connect("map", "springs")
    model = compile_graph(g, tmp_path).Model()
    assert np.allclose(model.rhs(0.0, np.zeros(3)), incidence(3) @ np.full(3, 1.5))


def test_switched_law_compiles_with_zero_delta(tmp_path):
    g = BondGraph("ground_contact")
    g.add(One("v"))
    g.add(I("mass", mass=1.0))
    g.add(C("ground", effort=lambda q: 100 * q * sp.Heaviside(-q, 1) + 2 * q))
    g.add(Se("weight", effort=-9.81))
    g.connect("v", "mass")
    g.connect("v", "ground")
    g.connect("weight", "v")
    model = compile_graph(g, tmp_path).Model()
    for x in ([0.3, -0.01], [0.3, 0.01]):
        x = np.array(x)
        assert np.allclose(model.jac(0.0, x), fd_jacobian(model, x), rtol=1e-6, atol=1e-6)


def test_max_on_lanes_prints_with_numpy(tmp_path):
    g = BondGraph("one_sided")
    with g.array("cell", 3):
        g.add(One("v"))
        g.add(I("mass", mass=1.0))
        g.add(C("stop", effort=lambda q: 100 * sp.Max(q, 0)))
        g.connect("v", "mass")
        g.connect("v", "stop")
    model = compile_graph(g, tmp_path).Model()
    x = np.array([1.0, 1.0, 1.0, -0.1, 0.0, 0.2])
    assert np.allclose(model.rhs(0.0, x)[:3], [0.0, 0.0, -20.0])


@pytest.mark.parametrize("name", ["x", "t", "numpy", "_k0", "lambda", "Model"])
def test_parameter_names_that_would_clash_in_generated_code_are_renamed(tmp_path, name):
    g = BondGraph("g")
    k = g.parameter(name, 4.0)
    assert k.name != name and k.name.isidentifier() and not k.name.startswith("_")
    g.add(One("v"))
    g.add(I("mass", mass=1.0))
    g.add(C("spring", stiffness=k))
    for element in ("mass", "spring"):
        g.connect("v", element)
    module = compile_graph(g, tmp_path)
    assert module.Model(**{name: 2.0}).rhs(0.0, np.array([0.0, 1.0]))[0] == -2.0


def test_generated_locals_do_not_shadow_common_parameter_names(tmp_path):
    g = BondGraph("shadow")
    total, values, data, J = g.parameters_from(total=2.0, values=3.0, data=4.0, J=0.5)
    g.add(One("v"))
    g.add(I("mass", mass=J))
    g.add(C("spring", stiffness=total * values))
    g.add(R("damper", r=data))
    for name in ("mass", "spring", "damper"):
        g.connect("v", name)
    model = compile_graph(g, tmp_path).Model()
    x = np.array([0.5, 0.1])
    assert np.allclose(model.rhs(0.0, x), [-6.0 * 0.1 - 4.0 * 1.0, 1.0])
    assert model.energy(x) == pytest.approx(0.25 + 0.03)


def rr_loop_with_nonlinear_r2(order):
    g = BondGraph("rr")
    elements = {"R1": R("R1", r=100.0), "R2": R("R2", effort=lambda f: 220 * f + f ** 3), "R3": R("R3", r=470.0)}
    g.add(Se("source", effort=5.0))
    for junction in (One("series"), Zero("mid"), One("branch")):
        g.add(junction)
    g.add(C("cap", compliance=1e-3))
    for name in order:
        g.add(elements[name])
    g.chain("source", "series", "mid", "branch", "cap")
    g.connect("series", "R1")
    g.connect("mid", "R2")
    g.connect("branch", "R3")
    return g


@pytest.mark.parametrize("order", list(itertools.permutations(["R1", "R2", "R3"])))
def test_resistor_causality_does_not_depend_on_declaration_order(order):
    graph = rr_loop_with_nonlinear_r2(order)
    graph.validate()
    assert assign_causality(graph).resistors["R2"] == "resistance"


def test_two_port_conflict_found_when_both_ports_are_fixed_first():
    g = BondGraph("bad")
    g.add(Se("S", effort=1.0))
    g.add(Zero("z1"))
    g.add(Zero("z2"))
    g.add(TF("tf", 2.0))
    g.add(R("r", r=1.0))
    g.chain("S", "z1", "z2", "r")
    g.connect("z1", "tf")
    g.connect("tf", "z2")
    g.validate()
    with pytest.raises(CausalityError, match="tf"):
        assign_causality(g)


def test_flow_source_imposes_its_value_whatever_the_bond_direction(tmp_path):
    g = BondGraph("reversed_sf")
    g.add(One("j"))
    g.add(Sf("src", flow=2.0))
    g.add(C("cap", stiffness=1.0))
    g.connect("j", "src")
    g.connect("j", "cap")
    model = compile_graph(g, tmp_path).Model()
    assert np.allclose(model.rhs(0.0, np.zeros(1)), [2.0])
    residual, allowed = power_residual(model, np.array([0.3]))
    assert abs(residual) <= allowed


def test_non_square_gyrator_in_the_wrong_causality_is_reported():
    g = BondGraph("bad_gy")
    g.add(Se("a", effort=[1.0, 2.0]))
    g.add(GY("gy", [[1.0, 0.0]]))
    g.add(Se("b", effort=1.0))
    g.connect("a", "gy")
    g.connect("gy", "b")
    with pytest.raises(CausalityError, match="gy"):
        derive(g)


def test_identity_inside_a_rectangular_product_takes_the_inner_size():
    from bondgraph.passes.jacobian import lane_derivative
    from bondgraph.language.symbols import MatVec
    from codegen.printer import CodePrinter

    x, S, A = sp.symbols("x S A")
    op = lane_derivative(MatVec(S, 2 * x + MatVec(A, x)), x)
    code = CodePrinter({x}, {"S": (3, 5), "A": (5, 5)}).op(op, 3, 5)
    assert "identity(5" in code and "identity(3" not in code
