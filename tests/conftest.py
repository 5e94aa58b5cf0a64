"""Shared helpers: compile a model file into a temporary folder and import the generated simulator."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
GENERATED = ROOT / "generated"
MODEL_NAMES = sorted(p.stem for p in MODELS.glob("*.py") if p.stem != "__init__")


@pytest.fixture(scope="session", autouse=True)
def compile_cache(tmp_path_factory):
    """The whole suite's compile cache (bondgraph/cache.py) is a temporary folder, never the user's own: set
    in the environment, so the CLI run as a subprocess uses it too."""
    from bondgraph.cache import ENV

    folder = tmp_path_factory.mktemp("compile-cache")
    before = os.environ.get(ENV)
    os.environ[ENV] = str(folder)
    yield folder
    if before is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = before


def compile_to(path: Path, out_dir: Path, **overrides):
    from codegen import compile_file

    return compile_file(path, out_dir, overrides)


@pytest.fixture(scope="session")
def compiled(tmp_path_factory):
    """compiled(name, **overrides) -> generated module (cached per argument set)."""
    base = tmp_path_factory.mktemp("generated")

    @functools.lru_cache(maxsize=None)
    def get(name: str, **overrides):
        tag = "_".join(f"{k}{v}" for k, v in sorted(overrides.items())) or "default"
        out = base / f"{name}-{tag}"
        out.mkdir()
        return compile_to(MODELS / f"{name}.py", out, **overrides)

    return get


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the CLI as a user would (a subprocess), so exit codes and stderr are real."""
    return subprocess.run([sys.executable, "-m", "bondgraph.cli", *args], capture_output=True, text=True,
                          cwd=cwd or ROOT, timeout=300)


def compile_graph(graph, out_dir: Path, name: str | None = None, exact_jacobian: bool = True):
    """Derive, generate and import a BondGraph built in a test."""
    from bondgraph.cli import import_generated
    from bondgraph.passes import derive
    from codegen import generate

    module = generate(derive(graph), source_name="tests", exact_jacobian=exact_jacobian)
    target = out_dir / f"{name or graph.name}.py"
    module.write(target)
    return import_generated(target)


def power_residual(model, x, t=0.1, scale=1.0) -> tuple[float, float]:
    """(dH/dt - (P_in - P_dissipated), allowed error) at state x; dH/dt by Richardson-extrapolated central
    differences along rhs. The allowance is 1e-7 of the powers plus the round-off of differencing H.
    ``scale`` shrinks the difference step (for a state whose path crosses a kink, e.g. stick to slip)."""
    import numpy as np

    dx = model.rhs(t, x)
    h = scale * 1e-3 * (np.linalg.norm(x) + 1e-3) / (np.linalg.norm(dx) + 1e-30)
    if model.energy(x, t) != model.energy(x, t + 1e-3):  # H depends on t too: a step short against its changes
        h = min(h, 1e-6)

    def central(step):  # along the motion, time included (a constrained storage follows a source of time)
        return (model.energy(x + step * dx, t + step) - model.energy(x - step * dx, t - step)) / (2 * step)

    dH = (4 * central(h / 2) - central(h)) / 3
    p = model.power(t, x)
    rounding = 1e3 * np.finfo(float).eps * abs(model.energy(x, t)) / h
    allowed = 1e-7 * (abs(dH) + abs(p["in"]) + abs(p["dissipated"])) + rounding
    return dH - (p["in"] - p["dissipated"]), allowed


def fd_jacobian(model, x, t=0.0, h=1e-6):
    """Central-difference Jacobian of model.rhs at (t, x), column by column."""
    import numpy as np

    return np.column_stack([(model.rhs(t, x + h * e) - model.rhs(t, x - h * e)) / (2 * h)
                            for e in np.eye(len(x))])


# The paper's scene on a coarse 8 x 2 x 2 block, shared by the scene and the Jacobian-structure tests.
COARSE = dict(divisions=(8, 2, 2), k_n=2.0e5, contact_exponent=1.5, c_n=2.0e5, k_m=2.3e4, tau_m=0.01,
              alpha=100.0, mu=0.5, k_t=2e4, eta=1.0)


@pytest.fixture(scope="session")
def coarse(tmp_path_factory):
    """Sphere 0.5 mm above the middle node (x = 0.1, y = 0.02) of an 8 x 2 x 2 block, with friction."""
    from bondgraph.scenes import sphere_on_block

    graph = sphere_on_block("coarse_drop", start=(0.1, 0.02, 0.0505), **COARSE)
    return compile_graph(graph, tmp_path_factory.mktemp("scene"))
