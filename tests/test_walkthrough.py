"""The walkthrough in docs/ runs as a script, and its notebook holds the same cells (valid nbformat 4).

Regenerate the notebook after editing the script: ``python -m tests.test_walkthrough``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from .conftest import ROOT

SCRIPT = ROOT / "docs" / "walkthrough.py"
NOTEBOOK = ROOT / "docs" / "walkthrough.ipynb"


def cells_of(source: str) -> list[tuple[str, str]]:
    """("markdown" | "code", text) for each ``# %%`` cell of a percent-format script."""
    cells: list[tuple[str, list[str]]] = []
    for line in source.splitlines():
        if line.startswith("# %%"):
            cells.append(("markdown" if "[markdown]" in line else "code", []))
        elif cells:
            cells[-1][1].append(line)
    out = []
    for kind, lines in cells:
        if kind == "markdown":
            lines = [ln[2:] if ln.startswith("# ") else ln.lstrip("#") for ln in lines]
        text = "\n".join(lines).strip("\n")
        out.append((kind, text))
    return out


def notebook_of(source: str) -> dict:
    """An nbformat-4 notebook (no outputs) with the script's cells."""
    cells = []
    for i, (kind, text) in enumerate(cells_of(source)):
        lines = text.splitlines(keepends=True)
        cell = {"cell_type": kind, "id": f"cell-{i}", "metadata": {}, "source": lines}
        if kind == "code":
            cell.update(execution_count=None, outputs=[])
        cells.append(cell)
    return {"cells": cells, "metadata": {"kernelspec": {"display_name": "Python 3", "language": "python",
                                                        "name": "python3"},
                                         "language_info": {"name": "python"}},
            "nbformat": 4, "nbformat_minor": 5}


def test_walkthrough_script_runs(tmp_path):
    env = {**os.environ, "WALKTHROUGH_OUT": str(tmp_path), "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "largest deviation from the closed form" in r.stdout
    for name in ("mass_spring_damper.svg", "mass_spring_damper.png", "mass_spring_damper.tex",
                 "mass_spring_damper.py", "mass_spring_damper_response.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "mass_spring_damper.tex").read_text().startswith("\\documentclass")


def test_notebook_is_the_script_in_nbformat_4():
    notebook = json.loads(NOTEBOOK.read_text())
    assert notebook["nbformat"] == 4 and notebook["nbformat_minor"] >= 4
    for cell in notebook["cells"]:
        assert cell["cell_type"] in ("markdown", "code") and isinstance(cell["metadata"], dict)
        assert isinstance(cell["id"], str) and 0 < len(cell["id"]) <= 64
        assert isinstance(cell["source"], list) and all(isinstance(s, str) for s in cell["source"])
        if cell["cell_type"] == "code":
            assert cell["execution_count"] is None and cell["outputs"] == []
    assert notebook == notebook_of(SCRIPT.read_text()), "regenerate it: python -m tests.test_walkthrough"
    assert {c["cell_type"] for c in notebook["cells"]} == {"markdown", "code"}


if __name__ == "__main__":
    NOTEBOOK.write_text(json.dumps(notebook_of(SCRIPT.read_text()), indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {NOTEBOOK}")
