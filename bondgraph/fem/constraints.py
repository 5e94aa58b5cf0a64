"""Dirichlet constraints by face name: which DOFs stay free, and the reduced matrices."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

from ..language.errors import ModelError
from .mesh import HexMesh


@dataclass
class DofMap:
    """Free DOFs of a mesh after fixing some nodes: ``free[i]`` is the global DOF of reduced DOF i."""

    n_dofs: int
    free: np.ndarray
    fixed: np.ndarray

    @property
    def n_free(self) -> int:
        return len(self.free)

    def reduced_index(self) -> np.ndarray:
        """Global DOF -> reduced index (-1 for fixed DOFs)."""
        index = -np.ones(self.n_dofs, dtype=np.int64)
        index[self.free] = np.arange(len(self.free))
        return index

    def reduce(self, matrix: sps.spmatrix) -> sps.csr_matrix:
        out = sps.csr_matrix(matrix)[self.free][:, self.free].tocsr()
        out.sort_indices()
        return out

    def expand(self, u_free: np.ndarray) -> np.ndarray:
        """Full DOF vector with zeros at the fixed DOFs (works on (n_free,) or (n_free, n_t))."""
        u = np.zeros((self.n_dofs,) + np.shape(u_free)[1:])
        u[self.free] = u_free
        return u

    def selection(self, mesh: HexMesh, nodes: np.ndarray) -> list[sps.csr_matrix]:
        """For each direction x, y, z: the (len(nodes) x n_free) matrix picking that DOF of each node
        (a zero row where the DOF is fixed)."""
        index = self.reduced_index()
        nodes = np.asarray(nodes)
        out = []
        for direction in range(3):
            cols = index[3 * nodes + direction]
            rows = np.flatnonzero(cols >= 0)
            out.append(sps.csr_matrix((np.ones(len(rows)), (rows, cols[rows])), shape=(len(nodes), len(self.free))))
        return out


def constrain(mesh: HexMesh, fixed_faces=("zmin",)) -> DofMap:
    """Fix the DOFs of the nodes on the named faces: "zmin" fixes all three, "ymax:y" only the y DOF (a
    plane of mirror symmetry: the nodes on it slide in it)."""
    fixed = []
    for spec in fixed_faces:
        face, _, directions = spec.partition(":")
        if face not in mesh.faces:
            raise ModelError(f"unknown face '{face}' in '{spec}' (known: {', '.join(sorted(mesh.faces))})")
        directions = directions or "xyz"
        if not directions or set(directions) - set("xyz") or len(set(directions)) != len(directions):
            raise ModelError(f"fixed face '{spec}': the directions after ':' must be distinct letters of 'xyz'")
        dofs = mesh.dofs_of(mesh.faces[face])
        fixed.append(dofs[:, ["xyz".index(d) for d in directions]].ravel())
    fixed = np.unique(np.concatenate(fixed)) if fixed else np.zeros(0, dtype=np.int64)
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)
    return DofMap(mesh.n_dofs, free, fixed.astype(np.int64))
