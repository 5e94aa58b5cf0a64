"""Issue 14, section 3: input that was accepted though wrong, hung, ended in a traceback or was unclear. Each
case ends with exit 2 and exactly one ``error:`` line on stderr that names the culprit (or, in the library, a
one-line BondGraphError / SimulationError / ParameterError that does)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from bondgraph import C, I, BondGraph, One, R, Se, Zero, step, t
from bondgraph.cli import main
from bondgraph.passes import derive
from bondgraph.language.errors import BondGraphError, CausalityError
from bondgraph_runtime import RhsGuard

from .conftest import MODELS, compile_graph, run_cli

HEADER = "import sympy as sp\nfrom bondgraph import *\n"

TANK = HEADER + textwrap.dedent("""
    def build(A=1.0, k=1.0, h0=1.0):
        # a Torricelli tank: outflow k sqrt(level); it is empty at t = 2 sqrt(h0) A / k = 2 s, and past that
        # sqrt sees a negative level (math domain error inside rhs)
        g = BondGraph("tank")
        A, k = g.parameters_from(A=A, k=k)
        g.add(C("tank", effort=lambda q: q / A))
        g.add(Zero("j"))
        g.add(R("outlet", flow=lambda e: k * sp.sqrt(e)))
        g.chain("tank", "j")
        g.connect("j", "outlet")
        g.set_initial("tank", h0)
        return g

    SCENE = {"t_end": 5.0, "method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    """)

BLOW_UP = HEADER + textwrap.dedent("""
    def build():
        # a softening spring pushes outwards: q'' = q^3 leaves to infinity in finite time (about t = 1.85)
        g = BondGraph("blow_up")
        g.add(I("mass", mass=1.0))
        g.add(C("spring", effort=lambda q: -q ** 3))
        g.add(One("j"))
        g.connect("j", "mass")
        g.connect("j", "spring")
        g.set_initial("spring", 1.0)
        return g

    SCENE = {"t_end": 5.0, "method": "RK45", "rtol": 1e-6, "atol": 1e-9}
    """)

SMALL_BLOCK = ["--set", "nx=2", "--set", "ny=1", "--set", "nz=1"]


def cli(capsys, *args) -> tuple[int, list[str]]:
    """Run main() in this process: (exit code, stderr lines)."""
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    return code, err.splitlines()


def one_error(capsys, *args, culprit: str | tuple[str, ...]) -> str:
    code, lines = cli(capsys, *args)
    assert code == 2, (code, lines)
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for word in (culprit,) if isinstance(culprit, str) else culprit:
        assert word in lines[0], (word, lines[0])
    return lines[0]


@pytest.fixture
def tank(tmp_path) -> Path:
    path = tmp_path / "tank.py"
    path.write_text(TANK)
    return path


# ---------------------------------------------------------------------------------- accepted though wrong
def test_negative_youngs_modulus_is_refused(capsys):
    one_error(capsys, "check", str(MODELS / "soft_block.py"), "--set", "E=-1", *SMALL_BLOCK, culprit="E")


def test_soft_block_module_refuses_a_run_time_negative_E(compiled):
    """E is a run-time parameter: the generated Model(...) checks it too (a requirement)."""
    module = compiled("soft_block", nx=2, ny=1, nz=1)
    with pytest.raises(module.ParameterError, match="E"):
        module.Model(E=-1.0)
    with pytest.raises(module.ParameterError, match="rho"):
        module.Model(rho=0.0)
    module.Model(E=2e6)  # a physical value still binds


@pytest.mark.parametrize("flag, value", [("--rtol", "-1"), ("--rtol", "0"), ("--rtol", "1e-20"),
                                         ("--atol", "-1"), ("--atol", "inf"), ("--t-end", "-1")])
def test_out_of_range_tolerances_are_refused_not_clamped(capsys, flag, value):
    one_error(capsys, "run", str(MODELS / "rlc.py"), flag, value, culprit=flag)


