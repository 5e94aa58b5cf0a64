"""Structured hexahedral (hex8) meshes of a box."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..language.errors import ModelError

#: Natural coordinates of the 8 nodes of the reference brick, in the usual (VTK) order.
REFERENCE_NODES = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                            [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)


@dataclass
class HexMesh:
    """Node coordinates (n_nodes, 3), element connectivity (n_elements, 8), and named node sets."""

    nodes: np.ndarray
    elements: np.ndarray
    faces: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.nodes)

    def dofs_of(self, nodes: np.ndarray) -> np.ndarray:
        """Global DOF indices (n, 3) of the given nodes: 3 * node + direction."""
        nodes = np.asarray(nodes)
        return 3 * nodes[:, None] + np.arange(3)[None, :]

    def volume(self) -> float:
        lo, hi = self.nodes.min(axis=0), self.nodes.max(axis=0)
        return float(np.prod(hi - lo))


def box_mesh(lengths=(1.0, 1.0, 1.0), divisions=(1, 1, 1), origin=(0.0, 0.0, 0.0)) -> HexMesh:
    """A box [origin, origin + lengths] split into nx x ny x nz bricks; faces xmin, xmax, ..., zmax."""
    if len(divisions) != 3 or any(isinstance(d, bool) or not float(d).is_integer() or d < 1 for d in divisions):
        raise ModelError(f"box_mesh: divisions must be 3 positive integers, got {tuple(divisions)}")
    nx, ny, nz = (int(d) for d in divisions)
    if len(lengths) != 3 or not all(np.isfinite(a) and a > 0 for a in lengths):
        raise ModelError(f"box_mesh: lengths must be 3 finite numbers > 0, got {tuple(lengths)}")
    if not all(np.isfinite(o) for o in origin):
        raise ModelError(f"box_mesh: origin must be finite, got {tuple(origin)}")
    axes = [origin[a] + np.linspace(0.0, lengths[a], n + 1) for a, n in enumerate((nx, ny, nz))]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    nodes = np.column_stack([x.ravel(), y.ravel(), z.ravel()])  # index = i + (nx+1) * (j + (ny+1) * k)

    def index(i, j, k):
        return i + (nx + 1) * (j + (ny + 1) * k)

    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    corners = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
    elements = np.column_stack([index(i + a, j + b, k + c) for a, b, c in corners])
    tol = 1e-9 * max(lengths)
    faces = {}
    for a, axis in enumerate("xyz"):
        faces[f"{axis}min"] = np.flatnonzero(np.abs(nodes[:, a] - axes[a][0]) < tol)
        faces[f"{axis}max"] = np.flatnonzero(np.abs(nodes[:, a] - axes[a][-1]) < tol)
    return HexMesh(nodes, elements.astype(np.int64), faces)
