"""Compile-time specialisation of matrix products (codegen/optimize.py): every form a matrix can take
(diagonals as slices, one entry per row as a gather, anything else as CSR) computes exactly ``A @ x``."""

from __future__ import annotations

import types

import numpy as np
import pytest
import scipy.sparse as sps

from codegen.optimize import band_arrays, gather_arrays, matvec_code


def _product(name, matrix):
    """The generated ``_mv_<name>`` bound to an object holding what the template binds from the sidecar."""
    sidecar = {}
    lines = matvec_code(name, matrix, sidecar)
    holder = types.SimpleNamespace(**{f"_mat_{name}": matrix})
    bands = band_arrays(name, sidecar)
    if bands:
        setattr(holder, f"_band_{name}", {o: sidecar[f"{name}.band{o}"] for o in bands})
    for g in gather_arrays(name, sidecar):
        setattr(holder, f"_gather_{name}_{g}", sidecar[f"{name}.gather.{g}"])
    namespace = {"numpy": np}
    exec("def product(self, x):\n" + "".join(f"    {line}\n" for line in lines), namespace)
    return (lambda x: namespace["product"](holder, x)), "\n".join(lines)


def _selection(n_rows, n_cols, rows, cols, values=None):
    values = np.ones(len(rows)) if values is None else values
    return sps.csr_matrix((values, (rows, cols)), shape=(n_rows, n_cols))


rng = np.random.default_rng(3)
CASES = {
    "selection": (_selection(6, 20, range(6), rng.permutation(20)[:6]), "x[self._gather_S_cols]"),
    "weighted selection": (_selection(6, 20, range(6), rng.permutation(20)[:6], rng.standard_normal(6)),
                           "self._gather_S_values * x[self._gather_S_cols]"),
    "transposed selection": (_selection(20, 6, rng.permutation(20)[:6], range(6)), "y[self._gather_S_rows] ="),
    "diagonal": (sps.diags(rng.standard_normal(20)).tocsr(), "self._band_S[0]"),
    "general": (sps.random(20, 20, density=0.4, random_state=4, format="csr"), "self._mat_S @ x"),
}


@pytest.mark.parametrize("case", CASES)
def test_every_specialised_product_equals_the_sparse_one(case):
    matrix, form = CASES[case]
    product, source = _product("S", matrix)
    assert form in source
    x = rng.standard_normal(matrix.shape[1])
    assert np.array_equal(product(x), matrix @ x)
    z = x + 1e-20j * rng.standard_normal(matrix.shape[1])  # a complex step carries through every form
    assert np.array_equal(product(z).real, matrix @ z.real) and np.array_equal(product(z).imag, matrix @ z.imag)


def test_two_entries_in_a_row_is_not_a_gather():
    matrix = _selection(6, 20, [0, 0, 1, 2, 3, 4, 5], [1, 9, 2, 17, 4, 5, 13])
    product, source = _product("S", matrix)
    assert "_cols" not in source
    x = rng.standard_normal(20)
    assert np.array_equal(product(x), matrix @ x)
