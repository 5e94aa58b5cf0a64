"""benchmarks/scaling.py's report from its saved figures (docs/benchmarks/scaling.json): the C-kernel section
with its runs, a run not measured or cut short said so, numpy figures taken from a previous run said so."""

from __future__ import annotations

import copy
import json
from pathlib import Path

from benchmarks import scaling

SAVED = json.loads((Path(__file__).resolve().parents[1] / "docs" / "benchmarks" / "scaling.json").read_text())


def test_the_saved_figures_render_with_the_c_kernel_section():
    text = scaling.report(SAVED, "RK45", scaling.WINDOW)
    assert "## Case 1 on the C kernel with the scene's integrator" in text
    for r in SAVED:
        assert f"| {r['mesh']} | 0.1 |" in text
    assert text.index("C kernel") < text.index("## Compile")


def test_runs_not_measured_or_cut_short_are_said_so():
    results = copy.deepcopy(SAVED)
    runs = results[0]["c"]["runs"]
    runs["3"] = {"span_s": 3.0, "not_measured": True}
    runs["0.1"] = dict(runs["0.1"], complete=False, stopped_at=0.05)
    text = scaling.report(results, "RK45", scaling.WINDOW)
    assert f"- {results[0]['mesh']}: the 3 s run on the C kernel was not measured" in text
    assert "stopped by its 300 s budget at t = 0.05 s" in text


def test_numpy_figures_from_a_previous_run_are_said_so():
    results = copy.deepcopy(SAVED)
    for r in results:  # the saved figures may carry the mark already: one mesh's alone
        r.pop("numpy_from_previous", None)
    results[1]["numpy_from_previous"] = True
    text = scaling.report(results, "RK45", scaling.WINDOW)
    assert f"The figures of {results[1]['mesh']} in them are from the previous run" in text
