"""Communicating vessels filled at a constant rate: a cylindrical tank and a conical one (apex down), joined at
the bottom by a short wide pipe, so that both hold one level h.

    inflow (Sf) -> 0_bottom: cylinder (C), cone (C)

The cylinder stores A h (pressure rho g q / A, linear); the cone stores c h^3 with c = pi tan^2(half_angle) / 3
(pressure rho g (q / c)^(1/3), nonlinear). The common pressure puts the cone in derivative causality: the
compiler inverts its law (q = c (p / (rho g))^3) and eliminates it. From the level h0 = V0 / A at t = 0, the
level solves A h + c h^3 = A h0 + c h0^3 + Q t.
"""

import sympy as sp

from bondgraph import C, BondGraph, Sf, Zero


def build(A=0.5, half_angle=0.6, rho=1000.0, g=9.81, Q=0.01, V0=0.25):
    gr = BondGraph("vessels")
    A, half_angle, rho, g, Q = gr.parameters_from(A=A, half_angle=half_angle, rho=rho, g=g, Q=Q)
    c = sp.pi * sp.tan(half_angle) ** 2 / 3  # the cone's volume over h^3
    gr.add(Sf("inflow", flow=Q))
    gr.add(Zero("bottom"))
    gr.add(C("cylinder", compliance=A / (rho * g)))
    gr.add(C("cone", effort=lambda q: rho * g * (q / c) ** sp.Rational(1, 3)))
    gr.connect("inflow", "bottom")
    gr.connect("bottom", "cylinder")
    gr.connect("bottom", "cone")
    gr.set_initial("cylinder", V0)  # the cylinder's volume at t = 0 (h0 = V0 / A)
    return gr


SCENE = {"t_end": 100.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["cylinder.q"]}
