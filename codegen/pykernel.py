"""The C kernel as a shared library a generated Python module can use for its rhs (bondgraph_runtime/ckernel.py):
the same files as the FMU's kernel (codegen/csources.py) behind the plain interface of templates/bg_python.c."""

from __future__ import annotations

import sys
from importlib import resources

from bondgraph.passes import EquationSystem

from .cbuild import shared_library
from .csources import KernelSources

#: The library's suffix on this platform.
SUFFIX = ".dll" if sys.platform == "win32" else ".so"


def kernel_library(system: EquationSystem, *, source_name: str, source_hash: str,
                   compiler: str | None = None) -> bytes:
    """The bytes of the compiled-rhs library of ``system`` (BuildError when the compiler fails or is missing)."""
    files = dict(KernelSources(system, source_name=source_name, source_hash=source_hash).files)
    for name in ("bg_python.c", "bg_rk45.c", "bg_rkc.c"):
        files[name] = resources.files("codegen").joinpath("templates", name).read_bytes()
    return shared_library(files, "bg_python.c", compiler, "the compiled rhs")
