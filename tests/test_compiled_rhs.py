"""The compiled rhs (codegen/pykernel.py, bondgraph_runtime/ckernel.py): the module's C kernel equals its
numpy rhs to round-off, also with parameters and per-lane parameters overridden, hands back to it what it
does not compute (complex states, lane terms), refuses another model's library, and is built, cached and
verified by ``run --kernel c``."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bondgraph.cli import main
from bondgraph.language.loader import load_model
from bondgraph.passes import derive
from bondgraph_runtime import KernelError, use_compiled_rhs
from codegen import compile_file
from codegen.generator import source_hash
from codegen.pykernel import SUFFIX, kernel_library

pytestmark = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                                reason="no C compiler: the compiled rhs is built by one")

ROOT = Path(__file__).resolve().parents[1]


def _library(name: str, folder: Path, **overrides) -> Path:
    loaded = load_model(ROOT / "models" / f"{name}.py", {k: str(v) for k, v in overrides.items()})
    path = folder / f"{name}{SUFFIX}"
    path.write_bytes(kernel_library(derive(loaded.graph), source_name=f"models/{name}.py",
                                    source_hash=source_hash(loaded.source, loaded.overrides)))
    return path


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sphere")
    module = compile_file(ROOT / "models" / "sphere_drop.py", folder)
    return module, _library("sphere_drop", folder)


def test_sphere_kernel_equals_the_module_along_an_impact(sphere):
    module, library = sphere
    model = module.Model()
    run = model.simulate(0.095, t_eval=[0.0, 0.085, 0.095])
    compiled = use_compiled_rhs(module.Model(), library)
    for t, x in zip(run.t, run.y.T):
        ref = model.rhs(t, x)
        assert np.abs(compiled(t, x) - ref).max() <= 1e-12 * np.abs(ref).max()
    # what it hands back: a complex step (the complex-step Jacobian) and a call that collects lane terms
    x = run.y[:, -1] + 1e-30j
    assert np.array_equal(compiled(0.095, x), model.rhs(0.095, x))
    terms = []
    compiled(0.095, run.y[:, -1], terms)
    assert terms


def test_dormant_lanes_take_a_simplified_body(sphere, monkeypatch):
    """The contact lanes away from the sphere (gap and relaxation <= 0, no stick stretch) run a simplified body
    of the C rhs (codegen/dormant.py). Its rates equal the module's, and the full body's, at a state mixing
    dormant lanes, lanes in contact, lanes exactly at their switches and lanes with a stick stretch."""
    import codegen.ckernel
    from codegen.csources import KernelSources

    module, library = sphere
    loaded = load_model(ROOT / "models" / "sphere_drop.py", {})
    system = derive(loaded.graph)

    def source():
        files = dict(KernelSources(system, source_name="models/sphere_drop.py", source_hash="x").files)
        return files["bondgraph_model.c"].decode()

    gated = source()
    assert gated.count("a dormant lane") == 1
    assert ("if (b_q_contact_gap[i] <= 0 && b_q_contact_relaxation_spring[i] <= 0 && b_q_contact_stick_0[i] == 0 "
            "&& b_q_contact_stick_1[i] == 0 && b_q_contact_stick_2[i] == 0)") in gated
    model = module.Model()
    x = model.simulate(0.095, t_eval=[0.095]).y[:, -1]
    names = model.state_names
    at = {name: names.index(f"contact.{name}.q[0]") for name in ("gap", "relaxation_spring", "stick")}
    gap = x[at["gap"]:at["gap"] + 180]
    assert 3 <= (gap > 0).sum() < 60  # some lanes in contact, most dormant
    away = np.flatnonzero(gap < 0)
    x[at["gap"] + away[0]] = 0.0  # at the switch
    x[at["relaxation_spring"] + away[1]] = 0.0
    x[at["relaxation_spring"] + away[2]] = -1e-9
    x[at["stick"] + 180 + away[3]] = 1e-9  # a stretch left: the full body
    compiled = use_compiled_rhs(module.Model(), library)
    ref = model.rhs(0.095, x)
    got = compiled(0.095, x)
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    monkeypatch.setattr(codegen.ckernel, "find_gate", lambda *args: None)
    full = source()
    assert "a dormant lane" not in full
    folder = library.parent / "full"
    folder.mkdir(exist_ok=True)
    plain = use_compiled_rhs(module.Model(), _library("sphere_drop", folder))
    assert np.array_equal(plain(0.095, x), got)


def test_outputs_sampled_by_the_kernel_equal_the_modules(sphere):
    """simulate samples a compiled rhs's outputs in C (fields over lanes included): the module's numbers, shapes
    and types to round-off, at states in free fall and in contact."""
    from bondgraph_runtime.simulation import sampled_outputs

    module, library = sphere
    model = module.Model()
    run = model.simulate(0.095, t_eval=[0.0, 0.085, 0.09, 0.095])
    compiled = module.Model()
    use_compiled_rhs(compiled, library)
    got = compiled.rhs.sampled_outputs(compiled, run.t, run.y, list(compiled.output_names))
    ref = sampled_outputs(model, run.t, run.y, None)
    assert got is not None and set(got) == set(ref) - set(model.static_outputs)
    for key, value in got.items():
        assert value.shape == ref[key].shape and value.dtype == ref[key].dtype, key
        assert np.abs(value - ref[key]).max() <= 1e-12 * max(np.abs(ref[key]).max(), 1e-300), key
    assert ref["contact_count"].max() > 0


def test_overridden_parameters_reach_the_kernel(sphere):
    module, library = sphere
    weights = module.Model().parameters["block_m1"]
    model = module.Model(E=2.5e6, mu=0.3, block_m1=weights * 1.5)
    x = model.x0 + np.random.default_rng(1).normal(scale=1e-5, size=len(model.x0))
    ref = model.rhs(0.01, x)
    compiled = use_compiled_rhs(model, library)
    assert np.abs(compiled(0.01, x) - ref).max() <= 1e-12 * np.abs(ref).max()
    assert model.rhs is compiled and compiled.python_rhs(0.01, x) is not None


@pytest.mark.parametrize("name", ["mass_spring_damper", "quarter_car", "dc_motor"])
def test_small_models_simulate_alike(tmp_path, name):
    module = compile_file(ROOT / "models" / f"{name}.py", tmp_path)
    t_end = float(module.SCENE["t_end"])
    ref = module.Model().simulate(t_end, method="DOP853", rtol=1e-10, atol=1e-12)
    model = module.Model()
    use_compiled_rhs(model, _library(name, tmp_path))
    got = model.simulate(t_end, method="DOP853", rtol=1e-10, atol=1e-12)
    assert got.stats["nfev"] == ref.stats["nfev"]
    assert np.abs(got.y - ref.y).max() <= 1e-12 * np.abs(ref.y).max()


def test_another_models_library_is_refused(tmp_path, sphere):
    module = compile_file(ROOT / "models" / "quarter_car.py", tmp_path)
    with pytest.raises(KernelError, match="another model"):
        use_compiled_rhs(module.Model(), sphere[1])
    not_ours = tmp_path / f"libother{SUFFIX}"
    not_ours.write_bytes(b"not a shared library")
    with pytest.raises(OSError):
        use_compiled_rhs(module.Model(), not_ours)  # not a shared library at all


def _run(args, capsys):
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip().splitlines()


def test_run_kernel_c_builds_caches_and_verifies(tmp_path, capsys):
    model = str(ROOT / "models" / "quarter_car.py")
    code, out, _ = _run(["run", model, "--kernel", "c", "--t-end", "0.5"], capsys)
    assert code == 0 and "(rhs: C kernel)" in out and "compiled quarter_car.py" in out
    code, out, _ = _run(["run", model, "--kernel", "c", "--t-end", "0.5"], capsys)
    assert code == 0 and "reused compiled module" in out
    numpy_run = _run(["run", model, "--t-end", "0.5"], capsys)[1]
    assert numpy_run.splitlines()[-1] == out.splitlines()[-1]  # the same final outputs, as printed
    from bondgraph.cache import cache_dir

    (library,) = list((cache_dir() / "modules").glob(f"*/quarter_car.kernel{SUFFIX}"))
    library.write_bytes(library.read_bytes() + b"\0")
    code, out, err = _run(["run", model, "--kernel", "c", "--t-end", "0.5"], capsys)
    assert code == 0 and "compiled quarter_car.py" in out
    assert any("does not match its recorded sha256" in line for line in err)


def test_run_kernel_flags_are_checked_first(tmp_path, capsys):
    generated = str(ROOT / "generated" / "quarter_car.py")
    code, _, err = _run(["run", generated, "--kernel", "c"], capsys)
    assert code == 2 and err == [f"error: --kernel c needs a model file (the C kernel is compiled from it), not "
                                 f"the generated module '{generated}'"]
    code, _, err = _run(["run", str(ROOT / "models" / "quarter_car.py"), "--cc", "gcc"], capsys)
    assert code == 2 and err == ["error: --cc goes with --kernel c"]
    code, _, err = _run(["run", str(ROOT / "models" / "quarter_car.py"), "--kernel", "c", "--cc", "no-such-cc"],
                        capsys)
    assert code == 2 and err == ["error: --cc 'no-such-cc': no such C compiler on PATH"]


@pytest.mark.parametrize("name, exact", [("mass_spring_damper", True), ("quarter_car", True), ("dc_motor", False)])
def test_rk45_in_c_takes_scipys_steps(tmp_path, name, exact):
    """simulate(method="RK45") on a compiled rhs runs scipy's RK45 in C: the same steps, rhs calls and samples
    (dc_motor is stiff: RK45 runs at its stability limit there, where round-off decides a few rejections)."""
    module = compile_file(ROOT / "models" / f"{name}.py", tmp_path)
    t_end = float(module.SCENE["t_end"])
    t_eval = np.linspace(0.0, t_end, 37)
    ref = module.Model().simulate(t_end, method="RK45", rtol=1e-7, atol=1e-10, t_eval=t_eval)
    model = module.Model()
    use_compiled_rhs(model, _library(name, tmp_path))
    got = model.simulate(t_end, method="RK45", rtol=1e-7, atol=1e-10, t_eval=t_eval)
    assert got.stats["compiled_rhs"] and not ref.stats["compiled_rhs"]
    if exact:
        assert (got.stats["nfev"], got.stats["n_steps"]) == (ref.stats["nfev"], ref.stats["n_steps"])
        assert np.abs(got.y - ref.y).max() <= 1e-12 * np.abs(ref.y).max()
    else:
        assert abs(got.stats["nfev"] - ref.stats["nfev"]) <= 0.01 * ref.stats["nfev"]
        assert np.abs(got.y - ref.y).max() <= 1e-6 * np.abs(ref.y).max()
    if exact:
        first = model.simulate(t_end, method="RK45", rtol=1e-7, atol=1e-10, first_step=1e-4)
        scipy_first = module.Model().simulate(t_end, method="RK45", rtol=1e-7, atol=1e-10, first_step=1e-4)
        assert first.t[1] == scipy_first.t[1] == 1e-4  # the first step as given
        # (later steps agree to round-off in the error estimate only: tiny errors amplify it into the steps)
        assert abs(first.stats["nfev"] - scipy_first.stats["nfev"]) <= 0.05 * scipy_first.stats["nfev"]


def test_rk45_in_c_follows_scipy_through_an_impact(sphere):
    module, library = sphere
    t_eval = np.linspace(0.0, 0.1, 21)
    ref = module.Model().simulate(0.1, t_eval=t_eval)
    model = module.Model()
    use_compiled_rhs(model, library)
    got = model.simulate(0.1, t_eval=t_eval)
    # the contact's switches make a few rejections a matter of round-off; the trajectory agrees far below atol
    assert got.stats["compiled_rhs"] and abs(got.stats["nfev"] - ref.stats["nfev"]) <= 0.01 * ref.stats["nfev"]
    assert np.abs(got.outputs["cm"][2] - ref.outputs["cm"][2]).max() <= 1e-8  # m
    assert got.outputs["contact_count"].max() >= 3


@pytest.mark.parametrize("name", ["mass_spring_damper", "quarter_car", "dc_motor"])
def test_rkc_in_c_takes_the_python_rkcs_steps(tmp_path, name):
    """simulate(method="RKC") on a compiled rhs runs rkc.py's RKC in C: the same steps, rhs calls, spectral
    radius estimates, stages and samples (dc_motor is stiff: RKC takes many stages there)."""
    module = compile_file(ROOT / "models" / f"{name}.py", tmp_path)
    t_end = float(module.SCENE["t_end"])
    t_eval = np.linspace(0.0, t_end, 37)
    model = module.Model()
    use_compiled_rhs(model, _library(name, tmp_path))
    counts = ("nfev", "n_steps", "n_rejected", "n_spectral", "nfev_spectral", "most_stages")
    # a tight tolerance; a loose one over a long horizon, where the steps are held by the stage limit; steps
    # of max_step that add up to just short of the end
    for t_end, options in ((float(module.SCENE["t_end"]), {"rtol": 1e-6, "atol": 1e-9}),
                           (200.0, {"rtol": 1e-2, "atol": 1e-2}),
                           (1.0, {"rtol": 1e-3, "atol": 1e-6, "max_step": 0.1, "first_step": 0.1})):
        t_eval = np.linspace(0.0, t_end, 37)
        ref = module.Model().simulate(t_end, method="RKC", t_eval=t_eval, **options)
        got = model.simulate(t_end, method="RKC", t_eval=t_eval, **options)
        assert got.stats["compiled_rhs"] and not ref.stats["compiled_rhs"]
        assert [got.stats[k] for k in counts] == [ref.stats[k] for k in counts]
        assert np.abs(got.y - ref.y).max() <= 1e-9 * np.abs(ref.y).max()
        if name == "dc_motor" and t_end == 200.0:
            assert got.stats["most_stages"] >= 200  # the stage limit held the steps


def test_rkc_in_c_follows_python_through_an_impact(sphere):
    module, library = sphere
    t_eval = np.linspace(0.0, 0.1, 21)
    ref = module.Model().simulate(0.1, method="RKC", rtol=1e-2, atol=1e-5, max_step=2e-4, t_eval=t_eval)
    model = module.Model()
    use_compiled_rhs(model, library)
    got = model.simulate(0.1, method="RKC", rtol=1e-2, atol=1e-5, max_step=2e-4, t_eval=t_eval)
    # 4153 states: the norms are summed in one order on both sides, so the steps are the same too
    assert got.stats["compiled_rhs"] and got.stats["nfev"] == ref.stats["nfev"]
    assert np.abs(got.outputs["cm"][2] - ref.outputs["cm"][2]).max() <= 1e-8  # m
    assert got.outputs["contact_count"].max() >= 3
    # the drop is on the block's middle line: both keep the sphere there to the last bit
    for run in (ref, got):
        assert np.all(run.y[model.state_names.index("ball.position.x[1]")] == 0.02)


@pytest.mark.parametrize("method", ["RK45", "RKC"])
def test_many_steps_a_call_into_c_equal_one_a_call(tmp_path, monkeypatch, method):
    """simulate takes a C solver's steps many a call (native.py's advance): the same samples, bit for bit, and
    counts as one step a call, with t_eval, without, with t_eval ending early and with a step passing more
    samples than one call's rows; a time limit still stops it between calls."""
    import importlib

    from bondgraph_runtime import native

    simulate_module = importlib.import_module("bondgraph_runtime.simulation")

    module = compile_file(ROOT / "models" / "quarter_car.py", tmp_path)
    model = module.Model()
    use_compiled_rhs(model, _library("quarter_car", tmp_path))
    t_end = float(module.SCENE["t_end"])
    grids = [None, np.linspace(0.0, t_end, 37), np.array([0.0, 0.25 * t_end]), np.linspace(0.0, t_end, 4001)]

    def runs():
        return [model.simulate(t_end, method=method, rtol=1e-6, atol=1e-9, t_eval=t_eval) for t_eval in grids]

    monkeypatch.setattr(simulate_module, "_ROWS_BYTES", 8 * len(model.state_names) * 3)  # 3 samples a call
    batched = runs()
    monkeypatch.delattr(native._NativeSolver, "advance")
    single = runs()
    for got, ref in zip(batched, single):
        assert got.stats["compiled_rhs"]
        assert np.array_equal(got.t, ref.t) and np.array_equal(got.y, ref.y)
        assert [got.stats[k] for k in ("nfev", "n_steps", "n_points")] == \
            [ref.stats[k] for k in ("nfev", "n_steps", "n_points")]
    assert batched[-1].stats["n_steps"] < 4000  # the dense grid: several samples a step
    monkeypatch.undo()
    stopped = model.simulate(1e4 * t_end, method=method, rtol=1e-6, atol=1e-9, max_step=1e-3 * t_end,
                             time_limit=0.2)
    assert not stopped.stats["complete"] and stopped.stats["stopped_by"] == "time_limit"
    assert stopped.stats["n_steps"] == stopped.t.size - 1 and stopped.stats["stopped_at"] == stopped.t[-1]


