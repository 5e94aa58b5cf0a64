"""Simulations against closed-form solutions and hand-derived equations."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from bondgraph.passes import derive
from bondgraph.language.loader import load_model

from .conftest import MODELS, fd_jacobian


def second_order_step(t, gain, wn, zeta):
    """Unit-step response x(t) of x'' + 2 zeta wn x' + wn^2 x = gain wn^2 (underdamped), from rest."""
    wd = wn * np.sqrt(1 - zeta ** 2)
    return gain * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))


def test_mass_spring_damper_step_response(compiled):
    mod = compiled("mass_spring_damper")
    m, k, c, F = 1.0, 100.0, 0.4, 1.0
    t = np.linspace(0, 10, 2001)
    res = mod.Model().simulate(10.0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    x = res.state("spring.q")
    wn, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
    exact = second_order_step(t, F / k, wn, zeta)
    assert np.max(np.abs(x - exact)) / np.max(np.abs(exact)) < 1e-7
    v = res.state("mass.p") / m
    exact_v = np.gradient(exact, t)
    assert np.max(np.abs(v - exact_v)[5:-5]) / np.max(np.abs(exact_v)) < 1e-3  # sanity on the momentum too


def test_rlc_step_response(compiled):
    mod = compiled("rlc")
    V, Rr, L, Cc = 1.0, 10.0, 0.1, 1e-4
    t = np.linspace(0, 0.1, 2001)
    res = mod.Model().simulate(0.1, method="DOP853", rtol=1e-12, atol=1e-16, t_eval=t)
    q = res.state("capacitor.q")
    wn, zeta = 1 / np.sqrt(L * Cc), Rr / 2 * np.sqrt(Cc / L)
    exact = second_order_step(t, V * Cc, wn, zeta)
    assert np.max(np.abs(q - exact)) / np.max(np.abs(exact)) < 1e-7


def test_rigid_pair_moves_as_one_body(compiled):
    mod = compiled("rigid_pair")
    m1, m2, b, F = 1.0, 3.0, 0.5, 2.0
    assert mod.Model().state_names == ["first.p"]
    t = np.linspace(0, 20, 401)
    res = mod.Model().simulate(20.0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    v = res.state("first.p") / m1
    exact = F / b * (1 - np.exp(-b * t / (m1 + m2)))
    assert np.max(np.abs(v - exact)) < 1e-9


def test_rr_loop_against_circuit_analysis(compiled):
    mod = compiled("rr_loop")
    V, R1, R2, R3, Cap = 5.0, 100.0, 220.0, 470.0, 1e-3
    # Thevenin seen by the capacitor branch: V_th = V R2/(R1+R2), R_th = R1 R2/(R1+R2) + R3
    v_th, r_th = V * R2 / (R1 + R2), R1 * R2 / (R1 + R2) + R3
    t = np.linspace(0, 2, 201)
    res = mod.Model().simulate(2.0, method="DOP853", rtol=1e-12, atol=1e-15, t_eval=t)
    exact = Cap * v_th * (1 - np.exp(-t / (r_th * Cap)))
    assert np.max(np.abs(res.state("cap.q") - exact)) / np.max(exact) < 1e-9


def test_point_mass_3d_settles_under_gravity(compiled):
    mod = compiled("point_mass_3d")
    m, k, g = 0.5, 200.0, 9.81
    res = mod.Model().simulate(30.0, method="DOP853", rtol=1e-10, atol=1e-12)
    q_end = res.y[3:6, -1]
    assert np.allclose(q_end, [0, 0, -m * g / k], atol=1e-8)


def test_point_mass_3d_axes_are_independent_oscillators(compiled):
    mod = compiled("point_mass_3d")
    m, k, c = 0.5, 200.0, 1.5
    t = np.linspace(0, 5, 501)
    res = mod.Model().simulate(5.0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t)
    wn, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
    x0 = 0.05
    # free response from x0 at rest = x0 * (1 - unit step response)
    exact = x0 * (1 - second_order_step(t, 1.0, wn, zeta))
    assert np.max(np.abs(res.state("spring.q[0]") - exact)) < 1e-9


def test_chain_array_equals_chain_of_scalars(compiled):
    vec = compiled("chain")
    sca = compiled("chain_scalar")
    t = np.linspace(0, 20, 201)
    rv = vec.Model().simulate(20.0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    rs = sca.Model().simulate(20.0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    for i in range(10):
        a = rv.state(f"cell.mass.p[{i}]")
        b = rs.state(f"mass{i + 1}.p")
        assert np.max(np.abs(a - b)) < 1e-9
        assert np.max(np.abs(rv.state(f"cell.spring.q[{i}]") - rs.state(f"spring{i + 1}.q"))) < 1e-9


def _full(name):
    system = derive(load_model(MODELS / f"{name}.py").graph)
    syms = {s.name: s for s in system.state_symbols}
    params = {p.name: p.symbol for p in system.parameters.values()}
    return system, syms, params


def _same(a, b):
    return sp.simplify(sp.sympify(a) - sp.sympify(b)) == 0


def test_derived_equations_mass_spring_damper():
    system, s, p = _full("mass_spring_damper")
    t = sp.Symbol("t", real=True)
    pm, qs = s["p_mass"], s["q_spring"]
    m, k, c, F = p["m"], p["k"], p["c"], p["F"]
    assert _same(system.full_derivatives[pm], F * sp.Heaviside(t, 1) - k * qs - c * pm / m)
    assert _same(system.full_derivatives[qs], pm / m)


def test_derived_equations_dc_motor_combines_geared_inertias():
    system, s, p = _full("dc_motor")
    t = sp.Symbol("t", real=True)
    pL, pr = s["p_armature_L"], s["p_rotor"]
    V, Ra, La, K, Jr, n, Jl, b = (p[k] for k in ("V", "R_a", "L_a", "K_m", "J_rotor", "ratio", "J_load", "b_load"))
    i, w = pL / La, pr / Jr
    assert system.eliminated == ["load"]
    assert _same(system.full_derivatives[pL], V * sp.Heaviside(t, 1) - Ra * i - K * w)
    # reflected inertia: (J_r + J_l / n^2) dw/dt = K i - b w / n^2, and p_rotor = J_r w
    dw = (K * i - b * w / n ** 2) / (Jr + Jl / n ** 2)
    assert _same(system.full_derivatives[pr], Jr * dw)


def test_derived_equations_quarter_car():
    system, s, p = _full("quarter_car")
    qt, pw, qs, pb = s["q_tyre_k"], s["p_wheel"], s["q_susp_k"], s["p_body"]
    vw, vb = pw / p["m_wheel"], pb / p["m_body"]
    t = sp.Symbol("t", real=True)
    h, T = p["bump_height"], p["bump_length"]
    vr = sp.Piecewise((h * sp.pi / T * sp.sin(2 * sp.pi * t / T), t <= T), (0, True))
    f_susp = p["k_susp"] * qs + p["c_susp"] * (vw - vb)
    f_tyre = p["k_tyre"] * qt + p["c_tyre"] * (vr - vw)
    assert _same(system.full_derivatives[qt], vr - vw)
    assert _same(system.full_derivatives[qs], vw - vb)
    assert _same(system.full_derivatives[pb], f_susp)
    assert _same(system.full_derivatives[pw], f_tyre - f_susp)


def test_derived_equations_rr_loop():
    system, s, p = _full("rr_loop")
    t = sp.Symbol("t", real=True)
    q = s["q_cap"]
    V, R1, R2, R3, Cap = (p[k] for k in ("V", "R1", "R2", "R3", "Cap"))
    vb = (V * sp.Heaviside(t, 1) / R1 + q / (Cap * R3)) / (1 / R1 + 1 / R2 + 1 / R3)
    assert _same(system.full_derivatives[q], (vb - q / Cap) / R3)
    assert system.loops and "R1" in system.loops[0]


@pytest.mark.parametrize("name", ["mass_spring_damper", "rlc", "quarter_car", "point_mass_3d", "chain"])
def test_jacobian_matches_finite_differences(compiled, name):
    mod = compiled(name)
    model = mod.Model()
    rng = np.random.default_rng(1)
    x = rng.normal(size=len(model.x0)) * 0.1
    J = model.jac(0.3, x)
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    fd = fd_jacobian(model, x, t=0.3)
    assert np.allclose(J, fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(fd).max()))
