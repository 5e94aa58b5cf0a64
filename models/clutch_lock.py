"""Two flywheels coupled by a slipping clutch plate that locks at t_lock: the jump that pools their momenta.

    1 (w1): J1 (I)  -> 0 (relative) -> 1 (w2): J2 (I)
                                    -> 1 (slip, switched) -> plate (R, b)

While the clutch slips, the plate's viscous torque b (w1 - w2) drags the two flywheels together. At t_lock the
slip junction goes off: the relative velocity is held at zero, J2 is in derivative causality, and entering that
mode pools the angular momenta. The jump takes J1 J2 / (J1 + J2) (w1 - w2)^2 / 2 from the stored energy; the
total angular momentum is kept through it.
"""

from bondgraph import I, BondGraph, One, R, Zero, flow, t


def build(J1=0.2, J2=0.05, b=0.01, t_lock=0.5, p1=2.0):
    """p1: J1's initial angular momentum (J2 starts at rest)."""
    g = BondGraph("clutch_lock")
    J1, J2, b, t_lock = g.parameters_from(J1=J1, J2=J2, b=b, t_lock=t_lock)
    g.add(One("w1"))
    g.add(I("J1", mass=J1))
    g.add(Zero("relative"))
    g.add(One("w2"))
    g.add(I("J2", mass=J2))
    g.add(One("slip"))
    g.add(R("plate", r=b))
    g.connect("w1", "J1")
    g.connect("w1", "relative")
    g.connect("relative", "w2")
    g.connect("w2", "J2")
    g.connect("relative", "slip")
    g.connect("slip", "plate")
    g.set_initial("J1", p1)
    g.switch("slip", off=t >= t_lock, on=t < 0)  # locks once and stays locked
    g.output("slip velocity", flow("relative->slip"))
    return g


SCENE = {"t_end": 1.0, "method": "RK45", "rtol": 1e-10, "atol": 1e-12, "plot": ["J1.p", "J2.p"]}
