"""The coarse sphere scene (conftest.COARSE: an 8 x 2 x 2 block) compiled once per test session (without
its exact Jacobian, which halves the compile; these tests use explicit methods) into a
temporary folder, with a short SCENE, for the progress, interrupt and export tests."""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

SCENE = {"t_end": 0.02, "max_step": 2e-4, "n_eval": 21}


@functools.lru_cache(maxsize=None)
def coarse_module_path() -> Path:
    """generated coarse_drop.py (+ .npz): the sphere 0.5 mm above the block's middle top node."""
    from bondgraph.passes import derive
    from bondgraph.scenes import sphere_on_block
    from codegen import generate

    from .conftest import COARSE

    graph = sphere_on_block("coarse_drop", start=(0.1, 0.02, 0.0505), **COARSE)
    folder = Path(tempfile.mkdtemp(prefix="bondgraph-coarse-"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    target = folder / "coarse_drop.py"
    generate(derive(graph), source_name="tests", scene=SCENE, exact_jacobian=False).write(target)  # RK45 only
    return target


def coarse_module():
    from bondgraph.cli import import_generated

    return import_generated(coarse_module_path())
