"""Torricelli tank: a tank of cross-section A draining through an orifice of area a.

    tank (C) <- 0_level -> orifice (R)

The tank stores the volume q (its pressure rho g q / A); the orifice passes the flow a sqrt(2 p / rho) (Bernoulli,
p the pressure at the bottom). The level h = q / A then follows, from h0 = V0 / A, h(t) = (sqrt(h0) - k t)^2 with
k = (a / A) sqrt(g / 2) until the tank is empty at t = sqrt(h0) / k (45.2 s). A run past that instant ends there
(`--t-end 60`): sqrt of the negative pressure a step then tries is a failed evaluation that the integrator
rejects, ever smaller steps follow the level to zero, and the error names the orifice and t.
"""

import sympy as sp

from bondgraph import C, BondGraph, R, Zero


def build(A=1.0, a=0.01, rho=1000.0, g=9.81, V0=1.0):
    gr = BondGraph("torricelli_tank")
    A, a, rho, g = gr.parameters_from(A=A, a=a, rho=rho, g=g)
    gr.add(C("tank", compliance=A / (rho * g)))
    gr.add(Zero("bottom"))
    gr.add(R("orifice", flow=lambda p: a * sp.sqrt(2 * p / rho)))
    gr.connect("bottom", "tank")
    gr.connect("bottom", "orifice")
    gr.set_initial("tank", V0)  # the volume at t = 0 (h0 = V0 / A)
    return gr


SCENE = {"t_end": 40.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["tank.q"]}
