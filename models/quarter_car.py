"""Quarter-car model over a road bump (deviations from static equilibrium, so gravity cancels).

    road (Sf) -> 0_tyre -> 1_wheel: wheel (I)            tyre force: 1_tyre with tyre_k (C), tyre_c (R)
    1_wheel -> 0_susp -> 1_body: body (I)                suspension: 1_susp with susp_k (C), susp_c (R)
"""

import sympy as sp

from bondgraph import C, I, BondGraph, One, R, Sf, Zero, t


def build(m_body=250.0, m_wheel=35.0, k_susp=16000.0, c_susp=1000.0, k_tyre=160000.0, c_tyre=150.0,
          bump_height=0.05, bump_length=0.5):
    g = BondGraph("quarter_car")
    m_body, m_wheel, k_susp, c_susp, k_tyre, c_tyre, h, T = g.parameters_from(
        m_body=m_body, m_wheel=m_wheel, k_susp=k_susp, c_susp=c_susp, k_tyre=k_tyre, c_tyre=c_tyre,
        bump_height=bump_height, bump_length=bump_length)
    # road height h (1 - cos(2 pi t / T)) / 2 for 0 <= t <= T: its vertical velocity
    road_velocity = sp.Piecewise((h * sp.pi / T * sp.sin(2 * sp.pi * t / T), t <= T), (0, True))
    g.add(Sf("road", flow=road_velocity))
    g.add(Zero("tyre_force"))
    g.add(One("tyre_deflection"))
    g.add(C("tyre_k", stiffness=k_tyre))
    g.add(R("tyre_c", r=c_tyre))
    g.add(One("wheel_speed"))
    g.add(I("wheel", mass=m_wheel))
    g.add(Zero("susp_force"))
    g.add(One("susp_deflection"))
    g.add(C("susp_k", stiffness=k_susp))
    g.add(R("susp_c", r=c_susp))
    g.add(One("body_speed"))
    g.add(I("body", mass=m_body))
    g.chain("road", "tyre_force", "wheel_speed", "susp_force", "body_speed", "body")
    g.chain("tyre_force", "tyre_deflection", "tyre_k")
    g.connect("tyre_deflection", "tyre_c")
    g.connect("wheel_speed", "wheel")
    g.chain("susp_force", "susp_deflection", "susp_k")
    g.connect("susp_deflection", "susp_c")
    return g


SCENE = {"t_end": 3.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10,
         "plot": ["body.p", "wheel.p", "susp_k.q", "tyre_k.q"]}
