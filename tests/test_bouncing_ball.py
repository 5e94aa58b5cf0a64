"""The bouncing ball (models/bouncing_ball.py), a switched bond graph with one event, against its closed form:
impact times, apex heights, the energy each impact takes, and the located zero crossing of the guard."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from bondgraph_runtime import SimulationError

m, g, h0 = 0.5, 9.81, 1.0
T1 = math.sqrt(2 * h0 / g)  # the first fall


def impacts(e, n):
    """The first n impact times: T1, then flights of 2 e^k T1."""
    return T1 + np.concatenate([[0.0], np.cumsum(2 * e ** np.arange(1, n) * T1)])


@pytest.mark.parametrize("method", ["RK45", "DOP853", "Radau"])
@pytest.mark.parametrize("e", [0.8, 0.5])
def test_impact_times_and_apex_heights(compiled, method, e):
    model = compiled("bouncing_ball").Model(e=e)
    n = 5
    t_end = impacts(e, n + 1)[-1] - 0.5 * e ** n * T1  # mid-way up the n-th rebound
    times = impacts(e, n)
    apex_times = times + e ** np.arange(1, n + 1) * T1  # each rebound rises for e^k T1
    res = model.simulate(t_end, method=method, rtol=1e-10, atol=1e-12, t_eval=apex_times[:-1])
    assert res.stats["complete"] and res.stats["n_events"] == n
    assert res.events["name"] == ["impact"] * n and res.events["element"] == ["ball"] * n
    assert np.max(np.abs(res.events["t"] - times)) < 1e-10 * times[-1]
    apex = res.state("height.x")
    assert np.max(np.abs(apex - e ** (2 * np.arange(1, n)) * h0)) < 1e-9 * h0
    assert np.max(np.abs(res.state("ball.p"))) < 1e-8 * m * math.sqrt(g * h0)  # at rest at the apex


def test_each_impact_takes_one_minus_e_squared_of_the_kinetic_energy(compiled):
    e = 0.8
    model = compiled("bouncing_ball").Model(e=e)
    res = model.simulate(3.0, rtol=1e-10, atol=1e-12)
    at = res.events["t"]
    # the state just before each jump: the first of the two samples at an event's time
    before = [int(np.flatnonzero(res.t == tk)[0]) for tk in at]
    kinetic = res.state("ball.p")[before] ** 2 / (2 * m)
    np.testing.assert_allclose(kinetic, m * g * h0 * e ** (2 * np.arange(at.size)), rtol=1e-9)
    np.testing.assert_allclose(res.events["dissipated"], (1 - e * e) * kinetic, rtol=1e-12)
    # energy balance: mechanical energy is kept in flight and drops by each jump's share
    mechanical = res.outputs["mechanical energy"]
    lost = np.zeros(res.t.size)
    for k, index in enumerate(before):
        lost[index + 1:] += res.events["dissipated"][k]  # from the sample just after the jump on
    np.testing.assert_allclose(mechanical + lost, m * g * h0, rtol=1e-9)
    assert res.stats["event_dissipated"] == pytest.approx(res.events["dissipated"].sum(), rel=1e-15)


def test_a_crossing_inside_a_long_step_is_located(compiled):
    """Free fall is a polynomial that RK45 follows exactly, so with no max_step its steps outgrow the whole
    flight: the impact lies inside a step and is found on its dense output, not stepped over."""
    e = 0.8
    model = compiled("bouncing_ball").Model(e=e)
    res = model.simulate(1.0, rtol=1e-6, atol=1e-9, first_step=0.9)  # one step from 0 to 0.9 > T1
    assert res.t[1] == res.t[2] == pytest.approx(T1, rel=1e-13)  # the step ended at the impact
    assert res.stats["n_events"] == 1 and res.y[1, 1] == pytest.approx(0.0, abs=1e-13)
    t = 1.0 - T1
    v = e * g * T1
    assert res.state("height.x")[-1] == pytest.approx(v * t - g * t * t / 2, rel=1e-12)
    assert res.state("ball.p")[-1] == pytest.approx(m * (v - g * t), rel=1e-12)


def test_events_accumulating_end_the_run_in_one_line(compiled):
    e = 0.8
    model = compiled("bouncing_ball").Model(e=e)
    with pytest.raises(SimulationError) as info:
        model.simulate(6.0, rtol=1e-10, atol=1e-12)
    message = str(info.value)
    assert "\n" not in message and "'impact' (ball)" in message and "accumulate" in message
    t_zeno = float(re.search(r"t = ([0-9.]+)", message).group(1))
    assert t_zeno == pytest.approx(T1 * (1 + e) / (1 - e), rel=1e-9)
