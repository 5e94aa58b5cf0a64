"""A nonlinear algebraic loop (models/rr_loop_cubic.py: R1's effort k f^3 in the loop of three resistors)
solved by Newton inside rhs, against scipy's root finding on the circuit's own equations at random states: its
derivative, its exact Jacobian through the loop (implicit function theorem), its power balance, a run, and a
solve that fails."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from bondgraph.cli import main

from .conftest import MODELS, power_residual

V, k, R2, R3, Cap = 5.0, 5.0e6, 220.0, 470.0, 1e-3


def capacitor_current(q, source=V):
    """The circuit by hand: the node voltage v between R1 and R2 solves source = k i1^3 + v with
    i1 = v / R2 + (v - q / Cap) / R3 (brentq); the capacitor's current is (v - q / Cap) / R3."""
    def kvl(v):
        return source - k * (v / R2 + (v - q / Cap) / R3) ** 3 - v

    v = scipy.optimize.brentq(kvl, -1e3, 1e3, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    return (v - q / Cap) / R3


@pytest.fixture
def model(compiled):
    return compiled("rr_loop_cubic").Model()


def random_states(n=20, seed=3):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.02, 0.02, n), rng.uniform(0.01, 1.0, n)  # capacitor voltages within +-20 V


def test_rhs_matches_root_finding_at_random_states(model, compiled):
    for q, t in zip(*random_states()):
        exact = capacitor_current(q)
        assert model.rhs(t, np.array([q]))[0] == pytest.approx(exact, rel=1e-11, abs=1e-15)  # warm-started
        cold = compiled("rr_loop_cubic").Model()
        assert cold.rhs(t, np.array([q]))[0] == pytest.approx(exact, rel=1e-11, abs=1e-15)  # from zero


def test_jacobian_through_the_loop_is_the_derivative_of_the_root(model):
    for q, t in zip(*random_states(8, seed=5)):
        h = 1e-6
        exact = (capacitor_current(q + h) - capacitor_current(q - h)) / (2 * h)
        assert model.jac(t, np.array([q]))[0, 0] == pytest.approx(exact, rel=1e-6)


def test_power_balance_to_the_loops_tolerance(model):
    for q, t in zip(*random_states(8, seed=9)):
        residual, allowed = power_residual(model, np.array([q]), t)
        assert abs(residual) <= allowed
        p = model.power(t, np.array([q]))
        assert p["dissipated"] > 0


@pytest.mark.parametrize("method", ["RK45", "Radau"])
def test_run_matches_the_hand_written_circuit(model, method):
    t = np.linspace(0.0, 2.0, 41)
    res = model.simulate(t[-1], method=method, rtol=1e-10, atol=1e-13, t_eval=t)
    ref = scipy.integrate.solve_ivp(lambda _, x: [capacitor_current(x[0])], (0.0, t[-1]), [0.0], method="DOP853",
                                    rtol=1e-12, atol=1e-15, t_eval=t)
    assert np.max(np.abs(res.state("cap.q") - ref.y[0])) < 1e-8 * np.max(np.abs(ref.y[0]))
    assert res.state("cap.q")[-1] > 0


def test_a_failed_solve_is_a_rejected_evaluation_naming_the_loop(model):
    model._loop0_last = float("nan")  # a poisoned warm start: Newton cannot converge from it
    dx = model.rhs(0.5, np.array([0.001]))
    assert np.isnan(dx).all()
    failure = model.evaluation_failure()
    assert "nonlinear algebraic loop through R1, R2, R3" in failure and "t = 0.5" in failure, failure
    assert model.rhs(0.5, np.array([0.001]))[0] == pytest.approx(capacitor_current(0.001), rel=1e-11)  # afresh


def test_equations_show_the_residual(capsys):
    assert main(["equations", str(MODELS / "rr_loop_cubic.py")]) == 0
    out = capsys.readouterr().out
    assert "Nonlinear algebraic loop through: R1, R2, R3" in out
    assert "  0 = e_series_mid - e_source + k*((-e_cap + e_series_mid)/R3 + e_series_mid/R2)**3" in out


