"""The soft-body component: an FEM block as C-, I- and R-fields on one vector bond, plus gravity.

    block.gravity (Se) -> block.v (1, n_free lanes) -> block.inertia (I: rho M1)
                                                     -> block.stiffness (C: E K1)
                                                     -> block.damping (R: alpha rho M1 + beta E K1, or c I)

K1 and M1 are the matrices for E = 1 and rho = 1, so E, rho, alpha and beta stay run-time parameters while
Poisson's ratio and the mesh are structural. :meth:`SoftBody.attach` bonds any set of nodes to the field
through a selection transformer that picks their x, y, z velocities out of the field's vector bond.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
import sympy as sp

from ..language.elements import TF, C, I, Modulus, One, R, Se
from ..language.errors import ModelError
from ..language.graph import BondGraph
from .assembly import mass, stiffness
from .constraints import DofMap, constrain
from .mesh import HexMesh

#: From this Poisson's ratio on, fully integrated hex8 bricks lock volumetrically enough to matter.
LOCKING_NU = 0.48


class LockingWarning(UserWarning):
    """A nearly incompressible material on hex8 bricks: the answer is too stiff unless the mesh is fine."""


@dataclass
class SoftBody:
    """Handle of a soft body added to a graph: its mesh, free DOFs and the field's junction."""

    name: str
    mesh: HexMesh
    dofmap: DofMap
    junction: str
    K1: sps.csr_matrix
    M1: sps.csr_matrix
    selections: dict = None  # attached junction -> (nodes, [selection matrix symbol per direction])

    def __post_init__(self):
        self.selections = {} if self.selections is None else self.selections

    def displacement(self, junction: str) -> list:
        """x, y, z displacement (lane expressions of the field state) of the nodes attached at ``junction``."""
        from ..language.symbols import MatVec, state

        _, ops = self.selections[junction]
        q = state(f"{self.name}.stiffness")
        return [MatVec(op, q) for op in ops]

    def attach(self, graph: BondGraph, nodes: np.ndarray, name: str) -> str:
        """Add a 1-junction ``name`` (3 components x len(nodes) lanes) carrying the velocities of ``nodes``,
        joined to the field by a selection TF; return the junction's name."""
        nodes = np.asarray(nodes, dtype=np.int64)
        picks = [graph.matrix(f"{name}_select_{axis}", S, symmetric=False)
                 for axis, S in zip("xyz", self.dofmap.selection(self.mesh, nodes))]
        self.selections[name] = (nodes, [p.terms[0][1] for p in picks])
        graph.add(TF(f"{name}.select", Modulus.selection(picks)))
        graph.add(One(name, size=3, lanes=len(nodes)))
        graph.connect(self.junction, f"{name}.select")
        graph.connect(f"{name}.select", name)
        return name

    def node_table(self, nodes: np.ndarray) -> dict[str, np.ndarray]:
        """A table naming the mesh node of each lane of an output over ``nodes`` (column: this body's name)."""
        return {self.name: np.asarray(nodes, dtype=np.int64)}

    def dof_table(self) -> dict[str, np.ndarray]:
        """Node index, reference coordinates and direction (0=x, 1=y, 2=z) of each field state entry."""
        node = self.dofmap.free // 3
        return {"node": node, "x": self.mesh.nodes[node, 0], "y": self.mesh.nodes[node, 1],
                "z": self.mesh.nodes[node, 2], "direction": self.dofmap.free % 3}


def _require(graph: BondGraph, body: str, word: str, value: sp.Expr, relation: str) -> None:
    """A material constant > 0 (or >= 0): a number is checked now; an expression of run-time parameters becomes
    a requirement, checked at compile time and by the generated Model(...) for an overridden value."""
    message = f"soft body '{body}': {word} must be {relation} 0"
    if value.free_symbols:
        graph.require(value, relation, message)
        return
    if not value.is_number or value.has(sp.oo, sp.S.NegativeInfinity, sp.zoo, sp.nan):
        raise ModelError(f"{message} and finite, got {value}")
    if not (value > 0 if relation == ">" else value >= 0):
        raise ModelError(f"{message}, got {value}")


