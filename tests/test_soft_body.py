"""The FEM soft body inside bond graphs: static sag, run-time parameters, node tables, node selections."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps
import scipy.sparse.linalg as sla

from bondgraph import BondGraph, Se
from bondgraph.fem import add_soft_body, box_mesh

from .conftest import compile_graph, power_residual


def _sidecar_matrix(path, name):
    data = np.load(path)
    return sps.csr_matrix((data[f"{name}.data"], data[f"{name}.indices"], data[f"{name}.indptr"]),
                          shape=tuple(data[f"{name}.shape"]))


@pytest.mark.parametrize("lumped", [False, True])
def test_soft_block_settles_to_static_sag(compiled, lumped):
    mod = compiled("soft_block", lumped=lumped)
    model = mod.Model()
    n = len(model.x0) // 2
    sidecar = mod.__file__.replace(".py", ".npz")
    K = model.parameters["E"] * _sidecar_matrix(sidecar, "block_K1")
    load = -np.load(sidecar)["param.block_load_z"] * model.parameters["g_acc"] * model.parameters["rho"]
    static = sla.spsolve(K.tocsc(), load)
    res = model.simulate(0.12, method="DOP853", rtol=1e-8, atol=1e-14, t_eval=[0.12])
    assert np.abs(res.y[n:, -1] - static).max() <= 1e-6 * np.abs(static).max()


def test_soft_block_state_names_and_dof_table(compiled):
    model = compiled("soft_block").Model()
    assert model.state_names[0] == "block.inertia.p[0]"
    assert model.state_names[1620] == "block.stiffness.q[0]"
    table = model.table("block.dofs")
    assert len(table["node"]) == 1620
    assert np.all(table["z"] > 0)  # the bottom face is fixed, so no state sits at z = 0
    assert set(np.unique(table["direction"])) == {0, 1, 2}
    top = np.isclose(table["z"], 0.03)
    assert top.sum() == 3 * 36 * 5  # the 180 top-face nodes, three directions each


def test_runtime_parameters_rescale_the_fields(compiled):
    mod = compiled("soft_block", nx=7, ny=2, nz=2)
    soft, stiff = mod.Model(E=1e6), mod.Model(E=2e6)
    x = np.random.default_rng(0).normal(size=len(soft.x0)) * 1e-4
    n = len(x) // 2
    x[:n] = 0.0  # no motion: the momentum rate is -E K q + gravity
    gravity = soft.rhs(0.0, np.zeros_like(x))[:n]
    assert np.allclose(stiff.rhs(0.0, x)[:n] - gravity, 2 * (soft.rhs(0.0, x)[:n] - gravity))


def pressed_block(tmp_path, lumped):
    """A small block whose top-face nodes are pushed down by an array of 3-vector forces."""
    g = BondGraph(f"pressed_{int(lumped)}")
    E, rho, alpha, press = g.parameters_from(E=1e6, rho=1000.0, alpha=300.0, press=0.01)
    mesh = box_mesh((0.1, 0.04, 0.03), (6, 3, 2))
    body = add_soft_body(g, "block", mesh, E=E, rho=rho, nu=0.4, alpha=alpha, gravity=(0, 0, 0), lumped=lumped)
    top = mesh.faces["zmax"]
    junction = body.attach(g, top, "top")
    g.add(Se("press", effort=[0, 0, -press], size=3, lanes=len(top)))
    g.connect("press", junction)
    return compile_graph(g, tmp_path), body, top


@pytest.mark.parametrize("lumped", [False, True])
def test_selection_transformer_loads_chosen_nodes(tmp_path, lumped):
    mod, body, top = pressed_block(tmp_path, lumped)
    model = mod.Model()
    n = len(model.x0) // 2
    f = np.zeros(body.mesh.n_dofs)
    f[3 * top + 2] = -0.01
    static = sla.spsolve((1e6 * body.K1).tocsc(), f[body.dofmap.free])
    method = "Radau" if lumped else "DOP853"
    res = model.simulate(0.15, method=method, rtol=1e-8, atol=1e-14, t_eval=[0.15])
    assert np.abs(res.y[n:, -1] - static).max() <= 1e-6 * np.abs(static).max()
    for x in np.random.default_rng(1).normal(size=(3, 2 * n)) * 1e-4:
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed


def test_soft_body_jacobian_matches_finite_differences(tmp_path):
    mod, _, _ = pressed_block(tmp_path, lumped=False)
    model = mod.Model()
    x = np.random.default_rng(2).normal(size=len(model.x0)) * 1e-4
    J = model.jac(0.0, x).toarray()
    cols = np.random.default_rng(3).choice(len(x), size=12, replace=False)
    for j in cols:
        e = np.zeros(len(x))
        e[j] = 1e-7
        fd = (model.rhs(0.0, x + e) - model.rhs(0.0, x - e)) / 2e-7
        assert np.allclose(J[:, j], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max() + 1e-12)
