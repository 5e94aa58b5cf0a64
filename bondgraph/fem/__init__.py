"""Finite elements for soft-material fields: structured hex8 meshes, stiffness and mass assembly, Dirichlet
constraints, and the soft-body component that puts them into a bond graph as C-, I- and R-fields.

All numeric work is vectorized over elements with numpy; matrices are scipy.sparse CSR with 3 DOFs per node,
ordered node by node (x, y, z).
"""

from .assembly import element_strains, mass, stiffness
from .component import LockingWarning, SoftBody, add_soft_body
from .constraints import DofMap, constrain
from .mesh import HexMesh, box_mesh

__all__ = ["HexMesh", "box_mesh", "stiffness", "mass", "element_strains", "DofMap", "constrain", "SoftBody",
           "add_soft_body", "LockingWarning"]
