"""Two inertias on one 1-junction: the second is in derivative causality and is eliminated.

    push (Se) -> 1 -> first (I), second (I), drag (R)

The compiler combines them: (m1 + m2) dv/dt = F - b v, with p_first = m1 v the only state.
"""

from bondgraph import BondGraph, I, One, R, Se, step


def build(m1=1.0, m2=3.0, b=0.5, F=2.0):
    g = BondGraph("rigid_pair")
    m1, m2, b, F = g.parameters_from(m1=m1, m2=m2, b=b, F=F)
    g.add(Se("push", effort=F * step(0)))
    g.add(One("common"))
    g.add(I("first", mass=m1))
    g.add(I("second", mass=m2))
    g.add(R("drag", r=b))
    g.connect("push", "common")
    for element in ("first", "second", "drag"):
        g.connect("common", element)
    return g


SCENE = {"t_end": 20.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["first.p"]}
