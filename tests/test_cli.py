"""The command line end to end, and every kind of bad input: exit 2, one `error:` line, no traceback."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

from .conftest import MODELS, run_cli

HEADER = "import sympy as sp\nimport numpy as np\nfrom bondgraph import *\n"

BAD_MODELS = {
    "dangling_port": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=1.0)); g.add(One("j")); g.add(I("mass", mass=1.0)); g.add(C("spring", stiffness=1.0))
            g.connect("push", "j"); g.connect("j", "mass")
            return g
        """, "spring"),
    "over_connected_port": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=1.0)); g.add(One("j")); g.add(I("mass", mass=1.0))
            g.connect("push", "j"); g.connect("j", "mass"); g.connect("j", "mass")
            return g
        """, "mass"),
    "size_mismatch_at_junction": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=[0, 0, 1.0])); g.add(One("j")); g.add(I("mass", mass=1.0, size=2))
            g.connect("push", "j"); g.connect("j", "mass")
            return g
        """, "'j'"),
    "size_mismatch_on_bond": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=[0, 1.0])); g.add(I("mass", mass=1.0, size=3))
            g.connect("push", "mass")
            return g
        """, "push->mass"),
    "unknown_kind": ("""
        import bondgraph.language.elements
        class Q(bondgraph.language.elements.Element):
            kind = "Q"
        def build():
            g = BondGraph("bad")
            g.add(Q("weird"))
            return g
        """, "Q"),
    "duplicate_name": ("""
        def build():
            g = BondGraph("bad")
            g.add(I("mass", mass=1.0)); g.add(C("mass", stiffness=1.0))
            return g
        """, "mass"),
    "undeclared_symbol": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=sp.Symbol("zeta"))); g.add(I("mass", mass=1.0))
            g.connect("push", "mass")
            return g
        """, "zeta"),
    "negative_mass": ("""
        def build(m=-2.0):
            g = BondGraph("bad")
            m, = g.parameters_from(m=m)
            g.add(Se("push", effort=1.0)); g.add(I("mass", mass=m))
            g.connect("push", "mass")
            return g
        """, "mass"),
    "zero_compliance": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=1.0)); g.add(C("spring", compliance=0))
            g.connect("push", "spring")
            return g
        """, "spring"),
    "effort_sources_conflict": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("a", effort=1.0)); g.add(Se("b", effort=2.0)); g.add(Zero("node")); g.add(C("cap", stiffness=1.0))
            g.connect("a", "node"); g.connect("b", "node"); g.connect("node", "cap")
            return g
        """, "'node'"),
    "flow_sources_conflict": ("""
        def build():
            g = BondGraph("bad")
            g.add(Sf("a", flow=1.0)); g.add(Sf("b", flow=2.0)); g.add(One("j")); g.add(R("r", r=1.0))
            g.connect("a", "j"); g.connect("b", "j"); g.connect("j", "r")
            return g
        """, "'j'"),
    "nonlinear_derivative_causality_not_monotone": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=1.0)); g.add(One("j")); g.add(I("m1", mass=1.0))
            g.add(I("m2", flow=lambda p: p**2 - p, energy=lambda p: p**3 / 3 - p**2 / 2))
            g.connect("push", "j"); g.connect("j", "m1"); g.connect("j", "m2")
            return g
        """, "m2"),
    "resistor_not_invertible": ("""
        def build():
            g = BondGraph("bad")
            g.add(Se("push", effort=1.0)); g.add(R("r", effort=lambda f: f**3))
            g.connect("push", "r")
            return g
        """, "'r'"),
    "selection_map_forced_backwards": ("""
        def build():
            g = BondGraph("bad")
            g.add(C("cap", stiffness=1.0, size=2)); g.add(Zero("j")); g.add(TF("pick", [[1, 0]]))
            g.add(Sf("wall", flow=0.5))
            g.connect("j", "cap"); g.connect("j", "pick"); g.connect("pick", "wall")
            return g
        """, "pick"),
    "no_build": ("""
        x = 1
        """, "build"),
    "syntax_error": ("""
        def build(:
        """, "syntax"),
    "build_raises": ("""
        def build():
            return 1 / 0
        """, "ZeroDivisionError"),
}


def _write(tmp_path: Path, name: str, body: str) -> Path:
    path = tmp_path / f"{name}.py"
    path.write_text(HEADER + textwrap.dedent(body))
    return path


def assert_clean_error(proc, *fragments: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for fragment in fragments:
        assert fragment.lower() in lines[0].lower(), (fragment, lines[0])


@pytest.mark.parametrize("case", sorted(BAD_MODELS))
@pytest.mark.parametrize("command", ["check", "compile"])
def test_bad_model_gives_one_line_error(tmp_path, case, command):
    body, fragment = BAD_MODELS[case]
    path = _write(tmp_path, case, body)
    args = [command, str(path)] + (["-o", str(tmp_path / "out.py")] if command == "compile" else [])
    assert_clean_error(run_cli(*args), fragment)
    assert not (tmp_path / "out.py").exists()


@pytest.mark.parametrize("setting, fragment", [
    ("nonsense=1", "nonsense"),  # unknown
    ("m=abc", "m"),  # non-numeric
    ("m=-1", "mass"),  # non-physical
    ("c=-0.1", "damper"),
    ("m", "NAME=VALUE"),
])
def test_bad_parameter_override(setting, fragment):
    assert_clean_error(run_cli("check", str(MODELS / "mass_spring_damper.py"), "--set", setting), fragment)


def test_several_overrides_after_one_set(tmp_path):
    """`--set m=2 k=50` is `--set m=2 --set k=50`."""
    one, two = tmp_path / "one.py", tmp_path / "two.py"
    assert run_cli("compile", str(MODELS / "mass_spring_damper.py"), "--set", "m=2", "k=50",
                   "-o", str(one)).returncode == 0
    assert run_cli("compile", str(MODELS / "mass_spring_damper.py"), "--set", "m=2", "--set", "k=50",
                   "-o", str(two)).returncode == 0
    assert one.read_bytes() == two.read_bytes() and b"with k=50.0, m=2.0" in one.read_bytes()


def test_zero_compliance_override():
    assert_clean_error(run_cli("check", str(MODELS / "rlc.py"), "--set", "C_farad=0"), "capacitor")


def test_generated_module_rejects_bad_runtime_parameters(tmp_path):
    out = tmp_path / "msd.py"
    assert run_cli("compile", str(MODELS / "mass_spring_damper.py"), "-o", str(out)).returncode == 0
    assert_clean_error(run_cli("run", str(out), "--set", "m=-3"), "mass")
    assert_clean_error(run_cli("run", str(out), "--set", "zzz=1"), "zzz")
    assert_clean_error(run_cli("run", str(out), "--set", "k=soft"), "k")


def test_structural_parameter_needs_recompile(compiled):
    mod = compiled("chain")
    with pytest.raises(mod.ParameterError, match="N"):
        mod.Model(N=20)
    assert len(mod.Model(k=50.0).x0) == 20


def test_blow_up_is_reported(tmp_path):
    path = _write(tmp_path, "explode", """
        def build():
            g = BondGraph("explode")
            g.add(I("mass", mass=1.0)); g.add(C("spring", effort=lambda q: -q**3)); g.add(One("j"))
            g.connect("j", "mass"); g.connect("j", "spring")
            g.set_initial("spring", 1.0)
            return g
        SCENE = {"t_end": 10.0}
        """)
    assert_clean_error(run_cli("run", str(path)), "simulation failed")


def test_compile_refuses_to_overwrite_user_file(tmp_path):
    target = tmp_path / "mine.py"
    target.write_text("# my own notes\n")
    assert_clean_error(run_cli("compile", str(MODELS / "rlc.py"), "-o", str(target)), "--force")
    assert target.read_text() == "# my own notes\n"
    assert run_cli("compile", str(MODELS / "rlc.py"), "-o", str(target), "--force").returncode == 0
    assert "Generated by bondgraph" in target.read_text()


def test_compile_run_end_to_end(tmp_path):
    out = tmp_path / "gen" / "chain.py"
    proc = run_cli("compile", str(MODELS / "chain.py"), "-o", str(out), "--set", "N=25")
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and out.with_suffix(".npz").exists()
    results, plot = tmp_path / "res.npz", tmp_path / "plot.png"
    proc = run_cli("run", str(out), "--t-end", "2", "--method", "BDF", "--out", str(results), "--plot", str(plot))
    assert proc.returncode == 0, proc.stderr
    data = np.load(results)
    assert data["y"].shape == (50, data["t"].size)
    assert json.loads(str(data["stats"]))["method"] == "BDF"
    assert plot.stat().st_size > 1000


def test_run_model_file_directly_with_override(tmp_path):
    proc = run_cli("run", str(MODELS / "mass_spring_damper.py"), "--set", "k=400", "--t-end", "30",
                   "--out", str(tmp_path / "r.npz"))
    assert proc.returncode == 0, proc.stderr
    y = np.load(tmp_path / "r.npz")["y"]
    assert abs(y[1, -1] - 1.0 / 400) < 1e-4  # settles at F / k


def test_check_reports_each_bond():
    proc = run_cli("check", str(MODELS / "rr_loop.py"))
    assert proc.returncode == 0, proc.stderr
    for bond in ("source->series", "series->R1", "mid->R2", "branch->cap"):
        assert bond in proc.stdout
    assert "algebraic loop" in proc.stdout.lower()


@pytest.mark.parametrize("fmt", ["text", "latex", "json"])
def test_equations_formats(fmt):
    proc = run_cli("equations", str(MODELS / "point_mass_3d.py"), "--format", fmt)
    assert proc.returncode == 0, proc.stderr
    if fmt == "json":
        data = json.loads(proc.stdout)
        assert data["n_states"] == 6
        forms = {row["target"]: row["form"] for group in data["assignments"] for row in group["equations"]}
        assert forms["e_spring"] == "vector"  # a vector bond prints as one vector equation
    elif fmt == "latex":
        assert proc.stdout.startswith("\\documentclass") and "\\end{document}" in proc.stdout
    else:
        assert "e_spring = k*q_spring" in proc.stdout
        assert "e_spring_0" not in proc.stdout


def test_help_lists_commands():
    proc = run_cli("--help")
    for command in ("compile", "equations", "run", "check"):
        assert command in proc.stdout


def test_run_says_which_error_class_its_settings_were_chosen_for():
    from bondgraph.cli import accuracy_note

    scene = {"method": "RosenbrockW", "rtol": 1e-4, "atol": 1e-7, "accuracy": "CM within 0.1 mm"}
    assert accuracy_note(scene, "RosenbrockW", 1e-4, 1e-7) == "error class: CM within 0.1 mm"
    assert "not the scene's default" in accuracy_note(scene, "RK45", 1e-4, 1e-7)
    assert "not measured" in accuracy_note({}, "RK45", 1e-6, 1e-9)
    assert accuracy_note(scene, "RosenbrockW", 1e-4, 1e-7, changed=["nx"]).startswith(
        "error class: not measured with nx set; the scene's defaults were measured for: CM within 0.1 mm")
    proc = run_cli("run", str(MODELS / "mass_spring_damper.py"), "--t-end", "1", "--method", "RosenbrockW")
    assert proc.returncode == 0, proc.stderr
    assert "with RosenbrockW" in proc.stdout and "error class:" in proc.stdout


def test_run_of_a_scene_prints_its_outputs_with_units():
    """Issue 18: a run of an FEM scene ends with the scene's outputs (CM in mm, indentation, contact count),
    not the first states of the block."""
    from ._coarse import coarse_module_path

    proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.02", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    summary = proc.stdout.split("error class:")[1].split("\n", 1)[1]
    assert summary.startswith("outputs at t = 0.02 s: cm = (100, 20, ")
    for shown in (") mm;", "indentation = ", " mm;", "contact_count = ", "contact_area = ", " mm^2",
                  "contact_forces (sum of ", " N"):
        assert shown in summary, shown
    assert "final state" not in proc.stdout and "block.inertia" not in proc.stdout
    assert len(summary.splitlines()) <= 5


def test_run_of_a_model_without_outputs_prints_its_states(tmp_path):
    proc = run_cli("run", str(MODELS / "mass_spring_damper.py"), "--t-end", "1")
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("final state at t = 1 s: mass.p = ") and "; spring.q = " in last
    model = tmp_path / "msd_units.py"
    source = (MODELS / "mass_spring_damper.py").read_text()
    model.write_text(source.replace('"plot": ["spring.q", "mass.p"]}',
                                    '"plot": ["spring.q", "mass.p"], "units": {"spring.q": ["m", "mm"]}}'))
    proc = run_cli("run", str(model), "--t-end", "30", "--set", "k=400", "--plot", str(tmp_path / "p.png"))
    assert proc.returncode == 0, proc.stderr
    assert "; spring.q = 2.50" in proc.stdout and " mm\n" in proc.stdout  # F / k = 2.5 mm
    assert (tmp_path / "p.png").exists()


def test_bad_scene_units_and_plot_names_are_refused_before_the_run(tmp_path):
    source = (MODELS / "mass_spring_damper.py").read_text()
    bad_unit = tmp_path / "bad_unit.py"
    bad_unit.write_text(source.replace('"plot": ["spring.q", "mass.p"]}',
                                       '"plot": ["spring.q"], "units": {"spring.q": ["m", "furlong"]}}'))
    proc = run_cli("run", str(bad_unit))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and not proc.stdout
    assert proc.stderr.startswith("error: 'bad_unit.py': SCENE['units'] of 'spring.q': cannot show 'm' in 'furlong'")
    bad_plot = tmp_path / "bad_plot.py"
    bad_plot.write_text(source.replace('"plot": ["spring.q", "mass.p"]', '"plot": ["spring.x"]'))
    proc = run_cli("run", str(bad_plot), "--plot", str(tmp_path / "p.png"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "error: --plot: SCENE['plot'] names unknown state(s): spring.x" in proc.stderr
    assert "simulated" not in proc.stdout and not (tmp_path / "p.png").exists()
