"""The sphere-on-nodes penalty contact (normal direction): geometry, power balance, a bounce, and the exact
Jacobian, which for this scene comes from the forward-mode derivative program over the assignments."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from bondgraph import BondGraph
from bondgraph.components import add_rigid_body, add_sphere_contact
from bondgraph.fem import add_soft_body, box_mesh

from .conftest import compile_graph, power_residual

RADIUS, MASS = 0.02, 2.0


def drop_scene(height=0.0205, k_n=2e4, c_n=5.0):
    g = BondGraph("small_drop")
    E, rho, alpha, g_acc, k, c = g.parameters_from(E=1.75971e6, rho=1148.0, alpha=400.0, g_acc=9.81, k_n=k_n,
                                                   c_n=c_n)
    mesh = box_mesh((0.2, 0.04, 0.03), (7, 2, 2))
    soft = add_soft_body(g, "block", mesh, E=E, rho=rho, nu=0.45, alpha=alpha, gravity=(0, 0, -g_acc),
                         lumped=True)
    junction = soft.attach(g, mesh.faces["zmax"], "top")
    body = add_rigid_body(g, "ball", MASS, sp.eye(3) * 0.4 * MASS * RADIUS ** 2, gravity=(0, 0, -g_acc),
                          position=(0.0857142857, 0.02, 0.03 + height))
    add_sphere_contact(g, "contact", body, RADIUS, soft, junction, stiffness=k, damping=c)
    return g


@pytest.fixture(scope="module")
def drop(tmp_path_factory):
    return compile_graph(drop_scene(), tmp_path_factory.mktemp("contact"))


def test_gap_state_starts_at_the_geometric_gap(drop):
    model = drop.Model()
    names = model.state_names
    gaps = np.array([model.x0[names.index(f"contact.gap.q[{i}]")] for i in range(24)])
    assert gaps.max() == pytest.approx(-0.0005, abs=1e-12)  # the node under the ball: 0.5 mm below it
    assert np.all(gaps < 0)


def test_power_balance_in_and_out_of_contact(drop):
    model = drop.Model()
    rng = np.random.default_rng(4)
    z = model.state_names.index("ball.position.x[2]")
    for shift in (0.0, -0.001, -0.002):  # out of contact, then pressed 0.5 and 1.5 mm in
        x = model.x0.copy()
        x[z] += shift
        gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
        x[gaps] -= shift  # keep the gap states equal to the geometry
        x += rng.normal(size=len(x)) * 1e-7
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed
        if shift < 0:
            assert model.power(0.0, x)["dissipated"] >= 0.0


def test_the_ball_bounces_off_the_block(drop):
    model = drop.Model()
    names = model.state_names
    z, pz = names.index("ball.position.x[2]"), names.index("ball.linear.p[2]")
    res = model.simulate(0.12, method="RK45", rtol=1e-6, atol=1e-9, max_step=2e-4, t_eval=np.linspace(0, 0.12, 241))
    height = res.y[z] - (0.03 + RADIUS)
    assert height.min() < -5e-4  # it presses into the block ...
    first = np.argmax(res.y[pz] > 0)
    assert first > 0 and res.y[pz, first:].max() > 0.05 * MASS  # ... and is thrown back up
    energy = np.array([model.energy(res.y[:, k]) for k in range(res.t.size)])
    assert np.all(np.isfinite(energy))


def test_exact_jacobian_in_contact(drop):
    model = drop.Model()
    names = model.state_names
    x = model.x0.copy()
    x[names.index("ball.position.x[2]")] -= 0.0015  # 1 mm into the block
    gaps = [i for i, n in enumerate(names) if n.startswith("contact.gap")]
    x[gaps] += 0.0015
    x += np.random.default_rng(6).normal(size=len(x)) * 1e-7
    J = model.jac(0.0, x).toarray()
    for j in list(range(0, len(x), 7)) + [names.index(f"ball.position.x[{k}]") for k in range(3)]:
        def central(h):
            e = np.zeros(len(x))
            e[j] = h
            return (model.rhs(0.0, x + e) - model.rhs(0.0, x - e)) / (2 * h)
        h = 1e-5 * max(1e-3, abs(x[j]))
        reference = (4 * central(h / 2) - central(h)) / 3
        rounding = 1e3 * np.finfo(float).eps * (np.abs(model.rhs(0.0, x)) + 1.0) / h  # |q| ~ 1 in rates
        assert np.all(np.abs(J[:, j] - reference) <= 1e-5 * np.abs(reference).max() + rounding), names[j]


def test_module_compiled_without_jacobian_says_so(tmp_path):
    from .test_language import duffing

    mod = compile_graph(duffing("no_jac"), tmp_path, exact_jacobian=False)
    model = mod.Model()
    with pytest.raises(mod.SimulationError, match="Jacobian"):
        model.jac(0.0, model.x0)
    with pytest.raises(mod.SimulationError, match="Radau"):
        model.simulate(1.0, method="Radau")
    assert model.simulate(1.0, method="RK45").y.shape[0] == 2


def sliding_scene():
    g = BondGraph("sliding_ball")
    E, rho, alpha, g_acc, k, c = g.parameters_from(E=1.75971e6, rho=1148.0, alpha=400.0, g_acc=9.81, k_n=2e4,
                                                   c_n=5.0)
    mesh = box_mesh((0.2, 0.04, 0.03), (7, 2, 2))
    soft = add_soft_body(g, "block", mesh, E=E, rho=rho, nu=0.45, alpha=alpha, gravity=(0, 0, -g_acc),
                         lumped=True)
    junction = soft.attach(g, mesh.faces["zmax"], "top")
    body = add_rigid_body(g, "ball", MASS, sp.eye(3) * 0.4 * MASS * RADIUS ** 2, gravity=(0, 0, -g_acc),
                          position=(0.0857142857, 0.02, 0.0495), velocity=(0.2, 0, 0))
    add_sphere_contact(g, "contact", body, RADIUS, soft, junction, stiffness=k, damping=c, friction=0.5,
                       stick_stiffness=2e4, stick_damping=1.0, slip_viscosity=1.0)
    return g


@pytest.fixture(scope="module")
def sliding(tmp_path_factory):
    return compile_graph(sliding_scene(), tmp_path_factory.mktemp("friction")).Model()


def test_friction_power_balance_sticking_and_slipping(sliding):
    names = sliding.state_names
    stick = [i for i, n in enumerate(names) if n.startswith("contact.stick")]
    rng = np.random.default_rng(2)
    for scale in (1e-6, 1e-3):  # stretch well below, and far above, the Coulomb limit
        x = sliding.x0.copy()
        x[stick] = rng.normal(size=len(stick)) * scale
        residual, allowed = power_residual(sliding, x)
        assert abs(residual) <= allowed
        assert sliding.power(0.0, x)["dissipated"] >= 0.0


def test_zero_slip_velocity_is_well_defined(sliding):
    x = sliding.x0.copy()
    x[sliding.state_names.index("ball.linear.p[0]")] = 0.0  # no sliding, no stretch: tangent undefined in eq. 7
    dx = sliding.rhs(0.0, x)
    assert np.all(np.isfinite(dx))
    assert np.all(np.isfinite(sliding.jac(0.0, x).toarray()))


def test_friction_slows_sliding_and_spins_the_ball_up(sliding):
    names = sliding.state_names
    res = sliding.simulate(0.02, method="RK45", rtol=1e-6, atol=1e-10, max_step=1e-4)
    vx = res.y[names.index("ball.linear.p[0]")] / MASS
    omega_y = res.y[names.index("ball.angular.p[1]")] / (0.4 * MASS * RADIUS ** 2)
    assert vx[-1] < 0.19  # friction takes momentum out of the slide ...
    assert omega_y[-1] > 1.0  # ... and its torque rolls the ball forward (omega_y > 0 for +x)


def test_friction_without_a_stick_spring_is_reported():
    from bondgraph import ModelError

    g = BondGraph("no_stick")
    mesh = box_mesh((0.2, 0.04, 0.03), (2, 1, 1))
    soft = add_soft_body(g, "block", mesh, E=1e6, rho=1000.0, nu=0.4, lumped=True)
    junction = soft.attach(g, mesh.faces["zmax"], "top")
    body = add_rigid_body(g, "ball", 1.0, sp.eye(3) * 1e-4, position=(0.1, 0.02, 0.06))
    with pytest.raises(ModelError, match="stick_stiffness"):
        add_sphere_contact(g, "contact", body, 0.02, soft, junction, stiffness=1e4, damping=1.0, friction=0.5)