def test_simulate_refuses_bad_settings(compiled):
    msd = compiled("mass_spring_damper").Model()
    module = compiled("mass_spring_damper")
    for kwargs, word in (({"rtol": -1}, "rtol"), ({"rtol": math.nan}, "rtol"), ({"atol": -1.0}, "atol"),
                         ({"atol": [1e-9]}, "atol"), ({"t_end": math.inf}, "t_end"), ({"max_step": 0}, "max_step")):
        options = {"t_end": 0.1, **kwargs}
        with pytest.raises(module.SimulationError, match=word):
            msd.simulate(options.pop("t_end"), **options)
    # a per-state atol of the right length is fine
    result = msd.simulate(0.1, atol=[1e-9] * len(msd.state_names))
    assert result.stats["complete"]


def test_set_initial_of_a_ghost_is_refused():
    g = BondGraph("ghost")
    g.add(Se("push", effort=1.0))
    g.add(I("mass", mass=1.0))
    g.connect("push", "mass")
    g.set_initial("ghost", 1.0)  # may be added later: checked by validate
    with pytest.raises(BondGraphError, match="ghost"):
        derive(g)
    g.add(One("j"))
    with pytest.raises(BondGraphError, match="'j' has no state"):
        g.set_initial("j", 1.0)


def test_set_initial_of_a_ghost_from_the_cli(capsys, tmp_path):
    path = tmp_path / "ghost.py"
    path.write_text(HEADER + "def build():\n    g = BondGraph('g')\n    g.add(Se('s', effort=1.0))\n"
                    "    g.add(I('m', mass=1.0))\n    g.connect('s', 'm')\n    g.set_initial('ghost', 2.0)\n"
                    "    return g\n")
    one_error(capsys, "check", str(path), culprit="ghost")
    one_error(capsys, "run", str(path), culprit="ghost")


@pytest.mark.parametrize("make, word", [
    (lambda: C("spring", stiffness=math.inf), "stiffness"),
    (lambda: C("spring", compliance=math.nan), "compliance"),
    (lambda: I("mass", mass=math.nan), "mass"),
    (lambda: I("mass", mass=0), "mass"),
    (lambda: R("damper", r=-math.inf), "r"),
    (lambda: C("spring", stiffness=sp.Matrix([[1, 0], [0, sp.oo]])), "stiffness"),
    (lambda: Se("push", effort=[0.0, math.inf]), "effort"),
])
def test_non_finite_law_coefficients_are_refused(make, word):
    with pytest.raises(BondGraphError, match=word) as info:
        make()
    assert "'spring'" in str(info.value) or "'mass'" in str(info.value) or "'damper'" in str(info.value) \
        or "'push'" in str(info.value)


# ---------------------------------------------------------------------------------- hangs
@pytest.mark.parametrize("flag, value", [("--t-end", "inf"), ("--rtol", "nan"), ("--t-end", "nan")])
def test_run_does_not_hang(capsys, flag, value):
    one_error(capsys, "run", str(MODELS / "rlc.py"), flag, value, culprit=flag)


@pytest.mark.parametrize("flag, value", [("--t-end", "inf"), ("--rtol", "nan"), ("--atol", "-1")])
def test_sweep_does_not_hang(capsys, flag, value):
    one_error(capsys, "sweep", str(MODELS / "rlc.py"), "--grid", "V=1,2", "--workers", "0", flag, value,
              culprit=flag)


# ---------------------------------------------------------------------------------- tracebacks
def _se_on_c(effort):
    g = BondGraph("se_on_c")
    V, w, Cf, R_ohm, L = g.parameters_from(V=2.0, w=3.0, Cf=0.5, R_ohm=1.5, L=0.2)
    g.add(Se("src", effort=effort(V, w)))
    g.add(Zero("node"))
    g.add(C("cap", compliance=Cf))
    g.add(One("branch"))
    g.add(R("res", r=R_ohm))
    g.add(I("ind", mass=L))
    g.chain("src", "node", "cap")
    g.connect("node", "branch")
    g.connect("branch", "res")
    g.connect("branch", "ind")
    return g