def ladder():
    """Two cubic resistors in a resistor ladder: a loop that tears into several variables (a vector Newton)."""
    from bondgraph import C, BondGraph, One, R, Se, Zero, step

    g = BondGraph("ladder")
    v, kk, r2, r4, r5, cap = g.parameters_from(V=5.0, k=2.0e6, R2=220.0, R4=330.0, R5=470.0, Cap=1e-3)
    g.add(Se("source", effort=v * step(0)))
    for name in ("s1", "s2", "s3"):
        g.add(One(name))
    g.add(Zero("n1"))
    g.add(Zero("n2"))
    g.add(R("R1", effort=lambda f: kk * f ** 3))
    g.add(R("R2", r=r2))
    g.add(R("R3", effort=lambda f: kk * f ** 3))
    g.add(R("R4", r=r4))
    g.add(R("R5", r=r5))
    g.add(C("cap", compliance=cap))
    g.chain("source", "s1", "n1", "s2", "n2", "s3", "cap")
    for junction, resistor in (("s1", "R1"), ("n1", "R2"), ("s2", "R3"), ("n2", "R4"), ("s3", "R5")):
        g.connect(junction, resistor)
    return g


def ladder_current(q, source=V):
    """By hand: node voltages v1, v2 from Kirchhoff's current law (scipy.optimize.root); the capacitor's current."""
    kk, r2, r4, r5, cap = 2.0e6, 220.0, 330.0, 470.0, 1e-3

    def kcl(v):
        i1, i3 = np.cbrt((source - v[0]) / kk), np.cbrt((v[0] - v[1]) / kk)
        return [i1 - v[0] / r2 - i3, i3 - v[1] / r4 - (v[1] - q / cap) / r5]

    sol = scipy.optimize.root(kcl, [source / 2, source / 4], method="hybr", tol=1e-14)
    assert np.max(np.abs(kcl(sol.x))) < 1e-15  # amperes (the currents are ~1e-2)
    return (sol.x[1] - q / cap) / r5


def test_a_loop_of_several_torn_variables(tmp_path):
    from .conftest import compile_graph

    model = compile_graph(ladder(), tmp_path).Model()
    for q, t in zip(*random_states(6, seed=11)):
        x = np.array([q])
        assert model.rhs(t, x)[0] == pytest.approx(ladder_current(q), rel=1e-9)
        h = 1e-6
        exact = (ladder_current(q + h) - ladder_current(q - h)) / (2 * h)
        assert model.jac(t, x)[0, 0] == pytest.approx(exact, rel=1e-5)
        residual, allowed = power_residual(model, x, t)
        assert abs(residual) <= allowed


SQRT_LOOP = '''
import sympy as sp
from bondgraph import C, BondGraph, One, R, Se, Zero, t


def build(V=5.0, k=30.0, R2=220.0, R3=470.0, Cap=1e-3):
    # R1's effort k sqrt(f) is real for a forward current only: once the cosine source falls below the
    # capacitor's voltage the loop has no real root
    g = BondGraph("sqrt_loop")
    V, k, R2, R3, Cap = g.parameters_from(V=V, k=k, R2=R2, R3=R3, Cap=Cap)
    g.add(Se("source", effort=V * sp.cos(2 * sp.pi * t)))
    g.add(One("series"))
    g.add(R("R1", effort=lambda f: k * sp.sqrt(f)))
    g.add(Zero("mid"))
    g.add(R("R2", r=R2))
    g.add(One("branch"))
    g.add(R("R3", r=R3))
    g.add(C("cap", compliance=Cap))
    g.chain("source", "series", "mid", "branch", "cap")
    g.connect("series", "R1")
    g.connect("mid", "R2")
    g.connect("branch", "R3")
    g.set_initial("cap", -1e-3)
    return g


SCENE = {"t_end": 1.0, "method": "RK45", "rtol": 1e-8, "atol": 1e-12}
'''


