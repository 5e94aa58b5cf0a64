"""benchmarks/speed_target.py's bookkeeping, without timing anything: repeated C-kernel runs merged into one
row, the paper numbers against their bounds, and the goals table rendered from a result's figures."""

from __future__ import annotations

import numpy as np

from benchmarks import speed_target as st
from bondgraph.paper_bounds import BOUNDS
from benchmarks.work_precision import Run

PAPER = {"t_end": 3.0, "compiled_module_reused": False, "first_impact_indentation_mm": 7.699,
         "rest_indentation_mm": 2.393, "rest_contact_force_over_mg": 1.0, "rest_speed_mm_s": 1e-6,
         "lateral_drift_mm": 0.0, "bounce_apexes_m": [0.0656, 0.0574, 0.0528]}


def run(cpu, nfev=100, status="ok"):
    return Run("RKC", 1e-2, status, cpu=cpu, nfev=nfev, y=np.full((1, 2), cpu))


def test_repeats_give_the_median_and_the_spread_and_the_first_samples():
    merged, spread = st.merge_repeats([run(2.5), run(1.4), run(1.6)])
    assert merged.status == "ok" and merged.cpu == 1.6 and spread == (1.4, 2.5)
    assert merged.y[0, 0] == 2.5


def test_repeats_that_differ_or_fail_are_said_so():
    merged, _ = st.merge_repeats([run(1.0), run(1.1, nfev=101)])
    assert merged.status.startswith("failed: repeats differ") and merged.y is None
    merged, _ = st.merge_repeats([run(1.0), run(9.0, status="over budget")])
    assert merged.status == "over budget"


def test_paper_numbers_against_their_bounds():
    checks = {c["name"]: c["status"] for c in st.paper_checks(PAPER)}
    assert set(checks) == set(BOUNDS[1]) and set(checks.values()) == {"within"}
    short = {k: v for k, v in PAPER.items() if not k.startswith("rest_")}
    short.update(first_impact_indentation_mm=8.5, bounce_apexes_m=[0.06], left_out={"rest_*": "still moving"})
    checks = {c["name"]: c["status"] for c in st.paper_checks(short)}
    assert checks["first_impact_indentation_mm"] == "outside" and checks["bounce_apexes_m"] == "outside"
    assert checks["rest_indentation_mm"] == "left out: still moving"


def result(**changes):
    ours = {"side": "ours", "rhs": st.RHS_C, "method": "RKC", "rtol": 0.03, "cpu": 1.5, "cpu_spread": (1.4, 1.7),
            "error_mm": 0.07, "status": "ok"}
    scipy = {"side": "scipy", "rhs": st.RHS_HAND, "method": "RK23", "rtol": 1e-4, "cpu": 36.9, "error_mm": 0.01}
    cvode = {**scipy, "side": "CVODE", "method": "BDF GMRES(30)", "atol": "rtol x typical size", "cpu": 23.3}
    half = [{**ours, "model": "mirrored half", "cpu": 2.3},
            {**ours, "model": "mirrored half", "rhs": st.RHS_NUMPY, "cpu_spread": None, "cpu": 8.3}]
    paper = {"status": "ok", "wall": 20.0, "cpu": 18.0, "numbers": PAPER}
    out = {"window": 1.0, "quick": False, "ours": ours, "baseline": scipy, "cvode": cvode, "cvode_skipped": None,
           "horizon": {"horizon": 3.0, "runs": half},
           "main_job": {"t_end": None, "runs": {"cold": paper, "numpy": {**paper, "wall": 50.0}, "warm": {
               **paper, "numbers": {**PAPER, "compiled_module_reused": True}}}},
           "compile": {"status": "ok", "wall": 6.0, "cpu": 4.5},
           "rhs": {"t": 0.09, "touching": 9, "hand": {"cpu": 1e-4, "ratio": 1.0},
                   "numpy": {"cpu": 2e-4, "ratio": 2.3}, "c": {"cpu": 3e-5, "ratio": 0.3}},
           "block": {"mesh": "70x8x6", "span": 3.0, "scene": {"method": "RKC"}, "numpy_rhs_s": 1e-3,
                     "c_rhs_s": 3e-4, "runs": {"3": {"cpu_s": 127.0, "wall_s": 178.0, "complete": True}}}}
    out.update(changes)
    return out


def test_every_goal_has_a_row_and_its_verdict():
    rows = st.goal_rows(result())
    assert len(rows) == 6
    assert [g["met"] for g in rows] == [True, False, True, True, True, True]  # the half: 2.3 s > 2 s
    assert rows[4]["note"] == "by the generated C kernel"
    text = "\n".join(st.goals_section(result()))
    assert "## Every goal of issue 16, side by side" in text and "(median of 3, 1.40-1.70)" in text
    assert "smoke run" not in text


def test_a_goal_that_could_not_be_measured_is_a_row_that_says_so():
    rows = st.goal_rows(result(horizon=None, compile={"error": "RuntimeError: no"},
                               block={"mesh": "70x8x6", "error": "did not finish within 2100 s"}, quick=True))
    assert rows[1]["met"] is None and "no 3 s horizon" in rows[1]["measured"]
    assert rows[3]["met"] is False and rows[3]["measured"] == "failed: RuntimeError: no"
    assert rows[5]["met"] is False and "did not finish" in rows[5]["measured"]
    assert "smoke run" in "\n".join(st.goals_section(result(quick=True)))


def test_rounds_repeat_each_row_after_every_first_run(monkeypatch):
    calls = []

    def fake(name, *_):
        calls.append(name)
        cpu = {"a": [1.0, 3.0, 2.0], "b": [5.0, 4.0, 6.0]}[name][calls.count(name) - 1]
        return run(cpu, nfev=101 if name == "b" and calls.count(name) == 3 else 100)
    monkeypatch.setattr(st, "simulate_on_kernel", fake)
    rounds = st.Rounds()
    rows = []
    for name in ("a", "b"):
        first = rounds.first(name)
        rows.append(rounds.keep({"method": name, "rtol": 1e-2, "rhs": st.RHS_C, "status": first.status,
                                 "cpu": first.cpu, "error_mm": 0.01}))
    rounds.finish()
    assert calls == ["a", "b", "a", "b", "a", "b"]  # in rounds, not back to back
    assert rows[0]["cpu"] == 2.0 and rows[0]["cpu_spread"] == (1.0, 3.0) and rows[0]["status"] == "ok"
    assert rows[1]["status"].startswith("failed: repeats differ") and rows[1]["error_mm"] != rows[1]["error_mm"]
