"""The 3-D rigid-body component: Euler's equations through the gyroscopic MGY, quaternion kinematics, and
forces at body points through the [r x] MTF."""

from __future__ import annotations

import numpy as np
import sympy as sp

from bondgraph import BondGraph, Se
from bondgraph.components import add_rigid_body
from bondgraph.components.rigid_body import quaternion_matrix

from .conftest import compile_graph, fd_jacobian, power_residual

J = np.diag([0.01, 0.02, 0.03])


def test_torque_free_body_conserves_energy_momentum_and_unit_quaternion(tmp_path):
    g = BondGraph("spinning_top")
    body = add_rigid_body(g, "body", 2.0, sp.Matrix(J), omega=(1.0, 5.0, 0.2))  # near the unstable axis
    g.output("L", body.world_angular_momentum())
    model = compile_graph(g, tmp_path).Model()
    res = model.simulate(10.0, method="DOP853", rtol=1e-11, atol=1e-12)
    energy = np.array([model.energy(res.y[:, k]) for k in range(res.t.size)])
    assert np.ptp(energy) < 1e-9 * energy[0]
    L = res.outputs["L"]
    assert np.abs(L - L[:, :1]).max() < 1e-9 * np.linalg.norm(L[:, 0])
    q = res.y[[model.state_names.index(f"body.orientation.x[{k}]") for k in range(4)]]
    assert np.abs(np.linalg.norm(q, axis=0) - 1).max() < 1e-9
    h = res.y[3:6]
    assert np.ptp(h[1]) > 0.1  # it really tumbles (rotation about the intermediate axis is unstable)


def test_free_fall_is_a_parabola(tmp_path):
    g = BondGraph("falling_body")
    add_rigid_body(g, "ball", 2.0, sp.eye(3) * 3.2e-4, gravity=(0, 0, -9.81), position=(0, 0, 0.08),
                   velocity=(0.1, 0, 0))
    model = compile_graph(g, tmp_path).Model()
    t = np.linspace(0, 0.1, 11)
    res = model.simulate(0.1, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    z = res.state("ball.position.x[2]")
    assert np.allclose(z, 0.08 - 9.81 * t ** 2 / 2, atol=1e-12)
    assert np.allclose(res.state("ball.position.x[0]"), 0.1 * t, atol=1e-12)


def pushed_body():
    g = BondGraph("pushed_body")
    body = add_rigid_body(g, "body", 1.5, sp.Matrix(J), omega=(0.3, -0.2, 0.5))
    point = body.point(g, "tip", (0.1, 0.02, -0.05))
    g.add(Se("push", effort=[0.4, -1.0, 0.7]))
    g.connect("push", point)
    return g


def test_force_at_a_body_point_gives_force_and_torque(tmp_path):
    model = compile_graph(pushed_body(), tmp_path).Model()
    rng = np.random.default_rng(0)
    x = rng.normal(size=13)
    x[9:13] /= np.linalg.norm(x[9:13])
    dx = model.rhs(0.0, x)
    F, r = np.array([0.4, -1.0, 0.7]), np.array([0.1, 0.02, -0.05])
    R = np.array(quaternion_matrix(sp.Matrix(x[9:13])).evalf(), dtype=float)
    h = x[3:6]
    omega = np.linalg.solve(J, h)
    assert np.allclose(dx[0:3], F)
    assert np.allclose(dx[3:6], np.cross(r, R.T @ F) + np.cross(h, omega))
    assert np.allclose(dx[6:9], x[0:3] / 1.5)
    signals = model.signals(0.0, x)
    point_velocity = np.array([signals[f"f_push_{k}"] for k in range(3)])
    assert np.allclose(point_velocity, x[0:3] / 1.5 + R @ np.cross(omega, r))  # eq. 4 of the paper
    for x in rng.normal(size=(4, 13)):
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed


def test_rigid_body_jacobian_matches_finite_differences(tmp_path):
    model = compile_graph(pushed_body(), tmp_path, name="pushed_jac").Model()
    x = np.random.default_rng(1).normal(size=13)
    J_exact = model.jac(0.0, x)
    fd = fd_jacobian(model, x)
    assert np.allclose(J_exact, fd, rtol=1e-6, atol=1e-7)
