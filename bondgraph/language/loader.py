"""Load a model file (``build(**params) -> BondGraph``, optional ``SCENE``) and apply ``--set`` overrides."""

from __future__ import annotations

import ast
import importlib.util
import inspect
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import BondGraphError, ModelError, ParameterError
from .graph import BondGraph
from .scene import SceneError, check_scene_kernel


@dataclass
class LoadedModel:
    """A built graph with what was used to build it."""

    path: Path
    graph: BondGraph
    scene: dict[str, Any]
    defaults: dict[str, Any]
    overrides: dict[str, Any]
    source: bytes
    structural: dict[str, Any] = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return self.path.stem


def parse_assignments(items: list[str] | None) -> dict[str, str]:
    """``["m=2", "k=1e3"]`` -> {"m": "2", "k": "1e3"}; a malformed item names itself."""
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"--set '{item}': expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def convert(name: str, text: Any, default: Any) -> Any:
    """Convert a --set value to the type of the parameter's default."""
    if not isinstance(text, str):
        return text
    try:
        if isinstance(default, bool):
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float) or default is None:
            return float(text)
        if isinstance(default, str):
            return text
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        kind = type(default).__name__
        raise ParameterError(f"parameter '{name}' = {text!r} is not a valid {kind}") from None


def _import(path: Path):
    if path.is_dir():
        raise ModelError(f"model file '{path}' is a directory; give a model file (a .py that defines build())")
    if not path.is_file():
        raise ModelError(f"model file '{path}' not found")
    name = f"_bondgraph_model_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ModelError(f"'{path}' is not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    folder = str(path.resolve().parent)
    sys.path.insert(0, folder)  # a model file may import its sibling model files (shared parameters)
    before = set(sys.modules)
    try:
        spec.loader.exec_module(module)
    except BondGraphError:
        raise
    except SyntaxError as exc:
        raise ModelError(f"model file '{path}' line {exc.lineno}: syntax error: {exc.msg}") from None
    except Exception as exc:  # the user's code failed: say where, in one line
        raise ModelError(f"model file '{path}' failed to import: {_where(exc, path)}") from None
    finally:
        sys.modules.pop(name, None)
        if folder in sys.path:
            sys.path.remove(folder)
        for key in set(sys.modules) - before:  # siblings are read afresh on every load, never from a cache
            source = getattr(sys.modules[key], "__file__", None) or ""
            if source and Path(source).resolve().parent == Path(folder):
                del sys.modules[key]
    return module


def _where(exc: BaseException, path: Path) -> str:
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if Path(f.filename).resolve() == path.resolve()]
    line = f" (line {frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{line}"


def load_model(path: str | Path, overrides: dict[str, Any] | None = None) -> LoadedModel:
    """Import ``path``, call ``build`` with its defaults updated by ``overrides``, and return the graph."""
    path = Path(path)
    module = _import(path)
    build = getattr(module, "build", None)
    if not callable(build):
        raise ModelError(f"model file '{path}' defines no build(**params) function")
    signature = inspect.signature(build)
    defaults = {k: p.default for k, p in signature.parameters.items()
                if p.default is not inspect.Parameter.empty}
    overrides = dict(overrides or {})
    for key in overrides:
        if key not in defaults:
            known = ", ".join(defaults) or "none"
            raise ParameterError(f"unknown parameter '{key}' for {path.name} (known: {known})")
    values = {k: convert(k, v, defaults[k]) for k, v in overrides.items()}
    try:
        graph = build(**{**defaults, **values})
    except BondGraphError:
        raise
    except Exception as exc:
        raise ModelError(f"build() of '{path}' failed: {_where(exc, path)}") from None
    if not isinstance(graph, BondGraph):
        raise ModelError(f"build() of '{path}' returned {type(graph).__name__}, not a BondGraph")
    scene = dict(getattr(module, "SCENE", {}) or {})
    try:
        check_scene_kernel(scene)
    except SceneError as exc:
        raise SceneError(f"'{path.name}': {exc}") from None
    graph.scene = scene
    params = {**defaults, **values}
    # a keyword is the run-time parameter of its name or it changes the graph (tests/test_build_keywords.py)
    structural = {k: v for k, v in params.items() if k not in graph.parameters}
    return LoadedModel(path, graph, scene, defaults, values, path.read_bytes(), structural)
