"""The runtime's own source: its files in the order `compile --standalone` inlines them, and the names they
define at module level (which a user's identifier must not take)."""

import ast
from pathlib import Path

#: The runtime's files in dependency order: each imports only files before it.
SOURCE_FILES = ("version.py", "errors.py", "limits.py", "settings.py", "sidecar.py", "linear.py", "colored.py", "hermite.py",
                "rosenbrock.py", "rkc.py", "autorkc.py",
                "progress.py", "guard.py", "events.py", "simulation.py", "model.py", "switched.py",
                "loading.py")

#: What a generated module imports from the runtime.
MODULE_IMPORTS = ("CompiledModel", "METHODS", "ParameterError", "SidecarError", "SimulationError",
                  "SimulationResult", "assemble_blocks")


def runtime_globals():
    """Every name the runtime's files bind at module level, imported modules included, read off their source
    (importing them would load the integrators and scipy.integrate into every compile)."""
    names = set()
    for file in SOURCE_FILES:
        names.update(_bound(ast.parse((Path(__file__).parent / file).read_text(encoding="utf-8")).body))
    return frozenset(name for name in names if not name.startswith("__"))


def _bound(statements) -> set:
    """The names a block of module-level statements binds (in its if, try, with and for blocks too)."""
    names = set()
    for node in statements:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update(a.asname or a.name.split(".")[0] for a in node.names if a.name != "*")
        elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign, ast.For, ast.With)):
            targets = (node.targets if isinstance(node, ast.Assign) else
                       [i.optional_vars for i in node.items if i.optional_vars] if isinstance(node, ast.With)
                       else [node.target])
            names.update(n.id for target in targets for n in ast.walk(target) if isinstance(n, ast.Name))
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):  # bodies not module level
            for block in ("body", "orelse", "finalbody", "handlers"):
                names |= _bound(getattr(node, block, []))
        if isinstance(node, ast.ExceptHandler) and node.name:
            names.add(node.name)
    return names
