"""Code generation: EquationSystem -> a simulator module on the runtime package (+ sidecar .npz)."""

from __future__ import annotations

from pathlib import Path

from bondgraph.passes import EquationSystem, derive
from bondgraph.language.loader import LoadedModel

from .generator import GeneratedModule, generate
from .ownership import is_generated, module_problem, sidecar_problem
from .standalone import StandaloneError, inline_runtime


def compile_loaded(model: LoadedModel, system: EquationSystem | None = None) -> GeneratedModule:
    """Derive (unless given) and generate the simulator for a loaded model file."""
    system = system or derive(model.graph)
    source_name = f"{model.path.resolve().parent.name}/{model.path.name}"  # the folder's name, never a path
    return generate(system, source_name=source_name, source_bytes=model.source,
                    overrides=model.overrides, structural=model.structural, scene=model.scene,
                    exact_jacobian=bool(model.scene.get("jacobian", True)))


def compile_file(model_path: str | Path, out_dir: str | Path, overrides: dict | None = None):
    """Load a model file (with ``--set``-style overrides), compile it into ``out_dir`` and import the
    generated module: what tests, benchmarks and the paper driver need in one call."""
    from bondgraph.language.loader import load_model
    from bondgraph_runtime import load_module

    model = load_model(model_path, {k: str(v) for k, v in (overrides or {}).items()})
    target = Path(out_dir) / f"{model.stem}.py"
    compile_loaded(model).write(target)
    return load_module(target)


__all__ = ["GeneratedModule", "generate", "compile_loaded", "compile_file", "is_generated", "module_problem",
           "sidecar_problem", "inline_runtime", "StandaloneError"]
