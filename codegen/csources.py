"""The C kernel's two files: ``bondgraph_model.c`` (templates/model.c.j2: the model's functions, commented by
element) and ``bondgraph_data.h`` (its initial state, per-lane parameter defaults and sparse matrices), from
codegen/ckernel.py's statements. The FMU (codegen/fmu.py) and the Python module's compiled rhs
(codegen/pykernel.py) wrap the same two files."""

from __future__ import annotations

import hashlib

import jinja2
import numpy as np

from bondgraph.language.names import c_comment
from bondgraph.language.version import VERSION
from bondgraph.passes import EquationSystem

from .ckernel import CKernel
from .generator import ModelCode

KERNEL, DATA = "bondgraph_model.c", "bondgraph_data.h"

_ENV = jinja2.Environment(loader=jinja2.PackageLoader("codegen", "templates"), keep_trailing_newline=True,
                          trim_blocks=True, lstrip_blocks=True, undefined=jinja2.StrictUndefined)
_ENV.filters["ctext"] = c_comment


def c_double(value: float) -> str:
    """A C double literal (NAN and INFINITY from math.h)."""
    value = float(value)
    if np.isnan(value):
        return "NAN"
    if np.isinf(value):
        return "INFINITY" if value > 0 else "(-INFINITY)"
    return repr(value)


def c_array(kind: str, name: str, values, per_line: int = 8) -> list[str]:
    values = list(values)
    text = [c_double(v) if kind == "double" else str(int(v)) for v in values] or ["0"]
    lines = [f"static const {kind} {name}[{max(len(values), 1)}] = {{"]
    for k in range(0, len(text), per_line):
        lines.append("    " + ", ".join(text[k:k + per_line]) + ",")
    lines.append("};")
    return lines


class KernelSources:
    """The C kernel of one model: ``files`` ({name: bytes}) and what wrappers need to know of it."""

    def __init__(self, system: EquationSystem, *, source_name: str, source_hash: str):
        self.s = system
        self.kernel = CKernel(system, ModelCode(system, None))
        self.rhs = self.kernel.rhs().lines
        self.outputs = self.kernel.outputs().lines
        self.atol_scale = self.kernel.atol_scale().lines
        self.output_names = [name for name, _ in self.kernel.scalar_outputs()]
        self.files = {KERNEL: self._kernel(source_name, source_hash).encode(), DATA: self._data().encode()}

    def _kernel(self, source_name: str, source_hash: str) -> str:
        k = self.kernel
        text = _ENV.get_template("model.c.j2").render(
            digest="@DIGEST@", name=self.s.name, version=VERSION, source_name=source_name,
            source_hash=source_hash, n_states=self.s.n_states,
            parameters=k.scalar_params, lane_parameters=k.lane_params, output_names=self.output_names,
            data_file=DATA, scalar_constants=k.scalar_constants, buffers=sorted(k.buffers.items()),
            parameter_defaults=", ".join(c_double(p.value) for p in k.scalar_params) or "0.0",
            lane_defaults=[name for name, _ in k.lane_parameter_data()],
            parameter_bindings=k.parameter_bindings(), constraints=k.constraints(),
            constants=k.constants.lines,
            bindings=k.parameter_bindings() + k.constant_bindings() + k.work_bindings() + k.state_bindings(),
            rhs=self.rhs, outputs=self.outputs, atol_scale=self.atol_scale)
        digest = hashlib.sha256(text.split("\n", 1)[1].encode()).hexdigest()
        return text.replace("@DIGEST@", digest, 1)

    def _data(self) -> str:
        x0 = np.concatenate([b.initial for b in self.s.states])
        lines = [f"/* data of the C kernel of bond graph '{c_comment(self.s.name)}': initial state, per-lane "
                 "parameters, numeric matrices */"]
        lines += c_array("double", "bg_x0", x0)
        for name, values in self.kernel.lane_parameter_data():
            lines += c_array("double", name, values)
        for name, matrix in self.kernel.matrix_data():
            lines += c_array("int", f"bg_{name}_indptr", matrix.indptr, 16)
            lines += c_array("int", f"bg_{name}_indices", matrix.indices, 16)
            lines += c_array("double", f"bg_{name}_data", matrix.data)
            lines.append(f"static const bg_csr bg_mat_{name} = {{{matrix.shape[0]}, {matrix.shape[1]}, "
                         f"bg_{name}_indptr, bg_{name}_indices, bg_{name}_data}};")
        return "\n".join(lines) + "\n"
