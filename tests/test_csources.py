"""The C kernel's matrix formats (codegen/csources.py), chosen per matrix at export: each stands for its matrix
exactly (the C products themselves are checked against the module in test_fmu and test_compiled_rhs)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps

from bondgraph.fem import box_mesh, stiffness
from codegen.csources import is_diagonal, picked_columns, symmetric_blocks


def _stiffness():
    mesh = box_mesh((0.2, 0.04, 0.03), (6, 2, 2))
    return sps.csr_matrix(stiffness(mesh, 1.0, 0.45))


def test_a_symmetric_block_matrix_is_its_upper_block_triangle():
    K = _stiffness()
    upper = symmetric_blocks(K)
    assert upper is not None and upper.blocksize == (3, 3)
    rows = np.repeat(np.arange(K.shape[0] // 3), np.diff(upper.indptr))
    assert np.all(upper.indices >= rows)  # whole blocks on and above the block diagonal
    dense = upper.toarray()
    on_diagonal = np.kron(np.eye(K.shape[0] // 3), np.ones((3, 3)))
    assert np.abs(dense + dense.T - dense * on_diagonal - K.toarray()).max() <= 1e-14 * abs(K).max()


def test_other_matrices_keep_other_formats():
    K = _stiffness()
    skew = K.tolil()
    skew[0, 4] += 1.0
    assert symmetric_blocks(sps.csr_matrix(skew)) is None  # not symmetric
    assert symmetric_blocks(sps.identity(9, format="csr")) is None  # mostly zeros in its blocks
    assert is_diagonal(sps.diags([1.0, 2.0, 3.0]).tocsr()) and not is_diagonal(K)
    select = sps.csr_matrix(([1.0, 1.0], ([0, 1], [4, 2])), shape=(2, 6))
    assert picked_columns(select).tolist() == [4, 2]
    assert picked_columns(sps.csr_matrix(select.T)).tolist() == [-1, -1, 1, -1, 0, -1]
    assert picked_columns(2 * select) is None and picked_columns(K) is None