def test_se_on_a_c_compiles_with_the_sources_derivative(tmp_path):
    """A sinusoidal Se on a C (a 0-junction with an R-L branch): the C is in derivative causality, its flow
    is Cf d/dt(V sin wt) = Cf V w cos wt, and the source delivers that plus the branch's current."""
    g = _se_on_c(lambda V, w: V * sp.sin(w * t))
    module = compile_graph(g, tmp_path)
    model = module.Model()
    signals = model.signals(0.3, np.array([0.05]))
    assert signals["f_cap"] == pytest.approx(0.5 * 2.0 * 3.0 * math.cos(0.9))
    assert signals["f_src"] == pytest.approx(signals["f_cap"] + 0.05 / 0.2)
    # the branch current against its closed form: L i' = V sin wt - R i, i(0) = 0
    result = model.simulate(2.0, rtol=1e-10, atol=1e-12, t_eval=np.linspace(0, 2, 21))
    tau, V, w, L = 0.2 / 1.5, 2.0, 3.0, 0.2
    a = 1 / tau
    i = V / L * (a * np.sin(w * result.t) - w * np.cos(w * result.t) + w * np.exp(-a * result.t)) / (a ** 2 + w ** 2)
    np.testing.assert_allclose(result.y[0] / L, i, atol=1e-7)


def test_se_step_on_a_c_is_refused_by_check_and_compile_alike(capsys, tmp_path):
    path = tmp_path / "step_on_c.py"
    path.write_text(HEADER + "def build(V=1.0, Cf=0.5):\n    g = BondGraph('step_on_c')\n"
                    "    V, Cf = g.parameters_from(V=V, Cf=Cf)\n    g.add(Se('src', effort=V * step(0)))\n"
                    "    g.add(C('cap', compliance=Cf))\n    g.connect('src', 'cap')\n    return g\n")
    first = one_error(capsys, "check", str(path), culprit=("'cap'", "'src'"))
    second = one_error(capsys, "compile", str(path), "-o", str(tmp_path / "out.py"), culprit=("'cap'", "'src'"))
    assert first == second
    assert not (tmp_path / "out.py").exists()
    with pytest.raises(CausalityError, match="Dirac"):
        derive(_se_on_c(lambda V, w: V * step(0)))


@pytest.mark.parametrize("effort", [2.0, "V"])
def test_a_constant_se_directly_on_a_c_compiles(capsys, tmp_path, effort):
    """The Ddt of a constant (a number, or a parameter) is zero: check and compile both succeed, the C holds
    Cf V and the source delivers no power (the module has no state at all)."""
    path = tmp_path / "const_on_c.py"
    path.write_text(HEADER + "def build(V=2.0, Cf=0.5):\n    g = BondGraph('const_on_c')\n"
                    "    V, Cf = g.parameters_from(V=V, Cf=Cf)\n"
                    f"    g.add(Se('src', effort={effort}))\n"
                    "    g.add(C('cap', compliance=Cf))\n    g.connect('src', 'cap')\n    return g\n")
    assert main(["check", str(path)]) == 0
    assert main(["compile", str(path), "-o", str(tmp_path / "out.py")]) == 0
    capsys.readouterr()
    from codegen import compile_file

    model = compile_file(path, tmp_path / "again").Model()
    assert model.x0.size == 0 and model.power(0.0, model.x0) == {"in": 0.0, "dissipated": 0.0}
    assert model.energy(model.x0) == pytest.approx(0.5 * 0.5 * 2.0 ** 2)


@pytest.mark.parametrize("method", ["RK45", "DOP853", "BDF", "Radau", "RosenbrockW"])
def test_math_domain_error_inside_rhs_is_one_line_naming_the_element(capsys, tank, method):
    line = one_error(capsys, "run", str(tank), "--method", method, culprit=("outlet", "t = "))
    assert "math domain error" in line


def test_math_domain_error_with_lsoda_is_one_line(capsys, tank):
    one_error(capsys, "run", str(tank), "--method", "LSODA", culprit=("tank", "t = "))


