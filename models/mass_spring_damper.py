"""Mass-spring-damper driven by a force step: the classic second-order system.

    force (Se) --> 1 (common velocity) --> mass (I), spring (C), damper (R)

Starts at rest with the spring unstretched; the analytic step response is in the tests.
"""

from bondgraph import C, I, BondGraph, One, R, Se, step


def build(m=1.0, k=100.0, c=0.4, F=1.0):
    g = BondGraph("mass_spring_damper")
    m, k, c, F = g.parameters_from(m=m, k=k, c=c, F=F)
    g.add(Se("force", effort=F * step(0)))
    g.add(One("velocity"))
    g.add(I("mass", mass=m))
    g.add(C("spring", stiffness=k))
    g.add(R("damper", r=c))
    g.connect("force", "velocity")
    for element in ("mass", "spring", "damper"):
        g.connect("velocity", element)
    return g


SCENE = {"t_end": 10.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["spring.q", "mass.p"]}