def test_a_loop_without_a_root_ends_the_run_in_one_line_naming_it(tmp_path, capsys):
    path = tmp_path / "sqrt_loop.py"
    path.write_text(SQRT_LOOP)
    code = main(["run", str(path), "--no-cache"])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "nonlinear algebraic loop through R1, R2, R3" in lines[0], lines[0]
    when = float(lines[0].split("failed at t = ")[1].split(":")[0])
    assert 0.0 < when < 0.5  # the source's first descent below the capacitor's voltage


def test_equations_json_and_latex_carry_the_residual(capsys):
    import json

    assert main(["equations", str(MODELS / "rr_loop_cubic.py"), "--format", "json"]) == 0
    loops = json.loads(capsys.readouterr().out)["nonlinear_loops"]
    assert [loop["tears"] for loop in loops] == [["e_series_mid"]] and loops[0]["inputs"] == ["e_cap", "e_source"]
    assert loops[0]["residual"][0].startswith("e_series_mid - e_source + k*")
    assert main(["equations", str(MODELS / "rr_loop_cubic.py"), "--format", "latex"]) == 0
    assert "solved by Newton in the module on the root of the residual $0 = " in capsys.readouterr().out


def loop_array(n, cubic=True):
    """The loop of rr_loop_cubic.py (or of rr_loop.py, cubic=False) in an array of n cells, each with its own
    source voltage: one loop per lane."""
    from bondgraph import C, BondGraph, One, R, Se, Zero, step

    g = BondGraph("loop_array")
    kk, r1, r2, r3, cap = g.parameters_from(k=k, R1=100.0, R2=R2, R3=R3, Cap=Cap)
    volts = g.parameter("V", np.linspace(-8.0, 8.0, n))
    with g.array("cell", n):
        g.add(Se("source", effort=volts * step(0)))
        g.add(One("series"))
        g.add(R("R1", effort=lambda f: kk * f ** 3) if cubic else R("R1", r=r1))
        g.add(Zero("mid"))
        g.add(R("R2", r=r2))
        g.add(One("branch"))
        g.add(R("R3", r=r3))
        g.add(C("cap", compliance=cap))
        g.chain("source", "series", "mid", "branch", "cap")
        g.connect("series", "R1")
        g.connect("mid", "R2")
        g.connect("branch", "R3")
    return g


def test_a_loop_in_an_array_is_one_newton_per_lane(tmp_path):
    from .conftest import compile_graph

    n = 7
    model = compile_graph(loop_array(n), tmp_path).Model()
    volts = np.linspace(-8.0, 8.0, n)
    rng = np.random.default_rng(13)
    for _ in range(4):
        q = rng.uniform(-0.02, 0.02, n)
        exact = [capacitor_current(qi, vi) for qi, vi in zip(q, volts)]
        assert np.allclose(model.rhs(0.3, q), exact, rtol=1e-11, atol=1e-15)
        jac = model.jac(0.3, q)
        h = 1e-6
        fd = [(capacitor_current(qi + h, vi) - capacitor_current(qi - h, vi)) / (2 * h) for qi, vi in zip(q, volts)]
        assert np.allclose(jac.diagonal(), fd, rtol=1e-6) and jac.nnz == n  # lanes do not couple
        residual, allowed = power_residual(model, q, 0.3)
        assert abs(residual) <= allowed
    res = model.simulate(1.0, method="Radau", rtol=1e-10, atol=1e-13, t_eval=[1.0])
    for lane, vi in enumerate(volts):
        ref = scipy.integrate.solve_ivp(lambda _, x, vi=vi: [capacitor_current(x[0], vi)], (0.0, 1.0), [0.0],
                                        method="DOP853", rtol=1e-12, atol=1e-15, t_eval=[1.0])
        assert res.y[lane, -1] == pytest.approx(ref.y[0, -1], rel=1e-7, abs=1e-12)