def _tray(variant: str, n: int = 5):
    """A mass on n nonlinear spring-damper legs (an array component), with a source that reads the legs' sums:
    scalars made from reductions over lanes, in a hoisted constant and in shared subexpressions; or legs whose
    laws divide by the mass (per-lane constants computed once, each kept for rhs to read)."""
    from bondgraph import C, I, BondGraph, One, R, Se, TF
    from bondgraph.language.elements import Modulus
    from bondgraph.language.symbols import LaneMax, LaneSum

    g = BondGraph(f"tray_{variant}")
    m = g.parameter("m", 2.0)
    k = g.parameter("k", np.linspace(100.0, 300.0, n))
    c = g.parameter("c", np.full(n, 0.5))
    F = g.parameter("F", 3.0)
    g.add(One("v"))
    g.add(I("tray", mass=m))
    g.add(Se("weight", effort=-9.81 * m))
    g.connect("v", "tray")
    g.connect("weight", "v")
    if variant == "two sums":  # the same reduction twice: one shared temporary
        for name in ("extra", "extra2"):
            g.add(Se(name, effort=-0.001 * LaneSum(k) * m))
            g.connect(name, "v")
    g.add(TF("spread", Modulus.spread(n)))
    g.connect("v", "spread")
    with g.array("leg", n):
        g.add(One("stretch"))
        if variant == "lane constants":  # two hoisted per-lane constants, k/m and c/m: one fused loop in C
            g.add(C("spring", effort=lambda q: q * k / m + 1e3 * q ** 3))
            g.add(R("damper", r=c / m))
        else:
            g.add(C("spring", effort=lambda q: k * q + 1e3 * q ** 3))
            g.add(R("damper", r=c))
        g.connect("stretch", "spring")
        g.connect("stretch", "damper")
        if variant == "spread source":  # one scalar effort in every lane: the tray feels n of them
            g.add(Se("push", effort=F))
            g.connect("push", "stretch")
    g.connect("spread", "leg.stretch")
    if variant == "largest":  # a hoisted constant: a parameter's largest lane
        g.add(Se("extra", effort=-0.001 * LaneMax(k) * m))
        g.connect("extra", "v")
    return g


@pytest.mark.parametrize("variant", ["two sums", "largest", "spread source", "lane constants"])
def test_scalars_made_of_lane_reductions(tmp_path, variant):
    from tests.conftest import compile_graph

    graph = _tray(variant)
    module = compile_graph(graph, tmp_path)
    library = tmp_path / f"tray{SUFFIX}"
    library.write_bytes(kernel_library(derive(graph), source_name="tests", source_hash="0"))
    model = module.Model()
    x = model.x0 + np.random.default_rng(0).normal(scale=0.3, size=len(model.x0))
    ref = model.rhs(0.5, x)
    assert np.abs(use_compiled_rhs(module.Model(), library)(0.5, x) - ref).max() <= 1e-12 * np.abs(ref).max()
