"""A half-wave rectifier: a sine source, an ideal diode and an RC load.

    source (Se, V sin(omega t)) -> 1 (diode, switched) -> 0 (load): cap (C), resistor (R)

The diode is a switched 1-junction. On, it passes the source's voltage to the load, so the capacitor is in
derivative causality (q = C V sin(omega t)). It goes off when its current falls to zero. Off, it carries no
current, and the capacitor discharges through the resistor. It turns on again when the source rises above
the capacitor's voltage.

Closed form, from an on start at t = 0:
- off at omega t = pi - atan(omega R C), then each period later;
- in between, v = V sin(omega t_off) exp(-(t - t_off) / (R C)) until the source meets it again.

While the diode is off nothing in the equations follows the source, so a step can outgrow the time the source
takes to rise above the load: max_step keeps the steps well below that window (a guard is checked at each step's
end and located inside the step where it changed sign).
"""

import sympy as sp

from bondgraph import C, BondGraph, One, R, Se, Zero, effort, flow, t


def build(V=10.0, frequency=50.0, R_load=1000.0, C_load=100e-6):
    g = BondGraph("half_wave_rectifier")
    V, frequency, R_load, C_load = g.parameters_from(V=V, frequency=frequency, R_load=R_load, C_load=C_load)
    g.add(Se("source", effort=V * sp.sin(2 * sp.pi * frequency * t)))
    g.add(One("diode"))
    g.add(Zero("load"))
    g.add(C("cap", compliance=C_load))
    g.add(R("resistor", r=R_load))
    g.chain("source", "diode", "load", "cap")
    g.connect("load", "resistor")
    g.switch("diode", off=flow("diode->load") <= 0, on=effort("source->diode") - effort("diode->load") >= 0,
             initially=True)
    g.output("load voltage", effort("diode->load"))
    g.output("diode current", flow("diode->load"))
    return g


SCENE = {"t_end": 0.1, "method": "RK45", "rtol": 1e-10, "atol": 1e-12, "max_step": 2e-4, "plot": ["load voltage", "diode current"]}
