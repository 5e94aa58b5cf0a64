"""Generated modules: golden files, deterministic bytes and the Model contract."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from bondgraph.language.loader import load_model
from codegen import compile_loaded

from .conftest import GENERATED, MODEL_NAMES, MODELS, ROOT


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_golden_generated_files_are_current(name):
    """Regenerating generated/ from models/ gives no diff (run `bondgraph compile` and commit if this fails)."""
    module = compile_loaded(load_model(MODELS / f"{name}.py"))
    assert (GENERATED / f"{name}.py").read_text() == module.source
    npz = GENERATED / f"{name}.npz"
    if module.sidecar:
        assert npz.read_bytes() == module.sidecar_bytes()
    else:
        assert not npz.exists()


def test_same_model_same_bytes_across_hash_seeds(tmp_path):
    outputs = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}.py"
        env = dict(os.environ, PYTHONHASHSEED=seed)
        proc = subprocess.run([sys.executable, "-m", "bondgraph.cli", "compile", str(MODELS / "quarter_car.py"),
                               "-o", str(out)], env=env, capture_output=True, text=True, cwd=ROOT)
        assert proc.returncode == 0, proc.stderr
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1]


def test_model_contract(compiled):
    mod = compiled("mass_spring_damper")
    model = mod.Model(k=50.0)
    assert model.state_names == ["mass.p", "spring.q"]
    x0 = model.x0
    x0[0] = 99.0
    assert model.x0[0] == 0.0  # a fresh copy each access
    assert model.rhs(0.0, model.x0).shape == (2,)
    assert model.jac(0.0, model.x0).shape == (2, 2)
    assert model.energy(np.array([1.0, 0.1])) == pytest.approx(0.5 * 1.0 + 0.5 * 50.0 * 0.01)
    assert set(model.power(0.0, model.x0)) == {"in", "dissipated"}
    result = model.simulate(1.0, t_eval=np.linspace(0, 1, 11))
    assert result.t.shape == (11,) and result.y.shape == (2, 11)
    assert isinstance(result.outputs, dict) and result.stats["nfev"] > 0


@pytest.mark.parametrize("method", ["RK45", "DOP853", "Radau", "BDF", "LSODA"])
def test_every_method_agrees(compiled, method):
    mod = compiled("quarter_car")
    t = np.linspace(0, 3, 31)
    ref = mod.Model().simulate(3.0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t)
    res = mod.Model().simulate(3.0, method=method, rtol=1e-8, atol=1e-10, t_eval=t)
    assert np.max(np.abs(res.y - ref.y)) < 1e-5 * np.max(np.abs(ref.y))
    if method in ("Radau", "BDF"):
        assert res.stats["njev"] > 0  # the exact Jacobian was used


def test_large_system_has_sparse_jacobian(compiled):
    import scipy.sparse as sps

    mod = compiled("chain_scalar", N=40)
    J = mod.Model().jac(0.0, mod.Model().x0)
    assert sps.issparse(J) and J.shape == (80, 80)
    blk = compiled("chain", N=40)
    Jb = blk.Model().jac(0.0, blk.Model().x0)
    assert sps.issparse(Jb)
    assert np.allclose(Jb.toarray()[:40, :40], _perm_free(J.toarray(), 40)[:40, :40])


def _perm_free(J, N):
    """Reorder chain_scalar states (mass_i.p, spring_i.q interleaved) into blocks (all p, then all q)."""
    order = [2 * i for i in range(N)] + [2 * i + 1 for i in range(N)]
    return J[np.ix_(order, order)]
