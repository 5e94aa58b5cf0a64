"""Series RLC circuit on a 1 V step: the electrical twin of the mass-spring-damper.

    source (Se) --> 1 (loop current) --> resistor (R), inductor (I), capacitor (C)
"""

from bondgraph import C, I, BondGraph, One, R, Se, step


def build(V=1.0, R_ohm=10.0, L=0.1, C_farad=1e-4):
    g = BondGraph("rlc")
    V, R_ohm, L, C_farad = g.parameters_from(V=V, R_ohm=R_ohm, L=L, C_farad=C_farad)
    g.add(Se("source", effort=V * step(0)))
    g.add(One("loop"))
    g.add(R("resistor", r=R_ohm))
    g.add(I("inductor", mass=L))
    g.add(C("capacitor", compliance=C_farad))
    g.connect("source", "loop")
    for element in ("resistor", "inductor", "capacitor"):
        g.connect("loop", element)
    return g


SCENE = {"t_end": 0.1, "method": "RK45", "rtol": 1e-8, "atol": 1e-12, "plot": ["capacitor.q", "inductor.p"]}
