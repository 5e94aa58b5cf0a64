"""The same chain as models/chain.py, built from N separate scalar elements (the general path).

For each i: mass_i (I) on 1-junction v_i; spring_i (C) and damper_i (R) on 1-junction s_i, whose flow is
the stretch rate v_i - v_(i-1) formed by 0-junction z_i (z_1 only sees v_1: the wall does not move).
The load (Se) pulls the last mass.
"""

from bondgraph import C, BondGraph, I, One, R, Se, Zero, step


def build(N=10, m=1.0, k=100.0, c=0.4, F=1.0):
    g = BondGraph("chain_scalar")
    m, k, c, F = g.parameters_from(m=m, k=k, c=c, F=F)
    for i in range(1, N + 1):
        g.add(One(f"v{i}"))
        g.add(I(f"mass{i}", mass=m))
        g.connect(f"v{i}", f"mass{i}")
        g.add(Zero(f"z{i}"))
        g.add(One(f"s{i}"))
        g.add(C(f"spring{i}", stiffness=k))
        g.add(R(f"damper{i}", r=c))
        g.connect(f"v{i}", f"z{i}")
        if i > 1:
            g.connect(f"z{i}", f"v{i - 1}")
        g.connect(f"z{i}", f"s{i}")
        g.connect(f"s{i}", f"spring{i}")
        g.connect(f"s{i}", f"damper{i}")
    g.add(Se("load", effort=F * step(0)))
    g.connect("load", f"v{N}")
    return g


SCENE = {"t_end": 20.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10, "plot": ["mass1.p", "spring1.q"]}
