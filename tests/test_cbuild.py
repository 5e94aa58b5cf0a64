"""The C compiler driver (codegen/cbuild.py) where there is none: export-fmu says so in one line, and the paper
driver falls back to the numpy rhs (this file runs on every machine; the FMU tests need a compiler)."""

from __future__ import annotations

from pathlib import Path

import pytest

from bondgraph.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_without_a_c_compiler(monkeypatch, tmp_path, capsys):
    import codegen.cbuild
    from bondgraph import paper

    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(codegen.cbuild.shutil, "which", lambda name: None)
    assert main(["export-fmu", str(ROOT / "models" / "rlc.py"), "-o", str(tmp_path / "r.fmu")]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "error: no C compiler found (set CC, or install cc, gcc or clang)"]
    assert not (tmp_path / "r.fmu").exists()
    assert paper._compiler("auto") is None and paper._compiler("python") is None
    with pytest.raises(codegen.cbuild.BuildError):
        paper._compiler("c")


def test_cc_names_a_missing_compiler(monkeypatch):
    from codegen.cbuild import BuildError, find_compiler

    monkeypatch.setenv("CC", "no-such-compiler-anywhere")
    with pytest.raises(BuildError, match=r"^\$CC 'no-such-compiler-anywhere': no such C compiler on PATH$"):
        find_compiler()
