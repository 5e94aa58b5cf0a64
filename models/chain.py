"""A chain of N masses joined by springs and dampers, one end fixed to a wall, pulled at the free end.

Declared as an array of N identical cells (mass, spring, damper, load) evaluated vectorized over the index
set. The cells are coupled by one transformer whose modulus is the numeric incidence matrix D:
the stretch rate of spring i is v_i - v_(i-1) (v_0 = 0 at the wall), i.e. stretch = D v, and the spring
forces act back on the masses as D^T F. Derivation and compile time do not depend on N.

    cell.load (Se) -> cell.v (1) -> cell.mass (I)
    cell.v -> coupling (TF, D) -> cell.stretch (1) -> cell.spring (C), cell.damper (R)
"""

import numpy as np
import scipy.sparse as sps

from bondgraph import C, TF, BondGraph, I, One, R, Se, step


def incidence(N: int) -> sps.csr_matrix:
    """(D v)_i = v_i - v_(i-1), with v_0 = 0 (the wall)."""
    return sps.diags([np.ones(N), -np.ones(N - 1)], [0, -1], shape=(N, N), format="csr")


def build(N=10, m=1.0, k=100.0, c=0.4, F=1.0):
    g = BondGraph("chain")
    m, k, c, F = g.parameters_from(m=m, k=k, c=c, F=F)
    pull = np.zeros(N)
    pull[-1] = 1.0
    at_end = g.parameter("load_pattern", pull)  # which cells feel the load (per-instance parameter)
    with g.array("cell", N):
        g.add(Se("load", effort=F * at_end * step(0)))
        g.add(One("v"))
        g.add(I("mass", mass=m))
        g.add(One("stretch"))
        g.add(C("spring", stiffness=k))
        g.add(R("damper", r=c))
        g.connect("load", "v")
        g.connect("v", "mass")
        g.connect("stretch", "spring")
        g.connect("stretch", "damper")
    g.add(TF("coupling", incidence(N)))
    g.connect("cell.v", "coupling")
    g.connect("coupling", "cell.stretch")
    return g


# Defaults from docs/benchmarks/work_precision.md: the fastest run there within half the bound of 1e-4
# (DOP853 at 1e-5, 2.7e-5).
SCENE = {"t_end": 20.0, "method": "DOP853", "rtol": 1e-5, "atol": 1e-9, "scale_atol": False,
         "accuracy": "every state within 1e-4 of its block's range of the reference "
                     "(docs/benchmarks/work_precision.md)",
         "plot": ["cell.mass.p[0]", "cell.spring.q[0]"]}
