"""Torricelli tank: a tank of cross-section A draining through an orifice of area a.

    tank (C) <- 0_level -> orifice (R)

The tank stores the volume q (its pressure rho g q / A); the orifice passes the flow a sqrt(2 p / rho) (Bernoulli,
p the pressure at the bottom). The level h = q / A then follows h(t) = (sqrt(h0) - k t)^2 with
k = (a / A) sqrt(g / 2) until the tank is empty at t = sqrt(h0) / k. The run's horizon goes past that instant:
sqrt of the (rounded) negative pressure a step then tries is a failed evaluation that the integrator rejects.
"""

import sympy as sp

from bondgraph import C, BondGraph, R, Zero


def build(A=1.0, a=0.01, rho=1000.0, g=9.81, h0=1.0):
    gr = BondGraph("torricelli_tank")
    volume = A * h0  # the initial state is a number: h0 is structural
    A, a, rho, g = gr.parameters_from(A=A, a=a, rho=rho, g=g)
    gr.add(C("tank", compliance=A / (rho * g)))
    gr.add(Zero("bottom"))
    gr.add(R("orifice", flow=lambda p: a * sp.sqrt(2 * p / rho)))
    gr.connect("bottom", "tank")
    gr.connect("bottom", "orifice")
    gr.set_initial("tank", volume)
    return gr


SCENE = {"t_end": 40.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["tank.q"]}