def test_tank_runs_while_it_has_water(capsys, tank):
    code, lines = cli(capsys, "run", str(tank), "--t-end", "1.5")
    assert code == 0, lines


def test_soft_block_zero_density_is_refused(capsys):
    one_error(capsys, "check", str(MODELS / "soft_block.py"), "--set", "rho=0", *SMALL_BLOCK, culprit="rho")


@pytest.mark.parametrize("setting, word", [("Lx=-2", "lengths"), ("nx=0", "divisions"), ("nu=0.5", "nu"),
                                           ("alpha=-1", "alpha")])
def test_soft_block_non_physical_sizes_are_refused(capsys, setting, word):
    one_error(capsys, "check", str(MODELS / "soft_block.py"), *SMALL_BLOCK, "--set", setting, culprit=word)


def test_negative_sizes_are_refused():
    with pytest.raises(BondGraphError, match="size"):
        C("spring", stiffness=1.0, size=-2)
    g = BondGraph("sizes")
    g.add(Se("push", effort=1.0))
    g.add(I("mass", mass=1.0))
    with pytest.raises(BondGraphError, match="size"):
        g.connect("push", "mass", size=-2)


# ---------------------------------------------------------------------------------- unclear messages
def test_blow_up_names_the_state_its_element_and_t(capsys, tmp_path):
    path = tmp_path / "blow_up.py"
    path.write_text(BLOW_UP)
    for method in ("RK45", "LSODA", "RosenbrockW"):
        line = one_error(capsys, "run", str(path), "--method", method, culprit=("t = ",))
        assert "'spring.q'" in line or "'mass.p'" in line, line
        assert "element 'spring'" in line or "element 'mass'" in line, line


def test_blow_up_in_a_sweep_point_names_the_state(capsys, tmp_path):
    path = tmp_path / "blow_up.py"
    path.write_text(BLOW_UP.replace("def build():", "def build(k=1.0):"))
    code, lines = cli(capsys, "sweep", str(path), "--grid", "k=1,2", "--workers", "0")
    assert code == 1, lines
    assert any("element 'spring'" in line or "element 'mass'" in line for line in lines), lines


def test_argparse_errors_are_one_line(capsys):
    one_error(capsys, "run", str(MODELS / "rlc.py"), "--rtol", "x", culprit="--rtol")
    one_error(capsys, "run", str(MODELS / "rlc.py"), "--method", "Euler", culprit="--method")
    one_error(capsys, "frobnicate", culprit="frobnicate")
    code, _ = cli(capsys, "run", "--help")
    assert code == 0


def test_no_python_warning_before_the_error_line(tmp_path):
    path = tmp_path / "warns.py"
    path.write_text(HEADER + "import warnings\n"
                    "def build():\n    warnings.warn('a library complains')\n"
                    "    g = BondGraph('w')\n    g.add(I('m', mass=float('nan')))\n    return g\n")
    proc = run_cli("check", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'m'" in lines[0], lines


def test_a_directory_is_named_as_one(capsys, tmp_path):
    for command in ("run", "compile", "check"):
        one_error(capsys, command, str(tmp_path), culprit="is a directory")


def test_a_non_string_name_says_so(capsys, tmp_path):
    path = tmp_path / "numbered.py"
    path.write_text(HEADER + "def build():\n    g = BondGraph('n')\n    g.add(I(123, mass=1.0))\n    return g\n")
    line = one_error(capsys, "check", str(path), culprit="must be a string, got int 123")
    assert "non-empty" not in line


def test_rhs_guard_passes_finite_results_through(compiled):
    """The guard returns rhs's own array for a finite result (its cost is measured in benchmarks/sphere.py)."""
    module = compiled("chain")
    model = module.Model()
    guard = RhsGuard(model)
    x = model.x0 + 0.01
    dx = guard(0.0, x)
    assert np.array_equal(dx, model.rhs(0.0, x))
    model.rhs = lambda t, x, _dx=dx: _dx  # the very array rhs returned comes back, not a copy
    assert RhsGuard(model)(0.0, x) is dx
    assert guard.failure is None
