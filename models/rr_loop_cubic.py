"""The resistor loop of rr_loop.py with a nonlinear first resistor: effort = k f^3 (a varistor-like element).

    source (Se) -> 1_in: R1 -> 0_mid: R2 -> 1_branch: R3, cap (C)

With the capacitor in integral causality the three resistors form an algebraic loop, now nonlinear in its
torn variable: the generated module solves it by Newton in every evaluation of rhs, warm-started from the
previous solution, and its exact Jacobian goes through the loop by the implicit function theorem.
"""

from bondgraph import C, BondGraph, One, R, Se, Zero, step


def build(V=5.0, k=5.0e6, R2=220.0, R3=470.0, Cap=1e-3):
    g = BondGraph("rr_loop_cubic")
    V, k, R2, R3, Cap = g.parameters_from(V=V, k=k, R2=R2, R3=R3, Cap=Cap)
    g.add(Se("source", effort=V * step(0)))
    g.add(One("series"))
    g.add(R("R1", effort=lambda f: k * f ** 3))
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
