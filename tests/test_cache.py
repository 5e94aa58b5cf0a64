"""The compile cache (bondgraph/cache.py): `run` and `sweep` of a model file reuse a compiled module when the
model's source, its --set overrides and the compiler match, and recompile otherwise; an entry is loaded only
when it verifies; --no-cache compiles afresh; flags that can be checked before a compile are."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from bondgraph import cache, cli

from .conftest import MODELS, ROOT


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    """A cache of this test's own (the suite's is already a temporary folder: tests/conftest.py)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV, str(folder))
    return folder


@pytest.fixture
def model(tmp_path) -> Path:
    """A copy of the mass-spring-damper that a test may edit."""
    folder = tmp_path / "models"
    folder.mkdir()
    target = folder / "msd.py"
    shutil.copy(MODELS / "mass_spring_damper.py", target)
    return target


@pytest.fixture
def compiles(monkeypatch):
    """Counts the compiles (codegen.compile_loaded calls); ``compiles.forbid()`` makes one fail the test."""
    import codegen

    real = codegen.compile_loaded

    class Counter:
        count = 0
        allowed = True

        def forbid(self):
            self.allowed = False

    counter = Counter()

    def counting(*args, **kwargs):
        if not counter.allowed:
            pytest.fail("compiled although the module should have come from the cache (or been refused)")
        counter.count += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(codegen, "compile_loaded", counting)
    return counter


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = cli.main(["run", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def entry_of(cache_dir: Path) -> Path:
    (entry,) = [p for p in (cache_dir / "modules").iterdir() if not p.name.startswith(".")]
    return entry


def test_second_run_reuses_the_compiled_module(cache_dir, model, compiles, capsys):
    code, out, err = run(capsys, str(model), "--t-end", "0.5")
    assert code == 0, err
    assert compiles.count == 1
    assert out.splitlines()[0].startswith("compiled msd.py in ") and "cached for the next run" in out
    first_final = out.splitlines()[-1]
    compiles.forbid()
    code, out, err = run(capsys, str(model), "--t-end", "0.5")
    assert code == 0, err
    assert out.splitlines()[0].startswith("reused compiled module (source hash ")
    assert "compiled msd.py" not in out
    assert out.splitlines()[-1] == first_final  # the same simulation
    assert err == ""
    entry = entry_of(cache_dir)
    assert sorted(p.name for p in entry.iterdir()) == ["entry.json", "msd.py"]  # no bytecode written there
    assert (os.stat(cache_dir).st_mode & 0o777) == 0o700 and (os.stat(entry).st_mode & 0o077) == 0


def test_changed_source_recompiles(cache_dir, model, compiles, capsys):
    assert run(capsys, str(model), "--t-end", "0.1")[0] == 0
    model.write_text(model.read_text().replace("k=100.0", "k=120.0"))
    code, out, err = run(capsys, str(model), "--t-end", "0.1")
    assert code == 0, err
    assert compiles.count == 2 and out.startswith("compiled msd.py")
    assert len([p for p in (cache_dir / "modules").iterdir()]) == 2


def test_changed_set_recompiles_and_each_is_reused(cache_dir, compiles, capsys):
    chain = str(MODELS / "chain.py")
    for n in ("2", "3"):
        code, out, err = run(capsys, chain, "--t-end", "0.1", "--set", f"N={n}")
        assert code == 0 and out.startswith("compiled chain.py"), err
    assert compiles.count == 2
    compiles.forbid()
    for n in ("2", "3"):
        code, out, err = run(capsys, chain, "--t-end", "0.1", "--set", f"N={n}")
        assert code == 0 and out.startswith("reused compiled module"), err


def test_a_changed_sibling_import_changes_the_key(tmp_path):
    folder = tmp_path / "m"
    folder.mkdir()
    (folder / "shared.py").write_text("K = 1.0\n")
    (folder / "top.py").write_text("from shared import K\n\ndef build(k=K):\n    pass\n")
    assert [name for name, _ in cache.model_sources(folder / "top.py")] == ["top.py", "shared.py"]
    before = cache.entry_key(folder / "top.py")
    assert cache.entry_key(folder / "top.py") == before
    (folder / "shared.py").write_text("K = 2.0\n")
    assert cache.entry_key(folder / "top.py") != before
    assert cache.entry_key(folder / "top.py", {"k": "3"}) != cache.entry_key(folder / "top.py")


def test_the_key_covers_the_compiler(tmp_path, monkeypatch, model):
    before = cache.entry_key(model)
    monkeypatch.setattr(cache, "compiler_fingerprint", lambda: "another compiler")
    assert cache.entry_key(model) != before


@pytest.mark.parametrize("damage", ["module edited", "module re-signed", "manifest", "sidecar", "extra file",
                                    "group-writable"])
def test_a_damaged_entry_is_compiled_afresh(cache_dir, compiles, capsys, damage):
    from codegen.ownership import sign_module

    chain = str(MODELS / "chain.py")
    assert run(capsys, chain, "--t-end", "0.1", "--set", "N=2")[0] == 0
    entry = entry_of(cache_dir)
    module, npz = entry / "chain.py", entry / "chain.npz"
    if damage == "module edited":
        module.write_text(module.read_text() + "\nimport os  # planted\n")
    elif damage == "module re-signed":  # a valid digest line, but not the bytes the cache wrote
        body = module.read_text().partition("\n")[2] + "\nPLANTED = True\n"
        module.write_text(sign_module(body))
    elif damage == "manifest":
        (entry / "entry.json").write_text("{")
    elif damage == "sidecar":
        data = bytearray(npz.read_bytes())
        data[len(data) // 2] ^= 0xFF
        npz.write_bytes(bytes(data))
    elif damage == "extra file":
        npz.unlink()  # a module whose sidecar went missing
    elif damage == "group-writable":
        entry.chmod(0o770)
    code, out, err = run(capsys, chain, "--t-end", "0.1", "--set", "N=2")
    assert code == 0, err
    assert compiles.count == 2 and out.startswith("compiled chain.py") and "cached for the next run" in out
    assert err.startswith("warning: compile cache entry ") and "compiling afresh" in err
    assert len(err.splitlines()) == 1
    compiles.forbid()  # the replacement verifies
    code, out, err = run(capsys, chain, "--t-end", "0.1", "--set", "N=2")
    assert code == 0 and out.startswith("reused compiled module") and err == "", err


def test_no_cache_compiles_and_leaves_the_cache_alone(cache_dir, model, compiles, capsys):
    assert run(capsys, str(model), "--t-end", "0.1")[0] == 0
    listing = sorted(p.name for p in (cache_dir / "modules").iterdir())
    code, out, err = run(capsys, str(model), "--t-end", "0.1", "--no-cache")
    assert code == 0, err
    assert compiles.count == 2 and out.startswith("compiled msd.py") and "cached" not in out.splitlines()[0]
    assert sorted(p.name for p in (cache_dir / "modules").iterdir()) == listing


def test_the_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv(cache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "bondgraph"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "bondgraph"


def test_a_cache_folder_of_another_user_is_refused(cache_dir, model, compiles, capsys, monkeypatch):
    cache_dir.mkdir(mode=0o700)
    monkeypatch.setattr(os, "getuid", lambda: os.stat(cache_dir).st_uid + 1)
    code, out, err = run(capsys, str(model), "--t-end", "0.1")
    assert code == 0, err
    assert err.startswith("warning: compile cache ") and "owned by another user" in err
    assert out.startswith("compiled msd.py") and "cached" not in out.splitlines()[0]
    assert not (cache_dir / "modules").exists()


def test_a_shared_writable_cache_folder_is_refused(cache_dir, model, compiles, capsys):
    cache_dir.mkdir(mode=0o700)
    cache_dir.chmod(0o777)
    code, out, err = run(capsys, str(model), "--t-end", "0.1")
    assert code == 0 and "other users may write into it" in err, err
    assert compiles.count == 1 and not (cache_dir / "modules").exists()


def test_animate_with_a_bad_suffix_is_refused_before_compiling(cache_dir, model, compiles, capsys, tmp_path):
    from .test_reliability_files import one_error

    compiles.forbid()
    one_error(capsys, cli.main(["run", str(model), "--animate", str(tmp_path / "x.avi")]), "--animate", "x.avi")
    one_error(capsys, cli.main(["run", str(model), "--time-limit", "0"]), "--time-limit")
    assert not (cache_dir / "modules").exists()  # nothing was even looked up


def test_vtk_without_a_field_is_refused_before_compiling(cache_dir, model, compiles, capsys, tmp_path):
    from .test_reliability_files import one_error

    compiles.forbid()
    one_error(capsys, cli.main(["run", str(model), "--vtk", str(tmp_path / "vtk")]), "--vtk", "no FEM field")


def test_a_bad_scene_setting_is_refused_before_compiling(cache_dir, model, compiles, capsys):
    from .test_reliability_files import one_error

    model.write_text(model.read_text().replace('"rtol": 1e-8', '"rtol": 2.0'))
    compiles.forbid()
    one_error(capsys, cli.main(["run", str(model)]), "SCENE of 'msd.py'", "rtol")
    compiles.allowed = True
    assert cli.main(["run", str(model), "--rtol", "1e-6", "--t-end", "0.1"]) == 0  # the flag stands in for it


def test_sweep_reuses_and_checks_its_flags_first(cache_dir, model, compiles, capsys):
    from .test_reliability_files import one_error

    args = ["sweep", str(model), "--grid", "k=50,100", "--workers", "0", "--t-end", "0.1"]
    assert cli.main(args) == 0
    assert "sweep: compiled msd.py in " in capsys.readouterr().err
    compiles.forbid()
    assert cli.main(args) == 0
    assert "sweep: reused compiled module of msd.py (source hash " in capsys.readouterr().err
    one_error(capsys, cli.main(args + ["--no-cache", "--samples", "1"]), "--samples")
    one_error(capsys, cli.main(args + ["--no-cache", "--collect", "spring.q:at=0.5"]), "at=0.5", "--t-end")
    one_error(capsys, cli.main(args + ["--no-cache", "--time-limit", "-1"]), "--time-limit")


def test_sweep_of_a_structural_grid_uses_one_entry_per_value(cache_dir, compiles, capsys):
    args = ["sweep", str(MODELS / "chain.py"), "--grid", "N=2,3", "--workers", "0", "--t-end", "0.1"]
    assert cli.main(args) == 0 and compiles.count == 2
    capsys.readouterr()
    compiles.forbid()
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert "reused compiled module of chain.py (N=2)" in err and "reused compiled module of chain.py (N=3)" in err


def test_manifest_records_the_files_sha256(cache_dir, model, capsys):
    import hashlib

    assert run(capsys, str(model), "--t-end", "0.1")[0] == 0
    entry = entry_of(cache_dir)
    manifest = json.loads((entry / "entry.json").read_text())
    assert manifest["files"] == {"msd.py": hashlib.sha256((entry / "msd.py").read_bytes()).hexdigest()}
    assert len(manifest["key"]) == 64 and entry.name == manifest["key"][:32]


def test_the_fingerprint_skips_exactly_the_application_layer():
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    layers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]["layers"]
    applications = {name.strip().removeprefix("bondgraph.") for name in layers[0].split(":")}
    assert applications == set(cache.APPLICATIONS)
