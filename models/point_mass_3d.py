"""A point mass in 3-D hanging from a fixed point on a 3-D spring-damper, under gravity.

All bonds have size 3: gravity (Se) -> 1 (velocity, a 3-vector) -> mass (I), spring (C), damper (R).
It starts with the spring unstretched and a sideways offset, so it swings while it settles at
q = (0, 0, -m g / k).
"""

from bondgraph import C, I, BondGraph, One, R, Se


def build(m=0.5, k=200.0, c=1.5, g_acc=9.81, x0=0.05, y0=-0.02):
    g = BondGraph("point_mass_3d")
    m, k, c, g_acc = g.parameters_from(m=m, k=k, c=c, g_acc=g_acc)
    g.add(Se("gravity", effort=[0, 0, -m * g_acc]))
    g.add(One("velocity"))
    g.add(I("mass", mass=m, size=3))
    g.add(C("spring", stiffness=k, size=3))
    g.add(R("damper", r=c, size=3))
    g.connect("gravity", "velocity")
    for element in ("mass", "spring", "damper"):
        g.connect("velocity", element)
    g.set_initial("spring", [x0, y0, 0.0])
    return g


SCENE = {"t_end": 5.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-10,
         "plot": ["spring.q[0]", "spring.q[1]", "spring.q[2]"]}
