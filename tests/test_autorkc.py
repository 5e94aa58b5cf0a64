"""AutoRKC (bondgraph_runtime/autorkc.py): RKC that hands over to RosenbrockW where implicit steps cost less.
On a linear system with an FEM block's kind of spectrum it settles into RosenbrockW, matches the closed form,
and needs fewer rhs calls than RKC alone; where RosenbrockW never pays, its failed probes leave RKC's steps
exactly as they were; its runs are repeatable to the bit, and its steps in C (many a call) are the Python
ones."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.linalg

from bondgraph_runtime.autorkc import AutoRKC
from bondgraph_runtime.rkc import RKC


def _block_spectrum():
    """A damped oscillation as fast as the 35x4x3 block's limiting modes (-4.6e3 +- 1.3e4 i), overdamped
    modes as stiff as its fastest (-6e4 and -2e4), and a slow, lightly damped oscillation (1 rad/s)."""
    fast = np.array([[-4.6e3, 1.3e4], [-1.3e4, -4.6e3]])
    slow = np.array([[-0.2, 1.0], [-1.0, -0.2]])
    A = scipy.linalg.block_diag(fast, fast * 0.7, np.diag([-6e4, -2e4]), slow)
    y0 = np.array([1.0, 0.0, 0.5, -0.5, 1.0, 1.0, 1.0, 0.0])
    return A, y0


def _integrate(cls, A, y0, t_end, samples, **options):
    solver = cls(lambda t, y: A @ y, 0.0, y0, t_end, **options)
    times, states = [0.0], [y0]
    while solver.status == "running":
        solver.step()
        assert solver.status != "failed"
        times.append(solver.t)
        states.append(solver.y.copy())
    dense = [solver.dense_output()] if samples is None else None
    return solver, np.array(times), np.array(states).T, dense


def test_settles_into_rosenbrockw_and_matches_the_closed_form():
    """Past the fast transient RKC is held at the oscillation's stability limit; RosenbrockW takes over, the
    solution stays within the tolerance's reach of expm, and the run costs a fraction of RKC's rhs calls."""
    A, y0 = _block_spectrum()
    options = {"rtol": 1e-6, "atol": 1e-9, "max_step": 2e-4}
    auto, t, y, _ = _integrate(AutoRKC, A, y0, 20.0, None, jac=A, **options)
    exact = np.column_stack([scipy.linalg.expm(A * tk) @ y0 for tk in t[::50]])
    assert np.abs(y[:, ::50] - exact).max() <= 1e-4
    assert auto.n_switches >= 1 and auto.t_implicit >= 19.0
    assert auto.njev >= 1 and auto.nlu >= 1
    rkc, *_ = _integrate(RKC, A, y0, 20.0, None, **options)
    assert auto.nfev < 0.05 * rkc.nfev


def test_a_failed_probe_leaves_rkcs_steps_as_they_were():
    """On a non-stiff oscillation RKC's steps are long and RosenbrockW's probe step of the size that would pay
    is rejected: AutoRKC takes RKC's steps, to the bit, and counts its probes."""
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    y0 = np.array([1.0, 0.0])
    options = {"rtol": 1e-6, "atol": 1e-9}
    auto, t_auto, y_auto, _ = _integrate(AutoRKC, A, y0, 200.0, None, jac=A, **options)
    rkc, t_rkc, y_rkc, _ = _integrate(RKC, A, y0, 200.0, None, **options)
    assert auto.n_probes >= 2 and auto.n_switches == 0 and auto.t_implicit == 0.0
    assert np.array_equal(t_auto, t_rkc) and np.array_equal(y_auto, y_rkc)
    assert auto.nfev > rkc.nfev  # the probes' rhs calls are counted


