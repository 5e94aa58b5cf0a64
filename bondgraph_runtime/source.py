"""The runtime's own source: its files in the order `compile --standalone` inlines them, and the names they
define at module level (which a user's identifier must not take)."""

import importlib

#: The runtime's files in dependency order: each imports only files before it.
SOURCE_FILES = ("version.py", "errors.py", "limits.py", "settings.py", "sidecar.py", "linear.py", "colored.py", "hermite.py",
                "rosenbrock.py", "rkc.py",
                "progress.py", "guard.py", "events.py", "simulate.py", "model.py", "switched.py",
                "loading.py")

#: What a generated module imports from the runtime.
MODULE_IMPORTS = ("CompiledModel", "METHODS", "ParameterError", "SidecarError", "SimulationError",
                  "SimulationResult", "assemble_blocks")


def runtime_globals():
    """Every name the runtime's files bind at module level, imported modules included."""
    names = set()
    for file in SOURCE_FILES:
        module = importlib.import_module(f"{__package__}.{file[:-3]}")
        names.update(name for name in vars(module) if not name.startswith("__"))
    return frozenset(names)
