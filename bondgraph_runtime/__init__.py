"""The bondgraph runtime: what every generated module runs on (numpy and scipy only; it imports nothing of the
compiler). The simulate loop, progress, the RKC, RosenbrockW and AutoRKC integrators, coloured Jacobians, shifted
linear systems, the sidecar loader, and the loader of a module's compiled rhs (ctypes).

>>> from bondgraph_runtime import VERSION, require
>>> require(VERSION.rsplit(".", 1)[0])
"""

import importlib

from .version import VERSION, require

#: Each exported name and the file it lives in, imported on first use (PEP 562): a compile, which reads only
#: the version, the sidecar's digests and the runtime's source, never loads the integrators and scipy.integrate.
_EXPORTS = {
    "AutoRKC": "autorkc", "CompiledRhs": "ckernel", "KernelError": "ckernel", "use_compiled_rhs": "ckernel",
    "ColoredJacobian": "colored", "LaneTerms": "colored",
    "ParameterError": "errors", "SidecarError": "errors", "SimulationError": "errors",
    "RhsGuard": "guard", "ShiftedSystem": "linear", "ModuleLoadError": "loading", "load_module": "loading",
    "CompiledModel": "model", "assemble_blocks": "model", "ProgressBar": "progress", "RKC": "rkc",
    "RosenbrockW": "rosenbrock", "SettingsError": "settings", "check_integration_settings": "settings",
    "load_sidecar": "sidecar", "METHODS": "simulation", "SimulationResult": "simulation", "simulate": "simulation",
    "MODULE_IMPORTS": "source", "SOURCE_FILES": "source", "SwitchedModel": "switched",
}


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value  # looked up once
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = VERSION
__all__ = ["AutoRKC", "ColoredJacobian", "CompiledModel", "CompiledRhs", "KernelError", "use_compiled_rhs", "LaneTerms", "METHODS", "ParameterError", "ProgressBar", "RhsGuard",
           "RKC", "RosenbrockW", "SettingsError", "ShiftedSystem", "SidecarError", "SimulationError", "SimulationResult", "SwitchedModel",
           "VERSION", "ModuleLoadError", "assemble_blocks", "check_integration_settings", "load_module", "load_sidecar",
           "require", "simulate"]
