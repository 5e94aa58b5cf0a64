"""The contact's Kelvin-Voigt friction law (add_sphere_contact stick_law="kelvin-voigt", the paper's): the stick
spring parallel to the tangential damper, in series with the slip element, a nonlinear loop of 3 torn
variables per node solved by Newton. On a coarse block with the sphere pressed in and sliding, against the
law's closed form (a return map): the whole tangential force, damping included, within mu N plus the
regularisation; the spring-damper force itself while below the limit; power balance; the Jacobian through
the loop; and the default law, whose damper is outside the limit, exceeding it."""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph import ModelError
from bondgraph.scenes import sphere_on_block

from .conftest import COARSE, compile_graph, power_residual

C_T = 1.0  # N s/m: the tangential damper (k_t = 2e4 N/m, eta = 1 N s/m: COARSE)


def sliding(law: str):
    """The sphere 0.2 mm into the coarse block's middle and sliding along x at 0.3 m/s."""
    return sphere_on_block(f"slide_{law.replace('-', '_')}", start=(0.1, 0.02, 0.0498), velocity=(0.3, 0.0, 0.0),
                           stick_law=law, c_t=C_T, **COARSE)


@pytest.fixture(scope="module")
def kv(tmp_path_factory):
    return compile_graph(sliding("kelvin-voigt"), tmp_path_factory.mktemp("kelvin_voigt")).Model()


@pytest.fixture(scope="module")
def states(kv):
    """States along 6 ms of the slide (the ball presses in, the nodes stick, then slip), and those states with
    the stick stretch scaled down (all stick) and up (all that touch slip)."""
    res = kv.simulate(0.006, method="RK45", rtol=1e-6, atol=1e-9, max_step=1e-4, t_eval=np.linspace(0, 0.006, 7))
    stick = [i for i, n in enumerate(kv.state_names) if n.startswith("contact.stick")]
    out = [res.y[:, k] for k in range(1, res.t.size)]
    for scale in (1e-3, 30.0):
        x = res.y[:, -1].copy()
        x[stick] *= scale
        out.append(x)
    return out


def lanes(model, x):
    """Per node in contact: the friction force on the node's tangent plane, the Coulomb limit mu N, the slip
    velocity's tangential part, the force of the Kelvin-Voigt element were the node to stick, and n."""
    s = model.signals(0.0, x)
    mu, eta = (model.parameters[k] for k in ("mu", "eta"))
    normal_force = s["e_contact_normal_contact_gap_rate"]
    touching = normal_force > 0
    n = np.array([s[f"e_contact_relative_contact_normal_{a}"] for a in range(3)])[:, touching] / normal_force[touching]
    tangential = np.array([s[f"e_contact_relative_contact_tangent_{a}"] for a in range(3)])[:, touching]
    slip = np.array([s[f"f_contact_slip_{a}"] for a in range(3)])[:, touching]
    slide = np.array([s[f"f_contact_tangent_contact_slide_{a}"] for a in range(3)])[:, touching]
    spring = np.array([s[f"e_contact_stick_{a}"] for a in range(3)])[:, touching]  # k_t times the stretch
    trial = spring + C_T * slide  # the Kelvin-Voigt force if the slip velocity were zero
    trial_t = trial - (trial * n).sum(axis=0) * n
    slip_t = slip - (slip * n).sum(axis=0) * n
    return tangential, mu * normal_force[touching], slip_t, trial_t, eta


def test_the_law_is_a_newton_loop_per_node(kv):
    assert callable(kv._loop0) and callable(kv._loop0_sensitivity)
    assert type(kv).__init__.__globals__["ELEMENTS"]["contact.kelvin_voigt"] == "1"
    assert kv._loop0_last.shape == (3, 27)  # a warm start per torn variable and node


def test_the_newton_root_is_the_return_map(kv, states):
    """|F_t| + (c_t / eta) max(|F_t| - mu N, 0) = |G_t|, F_t along G_t (G the Kelvin-Voigt force at zero slip):
    the loop's closed form. Below the limit the node sticks with the whole spring-damper force."""
    stuck = slipping = 0
    for x in states:
        force, limit, slip_t, trial_t, eta = lanes(kv, x)
        size, trial = np.linalg.norm(force, axis=0), np.linalg.norm(trial_t, axis=0)
        expected = np.where(trial <= limit, trial, (trial + C_T / eta * limit) / (1 + C_T / eta))
        assert np.allclose(size, expected, rtol=1e-9, atol=1e-12)
        assert np.allclose(force * trial, trial_t * size, rtol=1e-8, atol=1e-12)  # along G_t
        held = trial < limit * (1 - 1e-9)
        assert np.all(np.linalg.norm(slip_t, axis=0)[held] <= 1e-12)  # sticking: no slip at all
        stuck += held.sum()
        slipping += (~held).sum()
    assert stuck > 0 and slipping > 0  # both regimes were met


