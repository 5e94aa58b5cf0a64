"""Every scene's defaults come from its work-precision table (docs/benchmarks/work_precision.json): SCENE, and
SCENE["c_kernel"] for a section measured on the C kernel, give the method, rtol, atol, its convention and the
step bound of the run the report chooses, by the report's rule as it stands today."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks.work_precision import SCENES, _kernel, _options, choose_default
from bondgraph.language.loader import _import
from bondgraph.language.scene import scene_settings

from .conftest import ROOT

RESULTS = json.loads((ROOT / "docs" / "benchmarks" / "work_precision.json").read_text())


def _scene(name: str) -> dict:
    return _import(ROOT / "models" / f"{name}.py").SCENE  # as `bondgraph run` reads it, siblings and all


@pytest.mark.parametrize("res", RESULTS, ids=[f"{r['scene']}-{_kernel(r)}" for r in RESULTS])
def test_the_scene_runs_with_its_tables_default(res):
    chosen = choose_default(res["runs"], res["headline"], res["bound"])
    assert chosen is not None, "no run of the table is within the bound: the scene's default comes from nowhere"
    assert res["default"] == chosen, "the report's stored default is not the one its rule chooses"
    run = next(r for r in res["runs"] if (r["method"], r["rtol"]) == (chosen["method"], chosen["rtol"]))
    settings = scene_settings(_scene(res["scene"]), c_kernel=_kernel(res) == "c")
    max_step = _options(SCENES[res["scene"]], run["method"]).get("max_step", np.inf)
    assert ((settings["method"], settings["rtol"], settings["atol"], settings.get("scale_atol", True),
             settings.get("max_step", np.inf))
            == (run["method"], run["rtol"], pytest.approx(run["atol"]), run["scale_atol"], max_step))


def test_every_scene_of_the_report_is_in_it():
    measured = {(r["scene"], _kernel(r)) for r in RESULTS}
    expected = {(name, k) for name, s in SCENES.items() for k in ("python", "c") if k == "python" or s.c_methods}
    assert measured == expected