def add_soft_body(graph: BondGraph, name: str, mesh: HexMesh, *, E, rho, nu: float, alpha=0, beta=0,
                  node_damping=0, gravity=(0.0, 0.0, -9.81), fixed_faces=("zmin",), lumped: bool = False
                  ) -> SoftBody:
    """Add an FEM soft body. ``E``, ``rho``, ``alpha``, ``beta``, ``node_damping`` may be parameter symbols;
    ``gravity`` is an acceleration 3-vector (entries may be symbols); ``nu`` and the mesh are structural."""
    E, rho, alpha, beta, c_node = (sp.sympify(v) for v in (E, rho, alpha, beta, node_damping))
    for word, value, relation in (("E (Young's modulus)", E, ">"), ("rho (density)", rho, ">"),
                                  ("alpha (mass-proportional damping)", alpha, ">="),
                                  ("beta (stiffness-proportional damping)", beta, ">="),
                                  ("node_damping", c_node, ">=")):
        _require(graph, name, word, value, relation)
    if not (isinstance(nu, (int, float, np.integer, np.floating)) and -1.0 < nu < 0.5):
        raise ModelError(f"soft body '{name}': Poisson's ratio nu = {nu} must be a number in (-1, 0.5)")
    if nu >= LOCKING_NU:
        # coarse hex8 meshes are far too stiff near nu = 0.5 (tests/test_hard_cases.py measures the sag)
        warnings.warn(f"soft body '{name}': nu = {nu} is nearly incompressible and fully integrated hex8 "
                      f"bricks lock volumetrically (too stiff on coarse meshes); refine the mesh until the "
                      f"answer stops changing, or use nu < {LOCKING_NU}", LockingWarning, stacklevel=2)
    dofmap = constrain(mesh, fixed_faces)
    if dofmap.n_free == 0:
        raise ModelError(f"soft body '{name}': every DOF is fixed")
    K1 = dofmap.reduce(stiffness(mesh, 1.0, nu))
    M1_full = mass(mesh, 1.0, lumped=lumped)
    M1 = dofmap.reduce(M1_full)
    n = dofmap.n_free

    K = graph.matrix(f"{name}_K1", K1, symmetric=True)
    v = f"{name}.v"
    graph.add(One(v, size=1, lanes=n))
    if lumped:
        m1 = graph.parameter(f"{name}_m1", M1.diagonal())
        graph.add(I(f"{name}.inertia", mass=rho * m1, lanes=n))
    else:
        M = graph.matrix(f"{name}_M1", M1, symmetric=True, structure="kron3")
        graph.add(I(f"{name}.inertia", mass=rho * M))
    graph.add(C(f"{name}.stiffness", stiffness=E * K))
    graph.connect(v, f"{name}.inertia")
    graph.connect(v, f"{name}.stiffness")

    damping = []
    if alpha != 0:
        damping.append(alpha * rho * (graph.matrix(f"{name}_M1", M1, symmetric=True) if lumped else M))
    if beta != 0:
        damping.append(beta * E * K)
    if damping or c_node != 0:
        if damping and c_node != 0:
            raise ModelError(f"soft body '{name}': give Rayleigh damping (alpha, beta) or node_damping, not both")
        law = damping[0] if len(damping) == 1 else (damping[0] + damping[1] if damping else c_node)
        graph.add(R(f"{name}.damping", r=law, lanes=n))
        graph.connect(v, f"{name}.damping")

    g_vec = [sp.sympify(a) for a in gravity]
    if any(a != 0 for a in g_vec):
        # nodal gravity loads of the consistent (or lumped) mass: f = rho * M1 (g e_direction) per DOF
        terms = []
        for direction, (axis, g) in enumerate(zip("xyz", g_vec)):
            if g == 0:
                continue
            unit = np.zeros(mesh.n_dofs)
            unit[direction::3] = 1.0
            terms.append(g * graph.parameter(f"{name}_load_{axis}", (M1_full @ unit)[dofmap.free]))
        effort = rho * sp.Add(*terms)
        graph.add(Se(f"{name}.gravity", effort=effort, lanes=n))
        graph.connect(f"{name}.gravity", v)
    body = SoftBody(name, mesh, dofmap, v, K1, M1)
    graph.tables[f"{name}.dofs"] = body.dof_table()
    # the whole mesh, fixed nodes included, so a generated module alone can draw or export it
    graph.tables[f"{name}.nodes"] = {"x": mesh.nodes[:, 0], "y": mesh.nodes[:, 1], "z": mesh.nodes[:, 2]}
    graph.tables[f"{name}.cells"] = {f"n{i}": mesh.elements[:, i] for i in range(mesh.elements.shape[1])}
    return body
