"""Default runs write into the git-ignored out/ folder; only --docs (``./run.sh docs``) rewrites the tracked
docs/figures/ and docs/benchmarks/, so ``./run.sh``, ``./run.sh test`` and a quick benchmark leave
``git status`` clean."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from .conftest import ROOT


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def checkout():
    """Skip where the project is not a git checkout (an unpacked sdist, say)."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    top = git("rev-parse", "--show-toplevel")
    if top.returncode or top.stdout.strip() != str(ROOT):
        pytest.skip("not a git checkout of this project")


def default_folders():
    from benchmarks import common

    from bondgraph import paper

    return {"paper": (paper.OUT, paper.DOCS), "bench": (common.DEFAULT_OUT, common.DOCS)}


@pytest.mark.parametrize("job", ["paper", "bench"])
def test_default_outputs_are_git_ignored_and_docs_tracked(checkout, job):
    out, docs = (folder.relative_to(ROOT) for folder in default_folders()[job])
    assert git("check-ignore", "-q", str(out / "case1.json")).returncode == 0, f"{out} is not git-ignored"
    assert git("ls-files", "--", str(out)).stdout == "", f"{out} holds tracked files"
    assert git("ls-files", "--", str(docs)).stdout, f"{docs} should hold the tracked copies"


def test_paper_writes_out_by_default_and_docs_on_request(tmp_path, monkeypatch, capsys):
    from bondgraph import paper

    monkeypatch.setattr(paper, "OUT", tmp_path / "out")
    monkeypatch.setattr(paper, "DOCS", tmp_path / "docs")
    monkeypatch.setattr(paper, "run_case", lambda case, t_end=None, progress=None, **_: (None, None))
    monkeypatch.setattr(paper, "measure", lambda case, model, result: {"first_impact_indentation_mm": 7.7})
    monkeypatch.setattr(paper, "figures", lambda case, model, result, out: [])
    assert paper.main([]) == 0
    assert (tmp_path / "out" / "case1.json").exists() and not (tmp_path / "docs").exists()
    assert paper.main(["--docs", "--case", "2"]) == 0
    assert (tmp_path / "docs" / "case2.json").exists()
    # a shortened run never replaces the tracked numbers
    assert paper.main(["--docs", "--t-end", "0.1"]) == 2
    assert "--docs" in capsys.readouterr().err


def test_paper_set_passes_parameters_and_auto_falls_back_to_numpy_for_a_newton_loop(tmp_path, monkeypatch,
                                                                                     capsys):
    from bondgraph import paper
    from codegen.cprinter import NoNewtonInC

    calls = []

    def run_case(case, t_end=None, compiler=None, overrides=None, **_):
        calls.append((compiler, overrides))
        if compiler is not None:
            raise NoNewtonInC("the C backend has no Newton solve yet: the nonlinear algebraic loop through x")
        return None, None

    monkeypatch.setattr(paper, "run_case", run_case)
    monkeypatch.setattr(paper, "_compiler", lambda kernel: None if kernel == "python" else "cc")
    monkeypatch.setattr(paper, "measure", lambda case, model, result: {"first_impact_indentation_mm": 7.7})
    monkeypatch.setattr(paper, "figures", lambda case, model, result, out: [])
    out = str(tmp_path / "out")
    assert paper.main(["--out", out, "--set", "stick_law=kelvin-voigt", "--set", "c_t=1"]) == 0
    assert calls == [("cc", {"stick_law": "kelvin-voigt", "c_t": "1"}), (None, {"stick_law": "kelvin-voigt",
                                                                              "c_t": "1"})]
    assert "computing rhs with the numpy module" in capsys.readouterr().err
    assert paper.main(["--out", out, "--kernel", "c", "--set", "stick_law=kelvin-voigt"]) == 2  # asked for C
    assert "no Newton solve" in capsys.readouterr().err
    assert paper.main(["--docs", "--set", "c_t=1"]) == 2  # the tracked numbers are the defaults'
    assert paper.main(["--out", out, "--set", "c_t"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def test_bench_writes_out_by_default_and_docs_on_request(tmp_path, monkeypatch):
    from benchmarks import __main__ as bench
    from benchmarks import chain, common

    monkeypatch.setattr(common, "DEFAULT_OUT", tmp_path / "out")
    monkeypatch.setattr(common, "DOCS", tmp_path / "docs")
    monkeypatch.setattr(common, "_out", common._out)  # restored after the test
    monkeypatch.setattr(chain, "run", lambda quick: f"# chain, quick={quick}\n")
    bench.main(["chain", "--quick"])
    assert (tmp_path / "out" / "chain.md").read_text() == "# chain, quick=True\n"
    assert not (tmp_path / "docs").exists()
    bench.main(["chain", "--docs"])
    assert (tmp_path / "docs" / "chain.md").read_text() == "# chain, quick=False\n"
    with pytest.raises(SystemExit):  # smoke numbers never go into the tracked reports
        bench.main(["chain", "--quick", "--docs"])


@pytest.mark.slow
def test_quick_benchmark_leaves_git_status_clean(checkout):
    """The real ``./run.sh bench chain --quick`` (about 20 s): it writes out/benchmarks/chain.md and nothing
    git sees."""
    before = git("status", "--porcelain").stdout
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "chain", "--quick"], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (ROOT / "out" / "benchmarks" / "chain.md").exists()
    assert git("status", "--porcelain").stdout == before


def test_paper_help_and_progress(tmp_path, monkeypatch, capsys):
    """`python -m bondgraph.paper --help` gives its whole description and every option's help; --progress
    (default: when stderr is a terminal) reaches the simulation."""
    from bondgraph import paper

    with pytest.raises(SystemExit):
        paper.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "write Figs. 4-7, the contact-force map and the measured figures." in text
    assert "--case" in text and "the sphere dropped on the block" in text and "out/figures" in text
    seen = []
    monkeypatch.setattr(paper, "OUT", tmp_path / "out")
    monkeypatch.setattr(paper, "run_case",
                        lambda case, t_end=None, progress=None, **_: seen.append(progress) or (None, None))
    monkeypatch.setattr(paper, "measure", lambda case, model, result: {})
    monkeypatch.setattr(paper, "figures", lambda case, model, result, out: [])
    assert paper.main(["--progress"]) == 0 and paper.main(["--no-progress"]) == 0
    assert seen == [True, False]
