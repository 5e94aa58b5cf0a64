"""A mass on a moving belt, held by a spring to the wall, with ideal Coulomb friction: the stick-slip limit cycle.

    belt (Sf, v_b) -> 0 (contact) -> 1 (mass): mass (I), spring (C)
                                  -> 1 (slip, switched) -> kinetic (R: mu_k N sign(v_rel))

The friction is a switched 1-junction. While the mass slips, the junction is on: the relative velocity
v_rel = v_b - v drives the kinetic friction mu_k N. It goes off when v_rel reaches zero. Off, it holds v_rel
at zero (stick), so the mass is in derivative causality (p = m v_b) and the friction force is whatever the
spring needs. It turns on again when that force reaches the static limit mu_s N.

Closed form of the cycle (omega^2 = k/m, x_s = mu_s N / k, x_k = mu_k N / k, d = x_s - x_k):
- slip starts at x_s with v = v_b;
- the mass swings about x_k and sticks again at x_k - d, after (pi + 2 atan2(v_b / omega, d)) / omega;
- it then sticks for 2 d / v_b.
"""

from bondgraph import C, I, BondGraph, One, R, Sf, Zero, effort, flow, state
import sympy as sp


def build(m=1.0, k=100.0, v_b=0.1, mu_s=0.6, mu_k=0.4, g=9.81):
    gr = BondGraph("belt_stick_slip")
    m, k, v_b, mu_s, mu_k, g = gr.parameters_from(m=m, k=k, v_b=v_b, mu_s=mu_s, mu_k=mu_k, g=g)
    gr.require(mu_s - mu_k, ">", "static friction mu_s must exceed kinetic friction mu_k")
    gr.require(v_b, ">", "the belt speed v_b must be positive")
    normal = m * g
    gr.add(Sf("belt", flow=v_b))
    gr.add(Zero("contact"))
    gr.add(One("mass velocity"))
    gr.add(I("mass", mass=m))
    gr.add(C("spring", stiffness=k))
    gr.add(One("slip"))
    gr.add(R("kinetic", effort=lambda f: mu_k * normal * sp.sign(f)))
    gr.connect("belt", "contact")
    gr.connect("contact", "mass velocity")
    gr.connect("mass velocity", "mass")
    gr.connect("mass velocity", "spring")
    gr.connect("contact", "slip")
    gr.connect("slip", "kinetic")
    gr.switch("slip", off=flow("contact->slip") <= 0, on=sp.Abs(effort("contact->slip")) >= mu_s * normal)
    gr.output("friction force", effort("contact->slip"))
    gr.output("velocity", state("mass") / m)
    return gr


SCENE = {"t_end": 3.0, "method": "RK45", "rtol": 1e-10, "atol": 1e-12, "plot": ["spring.q", "mass.p"]}
