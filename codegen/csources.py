"""The C kernel's two files: ``bondgraph_model.c`` (templates/model.c.j2: the model's functions, commented by
element) and ``bondgraph_data.h`` (its initial state, per-lane parameter defaults and sparse matrices), from
codegen/ckernel.py's statements. The FMU (codegen/fmu.py) and the Python module's compiled rhs
(codegen/pykernel.py) wrap the same two files."""

from __future__ import annotations

import hashlib

import jinja2
import numpy as np
import scipy.sparse as sps

from bondgraph.language.errors import ModelError
from bondgraph.language.names import c_comment, c_number
from bondgraph.language.version import VERSION
from bondgraph.passes import EquationSystem

from .ckernel import CKernel
from .generator import ModelCode

KERNEL, DATA = "bondgraph_model.c", "bondgraph_data.h"

_ENV = jinja2.Environment(loader=jinja2.PackageLoader("codegen", "templates"), keep_trailing_newline=True,
                          trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined)
_ENV.filters["ctext"] = c_comment


def c_array(kind: str, name: str, values, per_line: int = 8) -> list[str]:
    values = list(values)
    text = [c_number(v) if kind == "double" else str(int(v)) for v in values] or ["0"]
    lines = [f"static const {kind} {name}[{max(len(values), 1)}] = {{"]
    for k in range(0, len(text), per_line):
        lines.append("    " + ", ".join(text[k:k + per_line]) + ",")
    lines.append("};")
    return lines


def picked_columns(matrix) -> np.ndarray | None:
    """Each row's column when every entry is 1 and no row has two (a selection matrix, or its transpose), -1
    for an empty row; None for any other matrix."""
    counts = np.diff(matrix.indptr)
    if counts.max(initial=0) > 1 or not np.all(matrix.data == 1.0):
        return None
    column = np.full(matrix.shape[0], -1, dtype=np.int64)
    column[counts == 1] = matrix.indices[matrix.indptr[:-1][counts == 1]]
    return column


def is_diagonal(matrix) -> bool:
    """Square, with entries on its diagonal only."""
    coo = matrix.tocoo()
    return matrix.shape[0] == matrix.shape[1] and bool(np.all(coo.row == coo.col))