def test_advance_in_python_takes_the_steps_of_step_through_failed_probes():
    """advance() without a compiled rhs (simulate's way of driving it): at most CHECK_EVERY steps a call, its
    failed probes handed straight back to RKC (a last step's start to interpolate from, the probe's work
    counted), and the steps, samples and counters of step() one at a time."""
    from bondgraph_runtime.autorkc import CHECK_EVERY

    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    y0 = np.array([1.0, 0.0])
    options = {"rtol": 1e-6, "atol": 1e-9, "jac": A}
    one, t_one, y_one, _ = _integrate(AutoRKC, A, y0, 200.0, None, **options)
    many = AutoRKC(lambda t, y: A @ y, 0.0, y0, 200.0, **options)
    times, states = [np.zeros(1)], [y0[:, None]]
    while many.status == "running":
        t, y, taken, message = many.advance(10 ** 6)
        assert message is None and taken <= CHECK_EVERY and many.t_old is not None
        times.append(t), states.append(y)
    assert np.array_equal(np.concatenate(times), t_one) and np.array_equal(np.hstack(states), y_one)
    counts = ("nfev", "njev", "nlu", "n_rejected", "n_probes", "n_switches")
    assert [getattr(many, k) for k in counts] == [getattr(one, k) for k in counts] and one.n_probes >= 2


def test_the_jacobian_is_built_at_the_first_probe_only():
    A, y0 = _block_spectrum()
    built = []

    def factory():
        built.append(1)
        return A

    solver = AutoRKC(lambda t, y: A @ y, 0.0, y0, 1.0, rtol=1e-6, atol=1e-9, max_step=2e-4, jac_factory=factory)
    for _ in range(99):
        solver.step()
    assert built == [] and solver.jacobian is None
    while solver.status == "running":
        solver.step()
    assert built == [1] and solver.t_implicit > 0.5
    with pytest.raises(ValueError, match="needs the Jacobian"):
        AutoRKC(lambda t, y: A @ y, 0.0, y0, 1.0)


def test_runs_are_repeatable_to_the_bit():
    A, y0 = _block_spectrum()
    runs = [_integrate(AutoRKC, A, y0, 5.0, None, jac=A, rtol=1e-5, atol=1e-8, max_step=2e-4) for _ in range(2)]
    assert np.array_equal(runs[0][1], runs[1][1]) and np.array_equal(runs[0][2], runs[1][2])


@pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                    reason="no C compiler: the compiled rhs is built by one")
@pytest.mark.parametrize("name", ["dc_motor", "quarter_car"])
def test_in_c_many_steps_a_call_equal_python_one_at_a_time(tmp_path, monkeypatch, name):
    """simulate(method="AutoRKC") on a compiled rhs: RKC's stretches in C, many steps a call, and RosenbrockW's
    in Python on the kernel take the steps that the Python RKC and the module's own rhs take, one step a call;
    the same switches, and samples equal to round-off."""
    import importlib

    from bondgraph_runtime import use_compiled_rhs
    from codegen import compile_file

    from .test_compiled_rhs import ROOT, _library

    autorkc = importlib.import_module("bondgraph_runtime.autorkc")
    module = compile_file(ROOT / "models" / f"{name}.py", tmp_path)
    t_end = 20 * float(module.SCENE["t_end"])
    t_eval = np.linspace(0.0, t_end, 41)
    options = {"rtol": 1e-4, "atol": 1e-7, "t_eval": t_eval}
    model = module.Model()
    use_compiled_rhs(model, _library(name, tmp_path))
    got = model.simulate(t_end, method="AutoRKC", **options)
    monkeypatch.delattr(autorkc.AutoRKC, "advance")
    ref = module.Model().simulate(t_end, method="AutoRKC", **options)
    assert got.stats["compiled_rhs"] and not ref.stats["compiled_rhs"]
    counts = ("nfev", "n_steps", "n_rejected", "njev", "nlu", "n_switches", "n_probes")
    assert [got.stats[k] for k in counts] == [ref.stats[k] for k in counts]
    assert got.stats["t_implicit"] == ref.stats["t_implicit"]
    if name == "quarter_car":  # the road's bumps pass and the car settles: RosenbrockW takes the rest
        assert got.stats["n_switches"] >= 1 and got.stats["t_implicit"] > 0.5 * t_end
    assert np.abs(got.y - ref.y).max() <= 1e-9 * np.abs(ref.y).max()
