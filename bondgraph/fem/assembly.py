"""Hex8 stiffness and mass matrices, vectorized over elements.

Stiffness: K^e = sum over Gauss points of B^T D B det J (isotropic linear elasticity). The rule is 2x2x2 Gauss
(eight points): it integrates the trilinear brick's B^T D B exactly on parallelepiped elements, which is what
the paper's "six points" quadrature must mean (no six-point product rule exists for the brick).
Mass: the consistent matrix from the same shape functions, or its row-sum lumping (diagonal, mass preserving).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from ..language.errors import ParameterError
from .mesh import REFERENCE_NODES, HexMesh

GAUSS = np.array([[a, b, c] for c in (-1, 1) for b in (-1, 1) for a in (-1, 1)], dtype=float) / np.sqrt(3.0)


def shape_functions(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """N (8,) and dN/dxi (8, 3) of the trilinear brick at natural point xi (3,)."""
    r = REFERENCE_NODES
    terms = 1.0 + r * xi[None, :]  # (8, 3)
    N = np.prod(terms, axis=1) / 8.0
    dN = np.empty((8, 3))
    for a in range(3):
        others = [b for b in range(3) if b != a]
        dN[:, a] = r[:, a] * terms[:, others[0]] * terms[:, others[1]] / 8.0
    return N, dN


def elasticity_matrix(E: float, nu: float) -> np.ndarray:
    """Isotropic D (6x6) in Voigt order xx, yy, zz, yz, xz, xy with engineering shear strains."""
    if not (E > 0):
        raise ParameterError(f"Young's modulus E = {E} must be > 0")
    if not (-1.0 < nu < 0.5):
        raise ParameterError(f"Poisson's ratio nu = {nu} must lie in (-1, 0.5)")
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    D = np.zeros((6, 6))
    D[:3, :3] = lam
    D[np.arange(3), np.arange(3)] += 2 * mu
    D[np.arange(3, 6), np.arange(3, 6)] = mu
    return D


def _geometry(mesh: HexMesh, xi: np.ndarray):
    """Shape functions, global derivatives (ne, 8, 3) and det J (ne,) at one natural point."""
    N, dN = shape_functions(xi)
    X = mesh.nodes[mesh.elements]  # (ne, 8, 3)
    J = np.einsum("eai,aj->eij", X, dN)  # dx_i / dxi_j
    det = np.linalg.det(J)
    if np.any(det <= 0):
        bad = int(np.flatnonzero(det <= 0)[0])
        raise ParameterError(f"element {bad} is inverted or degenerate (det J = {det[bad]:.3g})")
    dN_dx = np.einsum("aj,eji->eai", dN, np.linalg.inv(J))
    return N, dN_dx, det


def strain_displacement(dN_dx: np.ndarray) -> np.ndarray:
    """B (ne, 6, 24) from global shape-function derivatives (ne, 8, 3)."""
    ne = dN_dx.shape[0]
    B = np.zeros((ne, 6, 24))
    dx, dy, dz = dN_dx[:, :, 0], dN_dx[:, :, 1], dN_dx[:, :, 2]
    B[:, 0, 0::3], B[:, 1, 1::3], B[:, 2, 2::3] = dx, dy, dz
    B[:, 3, 1::3], B[:, 3, 2::3] = dz, dy
    B[:, 4, 0::3], B[:, 4, 2::3] = dz, dx
    B[:, 5, 0::3], B[:, 5, 1::3] = dy, dx
    return B


def _assemble(mesh: HexMesh, blocks: np.ndarray) -> sps.csr_matrix:
    """Sum element matrices (ne, 24, 24) into the global CSR matrix."""
    dofs = (3 * mesh.elements[:, :, None] + np.arange(3)[None, None, :]).reshape(len(mesh.elements), 24)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    n = mesh.n_dofs
    matrix = sps.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    matrix.sum_duplicates()
    matrix.sort_indices()
    return matrix


def _distinct_shapes(mesh: HexMesh) -> tuple[HexMesh, np.ndarray]:
    """Elements that are translates of each other have equal element matrices: return a mesh of one
    representative per shape and, per element, the index of its representative (a structured box has one)."""
    X = mesh.nodes[mesh.elements]
    rel = X - X[:, :1, :]
    scale = np.abs(rel).max()
    key = np.round(rel.reshape(len(rel), -1) / scale, 12)
    shapes, inverse = np.unique(key, axis=0, return_inverse=True)
    first = np.zeros(len(shapes), dtype=np.int64)
    first[inverse[::-1]] = np.arange(len(inverse))[::-1]
    return HexMesh(mesh.nodes, mesh.elements[first]), inverse.ravel()


def stiffness(mesh: HexMesh, E: float, nu: float) -> sps.csr_matrix:
    """Global stiffness matrix (3 n_nodes square, symmetric)."""
    D = elasticity_matrix(E, nu)
    shapes, which = _distinct_shapes(mesh)
    Ke = np.zeros((len(shapes.elements), 24, 24))
    for xi in GAUSS:
        _, dN_dx, det = _geometry(shapes, xi)
        B = strain_displacement(dN_dx)
        Ke += np.einsum("eki,kl,elj->eij", B, D, B, optimize=True) * det[:, None, None]
    return _assemble(mesh, Ke[which])


def mass(mesh: HexMesh, rho: float, lumped: bool = False) -> sps.csr_matrix:
    """Consistent mass matrix (or its row-sum lumping), 3 n_nodes square."""
    if not (rho > 0):
        raise ParameterError(f"density rho = {rho} must be > 0")
    shapes, which = _distinct_shapes(mesh)
    Me = np.zeros((len(shapes.elements), 8, 8))
    for xi in GAUSS:
        N, _, det = _geometry(shapes, xi)
        Me += rho * det[:, None, None] * np.outer(N, N)[None, :, :]
    # the vector mass matrix is kron(S, I3) for the scalar one S: assemble S, then expand exactly
    nodes = mesh.elements
    rows = np.repeat(nodes, 8, axis=1).ravel()
    cols = np.tile(nodes, (1, 8)).ravel()
    scalar = sps.coo_matrix((Me[which].ravel(), (rows, cols)), shape=(mesh.n_nodes, mesh.n_nodes)).tocsr()
    matrix = sps.kron(scalar, sps.identity(3), format="csr")
    matrix.sort_indices()
    if lumped:
        matrix = sps.diags(np.asarray(matrix.sum(axis=1)).ravel(), format="csr")
    return matrix


def element_strains(mesh: HexMesh, u: np.ndarray) -> np.ndarray:
    """Strains (ne, 8 Gauss points, 6) of the nodal displacement field u (n_dofs,)."""
    ue = u.reshape(-1, 3)[mesh.elements].reshape(len(mesh.elements), 24)
    out = np.empty((len(mesh.elements), len(GAUSS), 6))
    for g, xi in enumerate(GAUSS):
        _, dN_dx, _ = _geometry(mesh, xi)
        out[:, g, :] = np.einsum("eij,ej->ei", strain_displacement(dN_dx), ue)
    return out