def symmetric_blocks(matrix, tolerance: float = 1e-14):
    """The upper block triangle (BSR, 3 x 3 blocks) of a matrix that is symmetric to round-off (``tolerance``
    times its largest entry) and made of dense 3 x 3 blocks (a vector field's stiffness); None for any other."""
    rows, cols = matrix.shape
    if rows != cols or rows % 3 or matrix.nnz == 0:
        return None
    scale = abs(matrix).max()
    if abs(matrix - matrix.T).max() > tolerance * scale:
        return None
    blocks = sps.bsr_matrix(matrix, blocksize=(3, 3))
    if blocks.data.size > 1.25 * matrix.nnz:  # mostly zeros in its blocks (a diagonal mass): CSR is smaller
        return None
    blocks.sort_indices()
    block_rows = np.repeat(np.arange(rows // 3), np.diff(blocks.indptr))
    keep = blocks.indices >= block_rows  # whole blocks: a diagonal block keeps its lower entries
    indptr = np.concatenate([[0], np.cumsum(np.bincount(block_rows[keep], minlength=rows // 3))])
    return sps.bsr_matrix((blocks.data[keep], blocks.indices[keep], indptr), shape=matrix.shape)


class KernelSources:
    """The C kernel of one model: ``files`` ({name: bytes}) and what wrappers need to know of it."""

    def __init__(self, system: EquationSystem, *, source_name: str, source_hash: str):
        self.s = system
        self.kernel = CKernel(system, ModelCode(system, None))
        self.rhs, self.rhs_locals = self.kernel.rhs().render()
        self.outputs, self.outputs_locals = self.kernel.outputs().render()
        self.atol_scale = self.kernel.atol_scale().lines
        self.output_names = [name for name, _ in self.kernel.scalar_outputs()]
        try:  # every output, fields included, for a compiled rhs's samples; none when C cannot express one
            sampled, self.n_sampled = self.kernel.sampled_outputs()
            self.sampled, self.sampled_locals = sampled.render()
        except ModelError:
            self.sampled, self.n_sampled, self.sampled_locals = [], -1, set()
        self.files = {KERNEL: self._kernel(source_name, source_hash).encode(), DATA: self._data().encode()}

    def _kernel(self, source_name: str, source_hash: str) -> str:
        k = self.kernel
        text = _ENV.get_template("model.c.j2").render(
            digest="@DIGEST@", name=self.s.name, version=VERSION, source_name=source_name,
            source_hash=source_hash, n_states=self.s.n_states,
            parameters=k.scalar_params, lane_parameters=k.lane_params, output_names=self.output_names,
            data_file=DATA, scalar_constants=k.scalar_constants, buffers=sorted(k.buffers.items()),
            parameter_defaults=", ".join(c_number(p.value) for p in k.scalar_params) or "0.0",
            lane_defaults=[name for name, _ in k.lane_parameter_data()],
            parameter_bindings=k.parameter_bindings(), writable_bindings=k.writable_bindings(),
            constraints=k.constraints(),
            constants=k.constants.lines,
            rhs_bindings=self._bindings(self.rhs_locals), output_bindings=self._bindings(self.outputs_locals),
            sampled_bindings=self._bindings(self.sampled_locals),
            rhs=self.rhs, outputs=self.outputs, atol_scale=self.atol_scale, sampled=self.sampled,
            n_sampled=self.n_sampled)
        digest = hashlib.sha256(text.split("\n", 1)[1].encode()).hexdigest()
        return text.replace("@DIGEST@", digest, 1)

    def _bindings(self, local: set[str]) -> list[str]:
        """A function's bindings of parameters, constants, work arrays and states, less the work arrays it keeps
        as locals of a fused loop."""
        k = self.kernel
        return k.parameter_bindings() + k.constant_bindings() + k.work_bindings(local) + k.state_bindings()

    def _data(self) -> str:
        x0 = np.concatenate([b.initial for b in self.s.states])
        lines = [f"/* data of the C kernel of bond graph '{c_comment(self.s.name)}': initial state, per-lane "
                 "parameters, numeric matrices */"]
        lines += c_array("double", "bg_x0", x0)
        for name, values in self.kernel.lane_parameter_data():
            lines += c_array("double", name, values)
        for name, matrix in self.kernel.matrix_data():
            upper = symmetric_blocks(matrix)
            column = picked_columns(matrix)
            if column is not None and 2 * np.count_nonzero(column >= 0) < matrix.shape[0]:
                # mostly empty rows (a selection's transpose): zeros, then the few picked entries written
                rows = np.flatnonzero(column >= 0)
                lines += c_array("int", f"bg_m_{name}_row", rows, 16)
                lines += c_array("int", f"bg_m_{name}_column", column[rows], 16)
                lines.append(f"static const bg_scatter bg_mat_{name} = {{{matrix.shape[0]}, {rows.size}, "
                             f"bg_m_{name}_row, bg_m_{name}_column}};")
                kind = "scatter"
            elif column is not None:
                lines += c_array("int", f"bg_m_{name}_column", column, 16)
                lines.append(f"static const bg_pick bg_mat_{name} = {{{matrix.shape[0]}, bg_m_{name}_column}};")
                kind = "pick"
            elif is_diagonal(matrix):
                lines += c_array("double", f"bg_m_{name}_diagonal", matrix.diagonal())
                lines.append(f"static const bg_diag bg_mat_{name} = {{{matrix.shape[0]}, bg_m_{name}_diagonal}};")
                kind = "diag"
            elif upper is not None:  # half the data of CSR, and one index per 9 entries
                lines += c_array("int", f"bg_m_{name}_indptr", upper.indptr, 16)
                lines += c_array("int", f"bg_m_{name}_indices", upper.indices, 16)
                lines += c_array("double", f"bg_m_{name}_data", upper.data.ravel())
                lines.append(f"static const bg_sym3 bg_mat_{name} = {{{upper.shape[0] // 3}, bg_m_{name}_indptr, "
                             f"bg_m_{name}_indices, bg_m_{name}_data}};")
                kind = "sym3"
            else:
                lines += c_array("int", f"bg_m_{name}_indptr", matrix.indptr, 16)
                lines += c_array("int", f"bg_m_{name}_indices", matrix.indices, 16)
                lines += c_array("double", f"bg_m_{name}_data", matrix.data)
                lines.append(f"static const bg_csr bg_mat_{name} = {{{matrix.shape[0]}, {matrix.shape[1]}, "
                             f"bg_m_{name}_indptr, bg_m_{name}_indices, bg_m_{name}_data}};")
                kind = "csr"
            lines.append(f"static void bg_mv_{name}(const double *x, double *y) {{ bg_{kind}_mv(&bg_mat_{name}, x, y); }}")
        return "\n".join(lines) + "\n"
