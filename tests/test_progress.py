"""simulate() as an explicit OdeSolver step loop: the same numbers as solve_ivp, the METHODS registry,
progress reports, output selection, blow-up detection, and Ctrl-C keeping what was computed (in the module
and through `bondgraph run --out`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import scipy.integrate

from ._coarse import coarse_module, coarse_module_path
from .conftest import GENERATED, ROOT, run_cli


@pytest.fixture(scope="module")
def msd(compiled):
    return compiled("mass_spring_damper")


@pytest.mark.parametrize("method", ["RK45", "DOP853", "Radau", "BDF", "LSODA"])
@pytest.mark.parametrize("sampled", [False, True])
def test_step_loop_equals_solve_ivp(msd, method, sampled):
    model = msd.Model()
    t_eval = np.linspace(0.0, 3.0, 31) if sampled else None
    res = model.simulate(3.0, method=method, rtol=1e-8, atol=1e-10, t_eval=t_eval)
    jac = {"jac": model.jac} if method in ("Radau", "BDF", "LSODA") else {}
    ref = scipy.integrate.solve_ivp(model.rhs, (0.0, 3.0), model.x0, method=method, rtol=1e-8, atol=1e-10,
                                    t_eval=t_eval, **jac)
    np.testing.assert_array_equal(res.t, ref.t)
    np.testing.assert_allclose(res.y, ref.y, rtol=1e-13, atol=1e-15)
    assert (res.stats["nfev"], res.stats["njev"], res.stats["nlu"]) == (ref.nfev, ref.njev, ref.nlu)
    assert res.stats["complete"] is True and "interrupted_at" not in res.stats
    if not sampled:
        assert res.stats["n_steps"] == len(ref.t) - 1


def test_step_loop_equals_solve_ivp_on_the_coarse_scene():
    model = coarse_module().Model()
    t_eval = np.linspace(0.0, 0.015, 16)
    res = model.simulate(0.015, max_step=2e-4, t_eval=t_eval, outputs=[])
    ref = scipy.integrate.solve_ivp(model.rhs, (0.0, 0.015), model.x0, method="RK45", rtol=1e-6,
                                    atol=1e-9 * model.atol_scale,  # what simulate makes of atol=1e-9
                                    max_step=2e-4, t_eval=t_eval)
    np.testing.assert_allclose(res.y, ref.y, rtol=1e-12, atol=1e-15)
    assert res.stats["nfev"] == ref.nfev
    assert res.outputs == {}


def test_methods_registry_and_solver_classes(msd):
    class Counting(scipy.integrate.RK45):
        """An OdeSolver subclass, as the project's own integrators will be."""

    model = msd.Model()
    direct = model.simulate(1.0, method=Counting)
    assert direct.stats["method"] == "Counting"
    msd.METHODS["counting"] = Counting
    try:
        named = model.simulate(1.0, method="counting")
    finally:
        del msd.METHODS["counting"]
    reference = model.simulate(1.0, method="RK45")
    np.testing.assert_array_equal(named.y, reference.y)
    assert named.stats["method"] == "counting"
    with pytest.raises(msd.SimulationError, match="unknown method 'RK99'"):
        model.simulate(1.0, method="RK99")


def test_progress_callable_sees_every_step(msd):
    seen = []
    res = msd.Model().simulate(2.0, progress=lambda t, t_end: seen.append((t, t_end)))
    times = [t for t, _ in seen]
    assert len(seen) == res.stats["n_steps"] > 10
    assert all(t_end == 2.0 for _, t_end in seen)
    assert np.all(np.diff(times) > 0) and times[-1] == 2.0


def test_progress_bar_on_stderr(msd, capsys):
    msd.Model().simulate(2.0, progress=True)
    err = capsys.readouterr().err
    assert err.startswith("\r[") and err.endswith("\n") and err.count("\n") == 1
    last = err.rstrip().split("\r")[-1]
    assert "100.0%" in last and "t = 2 / 2 s" in last and "wall" in last and "left" in last
    msd.Model().simulate(2.0, progress=False)
    assert capsys.readouterr().err == ""


def test_blow_up_is_detected_at_the_step(msd):
    class Exploding(scipy.integrate.RK45):
        def _step_impl(self):
            ok, message = super()._step_impl()
            if self.t > 0.5:
                self.y = self.y * np.nan
            return ok, message

    with pytest.raises(msd.SimulationError, match=r"state 'mass.p' \(element 'mass', I\) became non-finite \(nan\) in the "
                       r"step from t = 0\.[0-9]+ to 0\.5"):
        msd.Model().simulate(2.0, method=Exploding, t_eval=np.linspace(0, 2, 5))


def test_solver_failure_is_reported(msd):
    class Failing(scipy.integrate.RK45):
        def _step_impl(self):
            return (False, "gave up") if self.t > 0.5 else super()._step_impl()

    with pytest.raises(msd.SimulationError, match=r"Failing failed at t = 0\.5\d*: gave up"):
        msd.Model().simulate(2.0, method=Failing)


def test_interrupt_keeps_what_was_computed(msd):
    def stop(t, t_end):
        if t > 1.0:
            raise KeyboardInterrupt

    model = msd.Model()
    res = model.simulate(5.0, t_eval=np.linspace(0, 5, 51), progress=stop)
    full = model.simulate(5.0, t_eval=np.linspace(0, 5, 51))
    assert res.stats["complete"] is False
    assert 1.0 < res.stats["interrupted_at"] < 5.0
    n = res.t.size
    assert 10 <= n < 51 and res.y.shape == (2, n) and res.t[-1] <= res.stats["interrupted_at"]
    np.testing.assert_array_equal(res.y, full.y[:, :n])  # the samples it has are those of the full run