def test_a_linear_loop_in_an_array_is_solved_per_lane(tmp_path, compiled):
    """Refused before (a loop at block level): elementwise, it is the scalar loop's solution in every lane."""
    from .conftest import compile_graph

    n = 5
    model = compile_graph(loop_array(n, cubic=False), tmp_path).Model()
    scalar = compiled("rr_loop")
    q = np.linspace(-0.01, 0.01, n)
    for lane, vi in enumerate(np.linspace(-8.0, 8.0, n)):
        assert model.rhs(0.3, q)[lane] == pytest.approx(scalar.Model(V=vi).rhs(0.3, q[lane:lane + 1])[0], rel=1e-12)


def ladder_array(n):
    """The ladder in an array of n cells, each with its own source voltage: a loop per lane that tears into
    several variables (one vector Newton per lane, all lanes at once)."""
    from bondgraph import C, BondGraph, One, R, Se, Zero, step

    g = BondGraph("ladder_array")
    kk, r2, r4, r5, cap = g.parameters_from(k=2.0e6, R2=220.0, R4=330.0, R5=470.0, Cap=1e-3)
    volts = g.parameter("V", np.linspace(-8.0, 8.0, n))
    with g.array("cell", n):
        g.add(Se("source", effort=volts * step(0)))
        for name in ("s1", "s2", "s3"):
            g.add(One(name))
        g.add(Zero("n1"))
        g.add(Zero("n2"))
        g.add(R("R1", effort=lambda f: kk * f ** 3))
        g.add(R("R2", r=r2))
        g.add(R("R3", effort=lambda f: kk * f ** 3))
        g.add(R("R4", r=r4))
        g.add(R("R5", r=r5))
        g.add(C("cap", compliance=cap))
        g.chain("source", "s1", "n1", "s2", "n2", "s3", "cap")
        for junction, resistor in (("s1", "R1"), ("n1", "R2"), ("s2", "R3"), ("n2", "R4"), ("s3", "R5")):
            g.connect(junction, resistor)
    return g


def test_a_loop_of_several_torn_variables_in_an_array(tmp_path):
    """Refused before (several torn variables over lanes): each lane is the scalar ladder's root, the exact
    Jacobian through the loop (dT/du solved per lane at the root) is diagonal and the root's derivative."""
    from .conftest import compile_graph

    n = 5
    compiled = compile_graph(ladder_array(n), tmp_path)
    assert "_loop0_sensitivity" in (tmp_path / "ladder_array.py").read_text()
    model = compiled.Model()
    volts = np.linspace(-8.0, 8.0, n)
    rng = np.random.default_rng(17)
    for _ in range(3):
        q = rng.uniform(-0.02, 0.02, n)
        exact = [ladder_current(qi, vi) for qi, vi in zip(q, volts)]
        assert np.allclose(model.rhs(0.3, q), exact, rtol=1e-9, atol=1e-15)
        jac = model.jac(0.3, q)
        h = 1e-6
        fd = [(ladder_current(qi + h, vi) - ladder_current(qi - h, vi)) / (2 * h) for qi, vi in zip(q, volts)]
        assert np.allclose(jac.diagonal(), fd, rtol=1e-5) and jac.nnz == n  # lanes do not couple
        residual, allowed = power_residual(model, q, 0.3)
        assert abs(residual) <= allowed


def test_the_newton_tolerance_follows_the_run(model):
    """During a run the Newton solves stop at a thousandth of its rtol; after it, at the module's own."""
    seen = []
    model.simulate(0.01, rtol=1e-5, atol=1e-9, progress=lambda t, t_end: seen.append(model.loop_rtol))
    assert seen and set(seen) == {1e-8} and model.loop_rtol == 1e-12
    model.simulate(0.01, rtol=1e-13, atol=1e-15, progress=lambda t, t_end: seen.append(model.loop_rtol))
    assert seen[-1] == 1e-14 and model.loop_rtol == 1e-12
