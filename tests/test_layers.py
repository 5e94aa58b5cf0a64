"""The layers of pyproject.toml's import-linter contracts hold: applications > code generation > passes >
components > language > runtime, function-level imports included, and the core imports no plotting, Dask
or mesh I/O."""

from __future__ import annotations

import subprocess
import sys

from .conftest import ROOT


def test_import_contracts_hold():
    proc = subprocess.run([sys.executable, "-c", "import sys; from importlinter.cli import lint_imports; "
                           "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True))"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout, proc.stdout


def test_every_module_has_a_layer():
    """A new module of bondgraph/ cannot escape the contract by not being listed."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    listed = {name.strip() for layer in config["layers"] for name in layer.split(":")}
    modules = {f"bondgraph.{p.stem if p.is_file() else p.name}" for p in (ROOT / "bondgraph").iterdir()
               if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()}
    assert modules <= listed, sorted(modules - listed)