def test_time_limit_keeps_what_was_computed(msd):
    """A run past its wall-time limit stops at the end of a step with what it has, marked incomplete; the
    samples it has are those of the full run."""
    model = msd.Model()
    t_eval = np.linspace(0.0, 1e6, 1001)
    res = model.simulate(1e6, t_eval=t_eval, time_limit=0.2)  # a million seconds: hours of steps
    assert res.stats["complete"] is False and res.stats["stopped_by"] == "time_limit"
    assert "interrupted_at" not in res.stats
    assert 0.0 < res.stats["stopped_at"] < 1e6 and 0.2 < res.stats["wall_time"] < 5.0
    n = res.t.size
    assert res.y.shape == (2, n) and res.t[-1] <= res.stats["stopped_at"]
    full = model.simulate(float(t_eval[n]), t_eval=t_eval[:n + 1])
    np.testing.assert_array_equal(res.y, full.y[:, :n])
    done = model.simulate(1.0, time_limit=60.0)  # a limit it does not reach changes nothing
    assert done.stats["complete"] is True and "stopped_by" not in done.stats
    np.testing.assert_array_equal(done.y, model.simulate(1.0).y)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(msd.SimulationError, match="time_limit must be positive"):
            model.simulate(1.0, time_limit=bad)


def test_cli_time_limit_exits_3_with_partial_results(tmp_path):
    out = tmp_path / "partial.npz"
    proc = run_cli("run", str(GENERATED / "mass_spring_damper.py"), "--t-end", "1e6", "--time-limit", "0.5",
                   "--out", str(out))
    assert proc.returncode == 3, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: time limit of 0.5 s reached at t = "), proc.stderr
    assert lines[0].endswith(f"partial results written to {out}")
    with np.load(out) as data:
        stats = json.loads(str(data["stats"]))
        assert stats["complete"] is False and stats["stopped_by"] == "time_limit"
        assert 0 < data["t"].size and data["t"][-1] <= stats["stopped_at"] < 1e6
    bad = run_cli("run", str(GENERATED / "mass_spring_damper.py"), "--time-limit", "0")
    assert bad.returncode == 2 and bad.stderr.strip() == "error: --time-limit 0: must be positive seconds"


def test_output_selection():
    mod = coarse_module()
    model = mod.Model()
    full = model.simulate(0.012, max_step=2e-4, t_eval=np.linspace(0, 0.012, 4))
    some = model.simulate(0.012, max_step=2e-4, t_eval=np.linspace(0, 0.012, 4), outputs=["cm", "contact_nodes"])
    assert set(some.outputs) == {"cm", "contact_nodes"}
    np.testing.assert_array_equal(some.outputs["cm"], full.outputs["cm"])
    assert set(full.outputs) == set(mod.OUTPUT_NAMES) | set(mod.STATIC_OUTPUTS)
    assert set(model.outputs(0.0, model.x0, ["indentation"])) == {"indentation"}
    with pytest.raises(mod.SimulationError, match="unknown output 'speed'"):
        model.simulate(0.01, outputs=["cm", "speed"])


def test_cli_progress_flag(tmp_path):
    model = str(GENERATED / "mass_spring_damper.py")
    forced = run_cli("run", model, "--t-end", "1", "--progress")
    assert forced.returncode == 0 and "[####" in forced.stderr and "100.0%" in forced.stderr
    quiet = run_cli("run", model, "--t-end", "1")  # stderr is a pipe here, not a terminal
    assert quiet.returncode == 0 and quiet.stderr == ""


def test_cli_sigint_writes_marked_partial_results(tmp_path):
    """Ctrl-C during `bondgraph run --out`: exit 130, one error line, and a valid .npz marked incomplete."""
    out = tmp_path / "partial.npz"
    proc = subprocess.Popen([sys.executable, "-m", "bondgraph.cli", "run", str(coarse_module_path()), "--t-end", "50",
                             "--out", str(out), "--progress"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                            # a test runner started in the background (`cmd &` in a script) ignores SIGINT, and
                            # the child would inherit that: give it the default, as a terminal's Ctrl-C has
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = b""
    while b"\r[" not in seen:  # the first bar: the integration is running
        chunk = proc.stderr.read(1)
        assert chunk, f"the run ended before integrating: {seen!r}"
        seen += chunk
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=180)  # generous: a loaded machine is slow, a hang still fails
    errors = [line for line in (seen + stderr).decode().replace("\r", "\n").splitlines() if line.startswith("error")]
    assert proc.returncode == 130, (stdout, stderr)
    assert len(errors) == 1 and errors[0].startswith("error: interrupted at t = "), (seen + stderr)
    assert errors[0].endswith(f"partial results written to {out}")
    with np.load(out) as data:
        stats = json.loads(str(data["stats"]))
        assert stats["complete"] is False and 0 <= stats["interrupted_at"] < 50
        n = data["t"].size
        assert data["y"].shape[1] == n and data["out.cm"].shape == (3, n)
        assert data["out.contact_forces"].shape[0] == n
    assert not [p for p in tmp_path.iterdir() if p.name != out.name]  # no temporary file left behind
