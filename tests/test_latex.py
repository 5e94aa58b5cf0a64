"""Equations where people read them: `equations --format latex` is a standalone document that compiles (where
a TeX engine exists) and stays legible for block-level and large systems; BondGraph and EquationSystem render
as LaTeX in Jupyter (`_repr_latex_`)."""

from __future__ import annotations

import functools
import re
import shutil
import subprocess

import pytest
import sympy as sp

from bondgraph.passes import derive
from bondgraph.latex import Printer, document, width
from bondgraph.language.loader import load_model
from bondgraph.language.symbols import Broadcast, LaneSum, MatVec, Solve, step, t

from .conftest import MODEL_NAMES, MODELS

ENGINES = [e for e in ("pdflatex", "lualatex", "xelatex", "tectonic") if shutil.which(e)]
#: sphere_roll is sphere_drop plus a push and controllers: 10 s more to derive, so among the slow tests only
DOCUMENT_MODELS = [pytest.param(n, marks=pytest.mark.slow) if n == "sphere_roll" else n for n in MODEL_NAMES]


@functools.lru_cache(maxsize=None)
def system_of(name: str):
    """Derived once per test session (the sphere scene takes about 10 s)."""
    return derive(load_model(MODELS / f"{name}.py").graph)


@functools.lru_cache(maxsize=None)
def document_of(name: str) -> str:
    return document(system_of(name))


def strip_escapes(tex: str) -> str:
    return re.sub(r"\\[{}]", "", tex.replace("\\\\", ""))


def check_structure(tex: str) -> None:
    """A complete document: preamble with amsmath, one body, balanced braces and environments."""
    assert tex.startswith("\\documentclass")
    assert "\\usepackage{amsmath" in tex
    assert tex.count("\\begin{document}") == 1 and tex.rstrip().endswith("\\end{document}")
    depth = 0
    for ch in strip_escapes(tex):
        depth += {"{": 1, "}": -1}.get(ch, 0)
        assert depth >= 0, "a '}' closes nothing"
    assert depth == 0, "unbalanced braces"
    stack = []
    for kind, env in re.findall(r"\\(begin|end)\{([^}]*)\}", tex):
        if kind == "begin":
            stack.append(env)
        else:
            assert stack and stack.pop() == env, f"\\end{{{env}}} closes nothing open"
    assert not stack, f"unclosed environments {stack}"


@pytest.mark.parametrize("name", DOCUMENT_MODELS)
def test_document_is_complete_and_legible(name):
    tex = document_of(name)
    check_structure(tex)
    assert "\\section*{State equations}" in tex and "\\section*{Causal assignments}" in tex
    body = tex.split("\\begin{document}")[1]
    rows = [ln for ln in body.splitlines() if "&" in ln]
    assert rows
    for row in rows:  # every printed line fits a page: long expressions are cut and long sums broken
        assert width(re.sub(r"\\tag\*\{.*\}", "", row)) <= 120, row[:200]
    if name == "soft_block":  # an FEM field of 1620 DOFs prints as block-level symbols, not its entries
        assert len(tex) < 6000 and "\\mathsf{block\\_K1}" in tex and "\\mathbf{q}_{\\mathrm{block.stiffness}}" in tex


def test_sphere_scene_document_is_cut_into_auxiliaries():
    tex = document_of("sphere_drop")
    assert len(tex) < 60_000  # the plain sympy printout was 98 kB, with 48 kB on one line
    defined = re.findall(r"\\xi_\{(\d+)\} &?=", tex)
    assert defined and len(defined) == len(set(defined)), "an auxiliary is defined twice"
    first_def = {k: tex.index(f"\\xi_{{{k}}} ") for k in defined}
    for k in defined:  # each auxiliary is defined before it is used
        assert tex.index(f"\\xi_{{{k}}}") == first_def[k]


@pytest.mark.skipif(not ENGINES, reason="no TeX engine (pdflatex, lualatex, xelatex or tectonic) installed")
@pytest.mark.parametrize("name", ["mass_spring_damper", "soft_block", "chain", "sphere_drop"])
def test_document_compiles(name, tmp_path):
    source = tmp_path / f"{name}.tex"
    source.write_text(document_of(name))
    engine = ENGINES[0]
    cmd = [engine, source.name] if engine == "tectonic" else [
        engine, "-interaction=nonstopmode", "-halt-on-error", source.name]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:]
    assert (tmp_path / f"{name}.pdf").stat().st_size > 1000


def test_cli_writes_the_document(tmp_path, capsys):
    from bondgraph.cli import main

    out = tmp_path / "msd.tex"
    assert main(["equations", str(MODELS / "mass_spring_damper.py"), "--format", "latex", "-o", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    check_structure(out.read_text())
    assert main(["equations", str(MODELS / "rlc.py"), "--format", "latex"]) == 0
    check_structure(capsys.readouterr().out)


# ------------------------------------------------------------------------------------------ Jupyter
def test_equation_system_repr_latex():
    text = system_of("mass_spring_damper")._repr_latex_()
    assert text.startswith("$\\displaystyle") and text.endswith("$")
    assert "\\begin{aligned}" in text and "\\end{aligned}" in text
    # in the states themselves: dp/dt = F step(t) - c p/m - k q
    assert "\\dot{p}_{\\mathrm{mass}} &= F\\,\\theta\\left(t\\right) - \\frac{c\\,p_{\\mathrm{mass}}}{m}" in text
    big = system_of("sphere_drop")._repr_latex_()
    assert big.startswith("$") and big.endswith("$") and "\\xi_{1}" in big
    assert "\\tag" not in big  # MathJax's aligned takes no tags
    assert len(big) < 60_000


def test_bond_graph_repr_latex():
    graph = load_model(MODELS / "mass_spring_damper.py").graph
    text = graph._repr_latex_()
    assert text.startswith("$") and text.endswith("$") and "\\begin{array}" in text
    for name in ("force", "velocity", "mass", "spring", "damper"):
        assert f"\\mathrm{{{name}}}" in text
    assert "k = 100" in text
    sphere = load_model(MODELS / "sphere_drop.py").graph._repr_latex_()
    assert "3\\times180" in sphere and "1620" in sphere


def test_bond_graph_repr_latex_of_an_invalid_graph_does_not_raise():
    from bondgraph import BondGraph, I, One, Se

    g = BondGraph("broken")
    g.add(Se("push", effort=1.0))
    g.add(One("j"))
    g.add(I("mass", mass=1.0))
    g.connect("push", "j")
    text = g._repr_latex_()
    assert "not valid" in text and "mass" in text


# ------------------------------------------------------------------------------------------ the printer
def test_printer_shows_block_operators_as_mathematics():
    A, x, y = sp.Symbol("A"), sp.Symbol("x"), sp.Symbol("y")
    p = Printer({"A": "\\mathsf{A}"})
    assert p.doprint(MatVec(A, x + y)) == "\\mathsf{A}\\,\\left(x + y\\right)"
    assert p.doprint(Solve(A, x)) == "\\mathsf{A}^{-1}x"
    assert p.doprint(LaneSum(x)) == "\\sum_{\\mathrm{lanes}} x"
    assert p.doprint(Broadcast(x, 180)) == "\\mathbf{1}_{180}\\,x"
    assert p.doprint(step(0)) == "\\theta\\left(t\\right)"
    assert p.doprint(step(1) * t) == "t\\,\\theta\\left(t - 1\\right)"
