"""The runtime package and what a generated module needs at run time: numpy, scipy and bondgraph_runtime
only, or numpy and scipy only once `compile --standalone` inlined the runtime."""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import bondgraph_runtime
from bondgraph_runtime import load_module
from codegen import StandaloneError, inline_runtime

from .conftest import GENERATED, MODEL_NAMES, ROOT, run_cli

#: What a generated module may not import, directly or through the runtime.
COMPILER = ("bondgraph", "codegen", "sympy", "networkx", "jinja2", "matplotlib", "dask", "distributed",
            "meshio", "PIL", "cloudpickle")

#: A script run in a fresh interpreter: block ``blocked`` (top-level packages), import each module given
#: and print, per module, rhs at x0, the energy and a short simulation's end state as JSON.
_PROBE = """
import importlib.abc, importlib.util, json, sys
blocked = set({blocked!r})
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in blocked:
            raise ImportError(f"blocked: {{name}}")
sys.meta_path.insert(0, Block())
out = {{}}
for name, path in {modules!r}:
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    model = module.Model()
    x0 = model.x0
    result = model.simulate(1e-5, method="RK45", rtol=1e-6, atol=1e-9)
    out[name] = {{"rhs": model.rhs(0.0, x0).tolist(), "energy": model.energy(x0),
                 "end": result.y[:, -1].tolist(), "loaded": sorted(k for k in sys.modules if k.split(".")[0] in blocked)}}
print(json.dumps(out))
"""


def _probe(modules, blocked):
    script = _PROBE.format(blocked=sorted(blocked), modules=[(name, str(path)) for name, path in modules])
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def standalone_copies(tmp_path_factory):
    """Every generated module, inlined, in a folder of its own (beside a copy of its sidecar)."""
    folder = tmp_path_factory.mktemp("standalone")
    for name in MODEL_NAMES:
        (folder / f"{name}.py").write_text(inline_runtime((GENERATED / f"{name}.py").read_text()))
        if (GENERATED / f"{name}.npz").exists():
            shutil.copy(GENERATED / f"{name}.npz", folder / f"{name}.npz")
    return folder


def test_every_generated_module_runs_with_the_compiler_blocked(standalone_copies):
    """Each module of generated/ imports, evaluates and integrates with the compiler's packages and its
    heavy dependencies blocked; its standalone form does so with the runtime package blocked too, and gives
    the same numbers bit for bit."""
    packaged = _probe([(n, GENERATED / f"{n}.py") for n in MODEL_NAMES], COMPILER)
    alone = _probe([(n, standalone_copies / f"{n}.py") for n in MODEL_NAMES], COMPILER + ("bondgraph_runtime",))
    for name in MODEL_NAMES:
        assert alone[name] == packaged[name], name
        assert np.all(np.isfinite(packaged[name]["rhs"])), name


def test_imports_of_a_generated_module(standalone_copies):
    """A generated module imports numpy, scipy and the runtime; its standalone form numpy and scipy (and the
    standard library) only."""
    stdlib = set(sys.stdlib_module_names)
    for name in MODEL_NAMES:
        packaged = _top_imports((GENERATED / f"{name}.py").read_text())
        assert packaged - stdlib == {"numpy", "scipy", "bondgraph_runtime"}, (name, packaged)
        alone = _top_imports((standalone_copies / f"{name}.py").read_text())
        assert alone - stdlib == {"numpy", "scipy"}, (name, alone)


def _top_imports(text):
    imported = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:  # a relative import stays in the package
            imported.add(node.module.split(".")[0])
    return imported


def test_the_runtime_imports_nothing_of_the_compiler():
    stdlib = set(sys.stdlib_module_names)
    folder = ROOT / "bondgraph_runtime"
    for path in folder.glob("*.py"):
        assert _top_imports(path.read_text()) - stdlib <= {"numpy", "scipy"}, path.name


def test_runtime_version_check():
    major, minor = (int(p) for p in bondgraph_runtime.VERSION.split(".")[:2])
    bondgraph_runtime.require(f"{major}.{minor}")
    bondgraph_runtime.require(f"{major}.0")
    for wanted in (f"{major + 1}.0", f"{major}.{minor + 1}"):
        with pytest.raises(ImportError, match="recompile"):
            bondgraph_runtime.require(wanted)


def test_a_module_for_another_runtime_says_so_on_import(tmp_path):
    text = (GENERATED / "mass_spring_damper.py").read_text()
    major = int(bondgraph_runtime.VERSION.split(".")[0])
    target = tmp_path / "future.py"
    target.write_text(text.replace(f"require('{major}.", f"require('{major + 1}.", 1))
    with pytest.raises(ImportError, match=f"compiled for bondgraph runtime {major + 1}"):
        load_module(target)
    with pytest.raises(StandaloneError, match="compiled for"):
        inline_runtime(target.read_text())


def test_inlining_refuses_what_it_cannot_inline():
    alone = inline_runtime((GENERATED / "rlc.py").read_text())
    with pytest.raises(StandaloneError, match="standalone already"):
        inline_runtime(alone)
    with pytest.raises(StandaloneError, match="digest line"):
        inline_runtime("import numpy\n")


def test_compile_standalone(tmp_path):
    """`compile --standalone` writes the inlined module; it is the compiler's own (a second compile replaces
    it without --force) and its rhs equals the packaged module's."""
    target = tmp_path / "quarter_car.py"
    for _ in range(2):
        proc = run_cli("compile", "models/quarter_car.py", "--standalone", "-o", str(target))
        assert proc.returncode == 0, proc.stderr
    text = target.read_text()
    assert "bondgraph_runtime" not in _top_imports(text) and "Needs only numpy and scipy" in text
    alone, packaged = load_module(target).Model(), load_module(GENERATED / "quarter_car.py").Model()
    x = packaged.x0 + 0.01
    assert np.array_equal(alone.rhs(0.3, x), packaged.rhs(0.3, x))
    assert len(text.splitlines()) > len((GENERATED / "quarter_car.py").read_text().splitlines()) + 500


def test_mass_spring_damper_module_is_short():
    """The module holds its model only: the runtime lives in the package."""
    assert len((GENERATED / "mass_spring_damper.py").read_text().splitlines()) <= 300


def test_runtime_globals_read_off_the_source_are_the_imported_ones():
    """names.py reserves the runtime's module-level names from their source; importing each file binds the same."""
    import importlib

    from bondgraph_runtime.source import SOURCE_FILES, runtime_globals

    imported = set()
    for file in SOURCE_FILES:
        module = importlib.import_module(f"bondgraph_runtime.{file[:-3]}")
        imported.update(name for name in vars(module) if not name.startswith("__"))
    assert runtime_globals() == imported


def test_the_package_exports_load_on_first_use():
    """A compile imports the package without its integrators; each export, asked for, is the file's own."""
    probe = ("import sys, bondgraph_runtime; import codegen, bondgraph.cli; "
             "print(int('scipy.integrate' in sys.modules)); "
             "from bondgraph_runtime import simulate, RKC; print(simulate.__module__, RKC.__module__)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.split() == ["0", "bondgraph_runtime.simulation", "bondgraph_runtime.rkc"]
    assert sorted(bondgraph_runtime.__all__) == sorted(set(bondgraph_runtime.__all__))
    for name in bondgraph_runtime.__all__:
        assert getattr(bondgraph_runtime, name) is not None
