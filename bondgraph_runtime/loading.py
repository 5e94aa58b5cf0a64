"""Importing a generated module from its file."""

import importlib.util
import os


class ModuleLoadError(ImportError):
    """The file is not a generated module, or importing it failed; the message says which, in one line."""


def load_module(path, name=None):
    """Import the generated module at ``path`` (under ``name``, default one made from its file name)."""
    path = os.fspath(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name or f"_bondgraph_generated_{stem}", path)
    if spec is None or spec.loader is None:
        raise ModuleLoadError(f"'{path}' is not a Python module")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        raise ModuleLoadError(f"cannot import generated module '{path}': {type(exc).__name__}: {exc}") from None
    if not hasattr(module, "Model"):
        raise ModuleLoadError(f"'{path}' is neither a model file (no build()) nor a generated module (no Model)")
    return module