def test_a_lane_whose_inputs_did_not_move_keeps_its_root_bit_for_bit(kv, states):
    """What coloured differences rely on: moving one node changes no other node's friction force, and the
    roots do not depend on the warm start (a fresh module finds the same bits)."""
    x = states[-3]
    names = kv.state_names
    before = kv.signals(0.0, x)
    e = np.zeros(len(x))
    e[names.index("block.stiffness.q[150]")] = 1e-9
    after = kv.signals(0.0, x + e)
    moved = np.zeros(27, dtype=bool)
    for key in before:
        if key.startswith("w_contact"):  # the loop's inputs picked out of the block's displacements
            moved |= np.asarray(before[key] != after[key])
    for a in range(3):
        same = before[f"e_contact_slip_{a}"] == after[f"e_contact_slip_{a}"]
        assert np.all(same[~moved])
    fresh = type(kv)()
    for a in range(3):
        assert np.array_equal(fresh.signals(0.0, x)[f"e_contact_slip_{a}"], kv.signals(0.0, x)[f"e_contact_slip_{a}"])


def test_the_whole_tangential_force_is_within_the_coulomb_limit(kv, states):
    """|F_t| = mu N + eta |v_slip,t| while slipping, <= mu N while sticking: the damping is inside the bound."""
    for x in states:
        force, limit, slip_t, _, eta = lanes(kv, x)
        size = np.linalg.norm(force, axis=0)
        assert np.all(size <= limit + eta * np.linalg.norm(slip_t, axis=0) + 1e-12 * (1 + limit))


def test_the_default_law_puts_the_damper_outside_the_limit(tmp_path, states):
    model = compile_graph(sliding("spring"), tmp_path, exact_jacobian=False).Model()
    excess = []
    for x in states[:-2]:  # the same states: the default law has the same state layout
        force, limit, slip_t, _, eta = lanes(model, x)
        excess.append((np.linalg.norm(force, axis=0) - limit - eta * np.linalg.norm(slip_t, axis=0)).max())
    assert max(excess) > 1e-3  # newtons: the damper's force c_t v on top of the limit


def test_power_balance_and_dissipation(kv, states):
    for x in states:
        residual, allowed = power_residual(kv, x, scale=1e-2)
        assert abs(residual) <= allowed
        assert kv.power(0.0, x)["dissipated"] >= 0.0


def test_jacobian_through_the_loop(kv, states):
    x = states[-3]
    J = kv.jac(0.0, x).toarray()
    names = kv.state_names
    columns = [names.index(n) for n in ("ball.position.x[0]", "ball.linear.p[0]", "contact.stick.q[39]",
                                        "contact.stick.q[40]", "ball.angular.p[1]")]
    for j in columns:
        h = 1e-7 * max(1e-3, abs(x[j]))
        e = np.zeros(len(x))
        e[j] = h
        fd = (kv.rhs(0.0, x + e) - kv.rhs(0.0, x - e)) / (2 * h)
        assert np.allclose(J[:, j], fd, rtol=1e-4, atol=1e-4 * np.abs(fd).max() + 1e-6), names[j]


def test_the_slide_is_slowed_and_the_ball_spun_up(kv):
    names = kv.state_names
    res = kv.simulate(0.01, method="RK45", rtol=1e-6, atol=1e-9, max_step=1e-4)
    vx = res.y[names.index("ball.linear.p[0]")] / 2.0
    omega_y = res.y[names.index("ball.angular.p[1]")] / (0.4 * 2.0 * 0.02 ** 2)
    assert vx[-1] < 0.3 and omega_y[-1] > 0.3  # friction takes momentum out and rolls the ball forward


def test_an_unknown_stick_law_is_refused():
    with pytest.raises(ModelError, match="stick_law must be one of 'spring', 'kelvin-voigt'"):
        sphere_on_block("bad", stick_law="maxwell", **COARSE)
