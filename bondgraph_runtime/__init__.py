"""The bondgraph runtime: what every generated module runs on (numpy and scipy only; it imports nothing of the
compiler). The simulate loop, progress, the RKC and RosenbrockW integrators, coloured Jacobians, shifted
linear systems, the sidecar loader, and the loader of a module's compiled rhs (ctypes).

>>> from bondgraph_runtime import VERSION, require
>>> require(VERSION.rsplit(".", 1)[0])
"""

from .ckernel import CompiledRhs, KernelError, use_compiled_rhs
from .colored import ColoredJacobian, LaneTerms
from .errors import ParameterError, SidecarError, SimulationError
from .guard import RhsGuard
from .linear import ShiftedSystem
from .loading import ModuleLoadError, load_module
from .model import CompiledModel, assemble_blocks
from .progress import ProgressBar
from .rkc import RKC
from .rosenbrock import RosenbrockW
from .settings import SettingsError, check_integration_settings
from .sidecar import load_sidecar
from .simulate import METHODS, SimulationResult, simulate
from .source import MODULE_IMPORTS, SOURCE_FILES
from .switched import SwitchedModel
from .version import VERSION, require

__version__ = VERSION
__all__ = ["ColoredJacobian", "CompiledModel", "CompiledRhs", "KernelError", "use_compiled_rhs", "LaneTerms", "METHODS", "ParameterError", "ProgressBar", "RhsGuard",
           "RKC", "RosenbrockW", "SettingsError", "ShiftedSystem", "SidecarError", "SimulationError", "SimulationResult", "SwitchedModel",
           "VERSION", "ModuleLoadError", "assemble_blocks", "check_integration_settings", "load_module", "load_sidecar",
           "require", "simulate"]
