"""Switched junctions (passes/modes.py, bondgraph_runtime/switched.py) against closed forms: belt stick-slip's
limit cycle, a half-wave rectifier's switching times, and the momentum pooling of a clutch that locks. Also the
power balance in every mode, the jump into a mode, and the refusals, each naming its culprit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.optimize

from bondgraph import C, I, BondGraph, BondGraphError, CausalityError, ModelError, One, R, Se, Zero, state, t
from bondgraph.passes import derive
from bondgraph.passes.modes import ModeConflictWarning
from bondgraph_runtime import SimulationError

from .conftest import compile_graph, power_residual, run_cli


def belt_cycle(m=1.0, k=100.0, v_b=0.1, mu_s=0.6, mu_k=0.4, g=9.81):
    """(slip time, stick time, where slip starts, where it sticks) of the stick-slip limit cycle."""
    w, normal = math.sqrt(k / m), m * g
    x_s, x_k = mu_s * normal / k, mu_k * normal / k
    d = x_s - x_k
    return (math.pi + 2 * math.atan2(v_b / w, d)) / w, 2 * d / v_b, x_s, x_k - d


def test_belt_stick_slip_limit_cycle(compiled):
    model = compiled("belt_stick_slip").Model()
    res = model.simulate(3.0, rtol=1e-10, atol=1e-12)
    slip, stick, x_slip, x_stick = belt_cycle()
    names, times = res.events["name"], res.events["t"]
    assert names[:4] == ["slip off", "slip on", "slip off", "slip on"] and set(res.events["element"]) == {"slip"}
    on = times[[k for k, n in enumerate(names) if n == "slip on"]]
    off = times[[k for k, n in enumerate(names) if n == "slip off"]]
    np.testing.assert_allclose(off[1:] - on[:off.size - 1], slip, rtol=1e-7)  # each slip phase
    np.testing.assert_allclose(on[1:] - off[1:on.size], stick, rtol=1e-7)  # each stick after the first
    at = {tk: int(np.flatnonzero(res.t == tk)[-1]) for tk in times}  # the sample just after each event
    q = res.state("spring.q")
    np.testing.assert_allclose(q[[at[tk] for tk in on]], x_slip, rtol=1e-7)
    np.testing.assert_allclose(q[[at[tk] for tk in off[1:]]], x_stick, rtol=1e-6)
    # while sticking the mass moves with the belt; the friction needed stays inside the static limit
    stuck = res.state("slip.on") == 0
    np.testing.assert_allclose(res.outputs["velocity"][stuck], 0.1, rtol=1e-12)
    assert np.all(np.abs(res.outputs["friction force"][stuck]) <= 0.6 * 9.81 * (1 + 1e-9))
    # the mass reaches the belt's speed at each sticking, so the jumps take (next to) nothing
    assert np.max(np.abs(res.events["dissipated"])) < 1e-12


def test_half_wave_rectifier_switching_times(compiled):
    V, f, R_load, C_load = 10.0, 50.0, 1000.0, 100e-6
    w, rc, period = 2 * math.pi * f, R_load * C_load, 1 / f
    model = compiled("half_wave_rectifier").Model()
    res = model.simulate(0.1, rtol=1e-10, atol=1e-12, max_step=2e-4)
    t_off = (math.pi - math.atan(w * rc)) / w
    v_off = V * math.sin(w * t_off)
    t_on = scipy.optimize.brentq(lambda s: V * math.sin(w * s) - v_off * math.exp(-(s - t_off) / rc),
                                 t_off + period / 4, t_off + period, xtol=1e-16)
    names, times = res.events["name"], res.events["t"]
    assert names == ["diode off", "diode on"] * 4 + ["diode off"]
    np.testing.assert_allclose(times[0::2], t_off + period * np.arange(5), rtol=0, atol=1e-12)
    np.testing.assert_allclose(times[1::2], t_on + period * np.arange(4), rtol=0, atol=1e-11)
    # off: the load discharges through the resistor; on: it follows the source
    off = (res.t > times[0]) & (res.t < times[1])
    np.testing.assert_allclose(res.outputs["load voltage"][off],
                               v_off * np.exp(-(res.t[off] - t_off) / rc), rtol=1e-8)
    on = (res.t > times[1]) & (res.t < times[2])
    np.testing.assert_allclose(res.outputs["load voltage"][on], V * np.sin(w * res.t[on]), rtol=1e-12)
    assert np.all(res.outputs["diode current"][on] >= -1e-9)
    assert abs(res.stats["event_dissipated"]) < 1e-12  # the source meets the load: no jump of charge


def test_clutch_lock_pools_the_momenta_and_takes_the_closed_form_loss(compiled):
    J1, J2, b, t_lock, p0 = 0.2, 0.05, 0.01, 0.5, 2.0
    model = compiled("clutch_lock").Model()
    res = model.simulate(1.0, rtol=1e-10, atol=1e-12)
    assert res.events["name"] == ["slip off"] and res.events["t"][0] == pytest.approx(t_lock, rel=1e-12)
    slip = p0 / J1 * math.exp(-b * (1 / J1 + 1 / J2) * t_lock)  # relative speed just before the lock
    assert res.events["dissipated"][0] == pytest.approx(J1 * J2 / (J1 + J2) * slip ** 2 / 2, rel=1e-8)
    p1, p2 = res.state("J1.p")[-1], res.state("J2.p")[-1]
    assert p1 + p2 == pytest.approx(p0, rel=1e-12)  # the lock keeps the angular momentum
    assert p1 / J1 == pytest.approx(p0 / (J1 + J2), rel=1e-12) and p2 / J2 == pytest.approx(p1 / J1, rel=1e-12)


@pytest.mark.parametrize("name, states", [
    ("belt_stick_slip", [[0.05, 0.02, 1.0], [0.1, 0.03, 0.0]]),
    ("half_wave_rectifier", [[3e-4, 1.0], [5e-4, 0.0]]),
    ("clutch_lock", [[1.0, 0.1, 1.0], [1.6, 0.4, 0.0]]),
])
def test_power_balance_in_every_mode(compiled, name, states):
    """dH/dt along rhs (t included: a constrained storage follows its source) equals P_in - P_dissipated."""
    model = compiled(name).Model()
    for x in map(np.array, states):
        x = model.consistent(0.0013, x)  # a state that meets its mode's constraints
        residual, allowed = power_residual(model, x, 0.0013)
        assert abs(residual) <= allowed, model.mode_names[model.mode(x)]


def test_equations_show_every_mode_its_guards_and_its_jump(tmp_path):
    out = run_cli("equations", "models/clutch_lock.py")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "Switched junctions: slip (1-junction, initially on)" in text
    assert "Mode 0: slip off" in text and "Mode 1: slip on (initial)" in text
    assert "Derivative causality eliminated: J2" in text
    assert "slip turns off: t >= t_lock" in text
    assert "p_J1 -> J1*(p_J1 + p_J2)/(J1 + J2)" in text
    latex = run_cli("equations", "models/clutch_lock.py", "--format", "latex")
    assert latex.returncode == 0 and r"\paragraph{Mode 0: slip off.}" in latex.stdout
    data = json.loads(run_cli("equations", "models/clutch_lock.py", "--format", "json").stdout)
    assert [m["name"] for m in data["modes"]] == ["slip off", "slip on"]
    assert data["modes"][0]["eliminated"] == ["J2"] and data["switches"][0]["off"] == "t >= t_lock"
    check = run_cli("check", "models/belt_stick_slip.py")
    assert check.returncode == 0 and "mode 0 (slip off): derivative causality for mass" in check.stdout


def clash(initially: bool) -> BondGraph:
    """On, the switch joins a second effort source to the 0-junction of the first: that mode cannot be."""
    g = BondGraph("clash")
    g.add(Se("a", effort=1.0))
    g.add(Se("b", effort=2.0))
    g.add(Zero("z"))
    g.add(C("c", compliance=1.0))
    g.add(R("r", r=1.0))
    g.add(One("j"))
    g.chain("a", "z", "c")
    g.connect("z", "r")
    g.chain("z", "j", "b")
    g.switch("j", on=t >= 0.5, off=t >= 2, initially=initially)
    return g


def test_a_mode_whose_causality_conflicts_is_named_and_stops_a_run_that_enters_it(tmp_path):
    with pytest.warns(ModeConflictWarning, match=r"^mode 'j on' has a causal conflict, so a run that enters it"):
        model = compile_graph(clash(False), tmp_path).Model()
    with pytest.raises(SimulationError, match=r"^mode 'j on' cannot be entered: .* \(at t = 0\.5\)$"):
        model.simulate(1.0)
    with pytest.raises(CausalityError, match=r"^mode 'j on' \(the initial mode\): ") as info:
        derive(clash(True))
    assert "\n" not in str(info.value)


def test_refusals_name_the_switch():
    g = BondGraph("bad")
    g.add(Se("s", effort=1.0))
    g.add(One("j"))
    g.add(R("r", r=1.0))
    g.chain("s", "j", "r")
    with pytest.raises(ModelError, match=r"switch 'r': R 'r' is not a 0- or 1-junction"):
        g.switch("r", on=t >= 1, off=t >= 2)
    with pytest.raises(ModelError, match=r"switch 'j': its on guard must be a relation"):
        g.switch("j", on=t + 1, off=t >= 2)
    with pytest.raises(ModelError, match=r"switch: no element named 'nowhere'"):
        g.switch("nowhere", on=t >= 1, off=t >= 2)
    g.switch("j", on=t >= 1, off=t >= 2)
    with pytest.raises(ModelError, match=r"switch 'j' is declared twice"):
        g.switch("j", on=t >= 1, off=t >= 2)


def test_the_c_backend_refuses_a_switched_model(tmp_path):
    out = run_cli("export-fmu", "models/clutch_lock.py", "-o", str(tmp_path / "c.fmu"))
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("error: the C backend has no switched junctions yet: "
                                                          "switch 'slip'")


def test_the_ball_comes_to_rest_at_its_first_impact_slower_than_v_rest(compiled):
    """bouncing_ball_rest.py: the impact event (restitution) and the floor's switch (rest) together."""
    m, g, h0, e, v_rest = 0.5, 9.81, 1.0, 0.8, 0.5
    t1, v0 = math.sqrt(2 * h0 / g), math.sqrt(2 * g * h0)
    last = next(k for k in range(100) if e ** k * v0 < v_rest)  # the impact that ends in rest
    times = t1 + np.concatenate([[0.0], np.cumsum(2 * e ** np.arange(1, last + 1) * t1)])
    model = compiled("bouncing_ball_rest").Model()
    res = model.simulate(4.0, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert res.events["name"] == ["impact"] * last + ["floor off"]
    np.testing.assert_allclose(res.events["t"], times, rtol=0, atol=1e-12)
    # entering rest takes the last kinetic energy; the floor then carries the weight
    assert res.events["dissipated"][-1] == pytest.approx(m * (e ** last * v0) ** 2 / 2, rel=1e-9)
    rest = res.state("floor.on") == 0
    np.testing.assert_allclose(res.outputs["floor force"][rest], m * g, rtol=1e-12)
    assert np.all(res.state("ball.p")[rest] == 0) and np.max(np.abs(res.state("height.x")[rest])) < 1e-12


def brakes(tmp_path, **switch):
    """Two masses, each braked by its own switched damper from t = 0.3 (the review's case)."""
    g = BondGraph("two brakes")
    for s in ("A", "B"):
        g.add(One(f"m{s}"))
        g.add(I(f"M{s}", mass=1.0))
        g.add(One(f"sw{s}"))
        g.add(R(f"R{s}", r=1.0))
        g.connect(f"m{s}", f"M{s}")
        g.connect(f"m{s}", f"sw{s}")
        g.connect(f"sw{s}", f"R{s}")
        g.set_initial(f"M{s}", 1.0)
        g.switch(f"sw{s}", **switch)
    return g


def test_two_switches_whose_guards_rise_at_one_instant_both_flip(tmp_path):
    model = compile_graph(brakes(tmp_path, off=t >= 0.3, on=t < 0), tmp_path).Model()
    res = model.simulate(1.0, rtol=1e-10, atol=1e-12)
    assert sorted(res.events["name"]) == ["swA off", "swB off"]
    np.testing.assert_allclose(res.events["t"], 0.3, rtol=1e-12)
    assert model.mode_names[model.mode(res.y[:, -1])] == "swA off, swB off"


def test_a_guard_that_holds_at_the_start_flips_its_switch_there(compiled, tmp_path):
    model = compiled("clutch_lock").Model(t_lock=0.0)
    x0 = model.x0
    assert model.mode_names[model.mode(x0)] == "slip off"
    assert x0[0] + x0[1] == pytest.approx(2.0) and x0[0] / 0.2 == pytest.approx(x0[1] / 0.05)
    # a given x0 is made consistent with its mode too: locked, the two flywheels turn together
    locked = compiled("clutch_lock").Model(t_lock=0.0)
    res = locked.simulate(0.2, x0=[2.0, 0.0, 0.0], rtol=1e-10, atol=1e-12)
    assert res.y[0, 0] / 0.2 == pytest.approx(res.y[1, 0] / 0.05, rel=1e-12)


def test_deriving_a_switched_graph_twice_gives_the_same_module(tmp_path):
    from codegen import generate

    g = brakes(tmp_path, off=t >= 0.3, on=t < 0)
    assert generate(derive(g), source_name="g").source == generate(derive(g), source_name="g").source


def test_a_guard_naming_no_storage_element_is_refused_at_compile_time():
    g = brakes(None, off=t >= 0.3, on=t < 0)
    g.switches["swB"].on = state("RB") > 0
    with pytest.raises(BondGraphError,
                       match=r"^mode 'swA (on|off), swB off': state\(RB\) is used by switch 'swB' \(its on guard\)"):
        derive(g)
