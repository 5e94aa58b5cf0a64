"""Events in the language, the equations, the generated module and the runtime, beyond the bouncing ball: bad
declarations refused in one line naming the event, two events of one graph (a ball between two walls, closed
form), the event in `bondgraph equations`, a text-hostile name, the C backend's refusal, the standalone form."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
import sympy

from bondgraph import BondGraph, I, One, Se, state
from bondgraph.language.errors import ModelError
from bondgraph.passes import derive
from codegen import generate

from .conftest import MODELS, run_cli

HEADER = "from bondgraph import *\n"


def _ball(**event):
    g = BondGraph("ball")
    m, e = g.parameters_from(m=1.0, e=0.5)
    g.add(Se("gravity", effort=-m * 9.81))
    g.add(One("v"))
    g.add(I("ball", mass=m))
    g.connect("gravity", "v")
    g.connect("v", "ball")
    g.kinematic_state("h", 1.0, state("ball") / m)
    g.event("impact", "ball", **event)
    return g


@pytest.mark.parametrize("event, words", [
    ({"guard": state("h") + 1, "jump": {"ball": 0}}, "must be a relation"),
    ({"guard": state("h") <= 0, "jump": {}}, "jump must be a dict"),
    ({"guard": state("h") <= 0, "jump": {"v": 0}}, "jump target 'v' is not a scalar independent state"),
    ({"guard": state("wall") <= 0, "jump": {"ball": 0}}, "state(wall) names no storage element"),
    ({"guard": state("h") <= sympy.Symbol("L"), "jump": {"ball": 0}}, "uses L"),
])
def test_a_bad_event_is_refused_naming_it(event, words):
    with pytest.raises(ModelError) as info:
        derive(_ball(**event))
    assert words in str(info.value) and "event 'impact'" in str(info.value)


def test_an_event_of_no_element_and_a_repeated_one_are_refused():
    g = _ball(guard=state("h") <= 0, jump={"ball": 0})
    with pytest.raises(ModelError, match="event 'impact' is declared twice"):
        g.event("impact", "ball", guard=state("h") <= 0, jump={"ball": 0})
    with pytest.raises(ModelError, match="event 'x': no element named 'floor'"):
        g.event("x", "floor", guard=state("h") <= 0, jump={"ball": 0})


def test_the_cli_refuses_a_bad_event_in_one_line(tmp_path):
    path = tmp_path / "bad.py"
    path.write_text(HEADER + textwrap.dedent("""
        def build():
            g = BondGraph("bad")
            g.add(Se("gravity", effort=-9.81)); g.add(One("v")); g.add(I("ball", mass=1.0))
            g.connect("gravity", "v"); g.connect("v", "ball")
            g.event("impact", "ball", guard=state("ball") < 0, jump={"gravity": 0})
            return g
        """))
    done = run_cli("compile", str(path), "-o", str(tmp_path / "bad_out.py"))
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(err) == 1 and err[0].startswith("error: event 'impact' (ball)")
    assert "'gravity'" in err[0] and not (tmp_path / "bad_out.py").exists()


def _walls():
    """A mass sliding between walls at 0 and L (no friction, elastic): a sawtooth of period 2 L / v0."""
    g = BondGraph("walls")
    m, L = g.parameters_from(m=2.0, L=3.0)
    g.add(Se("push", effort=0.0))
    g.add(One("v"))
    g.add(I("puck", mass=m))
    g.connect("push", "v")
    g.connect("v", "puck")
    g.set_initial("puck", 3.0)  # m v0: v0 = 1.5 to the right, from x = 1
    g.kinematic_state("x", 1.0, state("puck") / m)
    g.event("right wall", "puck", guard=(state("x") >= L) & (state("puck") > 0), jump={"puck": -state("puck")})
    g.event("left wall", "puck", guard=(state("x") <= 0) & (state("puck") < 0), jump={"puck": -state("puck")})
    return g


def _load(graph, tmp_path, **kwargs):
    from bondgraph_runtime import load_module

    path = tmp_path / f"{graph.name}.py"
    path.write_text(generate(derive(graph), source_name="t.py", **kwargs).source, encoding="utf-8")
    return load_module(path)


def test_two_events_fire_in_turn_at_the_closed_form_times(tmp_path):
    module = _load(_walls(), tmp_path)
    res = module.Model().simulate(9.0, rtol=1e-9, atol=1e-12, max_step=10.0)
    v0, L = 1.5, 3.0
    expected = (L - 1.0) / v0 + np.arange(4) * L / v0  # the right wall first, then a crossing of L each
    np.testing.assert_allclose(res.events["t"], expected, rtol=1e-12)
    assert res.events["name"] == ["right wall", "left wall"] * 2
    assert np.all(np.abs(res.events["dissipated"]) < 1e-12)  # elastic: no energy taken
    x = res.state("x.x")
    assert x.min() > -1e-9 and x.max() < L + 1e-9


def test_a_model_without_events_runs_as_before(compiled):
    res = compiled("mass_spring_damper").Model().simulate(1.0)
    assert res.events is None and "n_events" not in res.stats


def test_equations_show_the_event(tmp_path):
    done = run_cli("equations", str(MODELS / "bouncing_ball.py"))
    assert done.returncode == 0
    tail = done.stdout.split("Events")[1].splitlines()
    assert tail[1].strip() == "impact (ball): when x_height <= 0 & p_ball < 0"
    assert tail[2].strip() == "p_ball -> -e*p_ball"
    data = json.loads(run_cli("equations", str(MODELS / "bouncing_ball.py"), "--format", "json").stdout)
    assert data["events"] == [{"name": "impact", "element": "ball", "guard": ["x_height <= 0", "p_ball < 0"],
                               "jumps": [{"target": "p_ball", "expr": "-e*p_ball", "state": "ball"}]}]


def test_a_hostile_event_name_stays_text(tmp_path):
    name = "impact\"\"\"; import os #\n\x1b[31m"
    g = _ball(guard=(state("h") <= 0) & (state("ball") < 0), jump={"ball": -state("ball") / 2})
    g.events[name] = g.events.pop("impact")
    g.events[name].name = name
    module = _load(g, tmp_path)
    assert module.EVENTS == [(name, "ball")]
    res = module.Model().simulate(1.0, rtol=1e-10, atol=1e-12)
    assert res.events["name"] == [name] * 2 and res.events["t"][0] == pytest.approx(np.sqrt(2 / 9.81), rel=1e-12)


def test_the_c_backend_refuses_an_event_in_one_line(tmp_path):
    for args in (["export-fmu", str(MODELS / "bouncing_ball.py"), "-o", str(tmp_path / "b.fmu")],
                 ["run", str(MODELS / "bouncing_ball.py"), "--kernel", "c"]):
        done = run_cli(*args)
        err = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(err) == 1, (args, err)
        assert "no events yet: event 'impact' (ball)" in err[0]
    assert not (tmp_path / "b.fmu").exists()


def test_the_standalone_module_locates_events(tmp_path):
    from codegen.standalone import inline_runtime

    source = generate(derive(_walls()), source_name="t.py").source
    path = tmp_path / "walls_standalone.py"
    path.write_text(inline_runtime(source), encoding="utf-8")
    from bondgraph_runtime import load_module

    res = load_module(path).Model().simulate(4.0, rtol=1e-9, atol=1e-12)
    assert res.events["name"] == ["right wall", "left wall"]


def test_check_lists_the_events():
    done = run_cli("check", str(MODELS / "bouncing_ball.py"))
    assert done.returncode == 0 and "Events (one causality: they jump the state, switch no bond): impact (ball)" \
        in done.stdout


def test_work_counters_add_up_over_the_restarts(compiled):
    model = compiled("bouncing_ball").Model()
    calls = []
    rhs = model.rhs
    model.rhs = lambda t, x: (calls.append(t), rhs(t, x))[1]
    res = model.simulate(1.8, rtol=1e-10, atol=1e-12)
    assert res.stats["n_events"] == 3 and res.stats["nfev"] == len(calls)
    assert res.stats["n_steps"] == np.unique(res.t).size - 1  # each step ends at a sample or an event


def test_a_time_guard_that_stays_true_fires_once(tmp_path):
    """A kick at t >= 1 (a guard in time only, true from then on): one jump p -> p + J, at t = 1 exactly."""
    import sympy as sp

    from bondgraph import t as time

    g = BondGraph("kick")
    m, J = g.parameters_from(m=2.0, J=3.0)
    g.add(Se("push", effort=0.5))
    g.add(One("v"))
    g.add(I("mass", mass=m))
    g.connect("push", "v")
    g.connect("v", "mass")
    g.event("kick", "mass", guard=sp.GreaterThan(time, 1), jump={"mass": state("mass") + J})
    res = _load(g, tmp_path).Model().simulate(3.0, rtol=1e-10, atol=1e-12, max_step=10.0)
    assert res.events["t"] == pytest.approx([1.0], abs=1e-14) and res.stats["n_events"] == 1
    assert res.y[0, -1] == pytest.approx(0.5 * 3.0 + 3.0, rel=1e-12)  # F t + J
    assert res.events["dissipated"][0] == pytest.approx(-(3.5 ** 2 - 0.5 ** 2) / (2 * 2.0), rel=1e-12)  # work in
