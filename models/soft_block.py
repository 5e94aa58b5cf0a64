"""The paper's silicone-rubber block as an FEM soft body, bottom face fixed, released under gravity.

0.2 x 0.04 x 0.03 m, 35 x 4 x 3 hex8 bricks (E = 1.75971 MPa, rho = 1148 kg/m^3), its stiffness a C-field,
its mass an I-field (consistent by default, `lumped=True` for the diagonal one), its damping an R-field
alpha * M (mass proportional: every mode decays at the rate alpha / 2). The block starts undeformed and at
rest and settles to the static sag K u = f_gravity. Refine with `--set nx=70 ny=8 nz=6`.

The paper gives no Poisson's ratio: nu = 0.45, nearly incompressible rubber without hex8 locking. alpha =
400 1/s settles the block within the 0.1 s horizon.
"""

from bondgraph import BondGraph
from bondgraph.fem import add_soft_body, box_mesh


def build(nx=35, ny=4, nz=3, E=1.75971e6, rho=1148.0, nu=0.45, alpha=400.0, lumped=False, g_acc=9.81,
          Lx=0.2, Ly=0.04, Lz=0.03):
    g = BondGraph("soft_block")
    E, rho, alpha, g_acc = g.parameters_from(E=E, rho=rho, alpha=alpha, g_acc=g_acc)
    mesh = box_mesh((Lx, Ly, Lz), (nx, ny, nz))
    add_soft_body(g, "block", mesh, E=E, rho=rho, nu=nu, alpha=alpha, gravity=(0, 0, -g_acc),
                  fixed_faces=("zmin",), lumped=lumped)
    return g


# Defaults from docs/benchmarks/work_precision.md: the fastest run there within half the bound of 1e-4
# (DOP853 at 1e-9, 1.9e-5; its cost is set by the block's stiffness, hardly by the tolerance).
SCENE = {"t_end": 0.1, "method": "DOP853", "rtol": 1e-9, "atol": 1e-13, "scale_atol": False,
         "accuracy": "every state within 1e-4 of its block's range of the reference "
                     "(docs/benchmarks/work_precision.md)",
         "plot": ["block.stiffness.q[1619]", "block.inertia.p[1619]"]}
