"""SCENE["c_kernel"]: the settings a scene runs with on its C kernel, and the checks of a malformed one."""

from __future__ import annotations

import doctest
import shutil

import pytest

from bondgraph.cli import main
from bondgraph.language import scene
from bondgraph.language.scene import scene_settings
from codegen.generator import AUTORKC_RUNTIME_API, RKC_RUNTIME_API, RUNTIME_API, _runtime_api

from .conftest import ROOT

needs_cc = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                              reason="no C compiler on PATH")
QUARTER_CAR = (ROOT / "models" / "quarter_car.py").read_text()


def test_the_module_doctest():
    assert doctest.testmod(scene).failed == 0


def test_the_c_kernels_settings_replace_all_integration_settings():
    own = {"t_end": 2.0, "method": "RosenbrockW", "rtol": 1e-3, "atol": 1e-6, "scale_atol": False,
           "accuracy": "numpy's", "plot": ["a"], "units": {"a": "m"}}
    chosen = {"method": "RKC", "rtol": 1e-2, "atol": 1e-5}
    both = {**own, "c_kernel": chosen}
    assert scene_settings(both, c_kernel=False) == own
    # scale_atol and accuracy are the numpy run's: on the C kernel they take simulate's defaults / say nothing
    assert scene_settings(both, c_kernel=True) == {"t_end": 2.0, "plot": ["a"], "units": {"a": "m"}, **chosen}
    assert scene_settings(own, c_kernel=True) == own  # no c_kernel: the same settings on both
    assert scene_settings(None, c_kernel=True) == {}


def test_a_scene_whose_c_kernel_runs_rkc_asks_for_the_runtime_that_has_it():
    assert _runtime_api(False, False, {"method": "RK45"}) == RUNTIME_API
    assert _runtime_api(False, False, {"method": "RK45", "c_kernel": {"method": "RKC"}}) == RKC_RUNTIME_API
    assert _runtime_api(False, False, {"method": "RKC", "c_kernel": {"method": "AutoRKC"}}) == AUTORKC_RUNTIME_API


def _model(tmp_path, c_kernel: str):
    path = tmp_path / "car.py"
    path.write_text(QUARTER_CAR.replace('SCENE = {"t_end": 3.0,', f'SCENE = {{"c_kernel": {c_kernel}, "t_end": 3.0,'))
    return str(path)


@pytest.mark.parametrize("c_kernel, message", [
    ("'fast'", "SCENE['c_kernel'] must be a dict of integration settings, got str"),
    ('{"method": "RKC", "rtol": 1e-3, "atol": 1e-6, "t_end": 1.0}', "SCENE['c_kernel']: unknown key 't_end' (it "
     "may give method, rtol, atol, max_step, scale_atol, accuracy)"),
    ('{"method": "RKC", "atol": 1e-6}', "SCENE['c_kernel']: gives no 'rtol' (it needs method, rtol, atol)"),
])
def test_a_malformed_c_kernel_is_refused_before_any_compile(tmp_path, capsys, c_kernel, message):
    code = main(["run", _model(tmp_path, c_kernel), "--t-end", "0.1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [f"error: 'car.py': {message}"]


def test_a_bad_value_in_c_kernel_is_refused_on_the_c_kernel_only(tmp_path, capsys):
    model = _model(tmp_path, '{"method": "RKC", "rtol": -1.0, "atol": 1e-6}')
    assert main(["run", model, "--kernel", "c"]) == 2
    assert capsys.readouterr().err.strip() == ("error: SCENE of 'car.py': rtol -1: the relative tolerance must be a "
                                               "finite number > 0")


@needs_cc
def test_run_on_the_c_kernel_takes_the_scenes_c_kernel_settings(tmp_path, capsys):
    model = _model(tmp_path, '{"method": "RK23", "rtol": 1e-6, "atol": 1e-9}')
    assert main(["run", model, "--kernel", "c", "--t-end", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "with RK23 (rhs: C kernel) (rtol=1e-06, atol=1e-09)" in out
    assert "error class: not measured for this scene" in out  # the C kernel's settings claim no accuracy here
    assert main(["run", model, "--t-end", "0.2"]) == 0  # the numpy rhs keeps SCENE's own
    assert "with RK45 (rtol=1e-08, atol=1e-10)" in capsys.readouterr().out
