"""Resistor network with an algebraic loop: R1 in series with R2 parallel to (R3 + capacitor).

    source (Se) -> 1_in: R1 -> 0_mid: R2 -> 1_branch: R3, cap (C)

With the capacitor in integral causality the three resistors form a linear algebraic loop, which the
compiler solves symbolically.
"""

from bondgraph import C, BondGraph, One, R, Se, Zero, step


def build(V=5.0, R1=100.0, R2=220.0, R3=470.0, Cap=1e-3):
    g = BondGraph("rr_loop")
    V, R1, R2, R3, Cap = g.parameters_from(V=V, R1=R1, R2=R2, R3=R3, Cap=Cap)
    g.add(Se("source", effort=V * step(0)))
    g.add(One("series"))
    g.add(R("R1", r=R1))
    g.add(Zero("mid"))
    g.add(R("R2", r=R2))
    g.add(One("branch"))
    g.add(R("R3", r=R3))
    g.add(C("cap", compliance=Cap))
    g.chain("source", "series", "mid", "branch", "cap")
    g.connect("series", "R1")
    g.connect("mid", "R2")
    g.connect("branch", "R3")
    return g


SCENE = {"t_end": 2.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-12, "plot": ["cap.q"]}
