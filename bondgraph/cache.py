"""The compile cache: ``run`` and ``sweep`` of a model file, and ``python -m bondgraph.paper``, reuse the module a
previous compile wrote when nothing that shapes it has changed.

An entry is keyed by a sha256 over

* the model file's bytes and those of the sibling files it imports (``from sphere_drop import K_N``: found
  by reading its import statements, recursively), with the file's folder and name (they are printed into the
  module's header);
* the ``--set`` overrides given to ``build()`` (as text, sorted by name) and any compile flags;
* the compiler itself: every ``.py`` file and template of the ``bondgraph`` (less its application layer:
  the CLI, sweeps, plots, ...), ``codegen`` and ``bondgraph_runtime`` packages, the Python version and the
  versions of the libraries the compiler's output depends on (sympy, numpy, scipy, networkx, jinja2),
  hashed once per process.

It lives in ``$BONDGRAPH_CACHE_DIR``, else ``$XDG_CACHE_HOME/bondgraph``, else ``~/.cache/bondgraph``, as
``modules/<key>/`` holding ``<name>.py``, its ``<name>.npz`` sidecar (if any) and ``entry.json`` (the key and
the sha256 of each file). An entry is written into a temporary folder beside the others and renamed into
place, so a module and its sidecar appear together or not at all.

An entry is code that will be imported, so it is loaded only when it verifies: the cache folder and the entry
are owned by this user and writable by no one else (the folders are created 0o700; one owned by another user
is refused, with a warning, and the model is compiled without the cache), ``entry.json`` names this key, each
file matches its recorded sha256, the module's own digest line verifies and the sidecar's key matches its
arrays. An entry that fails any of these is compiled afresh and replaced. A data file the model reads, or a
module it imports from outside its folder (other than the compiler's), is not part of the key: after changing
one, run with ``--no-cache``.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import hashlib
import importlib.util
import json
import os
import re
import shutil
import stat
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from .language.errors import BondGraphError
from .language.names import one_line

ENV = "BONDGRAPH_CACHE_DIR"
ENTRY_FORMAT = 1
MANIFEST = "entry.json"
#: The packages whose source is the compiler (a model file may import any of them) ...
PACKAGES = ("bondgraph", "codegen", "bondgraph_runtime")
#: ... less the application layer (pyproject.toml's first layer; tests/test_cache.py keeps the two equal):
#: the layers below it may not import it, so it cannot change what is compiled, and editing the CLI keeps
#: the cache.
APPLICATIONS = ("cli", "cache", "sweep", "_sweep_worker", "paper", "paper_bounds", "plots", "draw", "vtk", "animate",
                "meshdata", "report", "latex", "rows", "outputs")
#: Libraries whose version can change the generated text or the sidecar's arrays.
LIBRARIES = ("sympy", "numpy", "scipy", "networkx", "jinja2")

_SOURCE_HASH = re.compile(r"^SOURCE_HASH = '([0-9a-f]+)'$", re.M)


def cache_dir() -> Path:
    """Where entries live: $BONDGRAPH_CACHE_DIR, else $XDG_CACHE_HOME/bondgraph, else ~/.cache/bondgraph."""
    chosen = os.environ.get(ENV)
    if chosen:
        return Path(chosen).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "bondgraph"


@functools.lru_cache(maxsize=None)
def compiler_fingerprint() -> str:
    """sha256 over the compiler's own source files and templates, the Python version and the library
    versions (computed once per process: a few hundred files)."""
    from importlib import metadata

    digest = hashlib.sha256(f"python {sys.version_info[0]}.{sys.version_info[1]}\n".encode())
    for name in LIBRARIES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "absent"
        digest.update(f"{name} {version}\n".encode())
    for package in PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(next(iter(spec.submodule_search_locations)))
        files = sorted(p for p in root.rglob("*") if p.suffix in (".py", ".j2") and p.is_file()
                       and "__pycache__" not in p.parts
                       and not (package == "bondgraph" and p.parent == root and p.stem in APPLICATIONS))
        for path in files:
            digest.update(f"{package}/{path.relative_to(root).as_posix()}\0".encode())
            digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _sibling_imports(source: bytes, folder: Path) -> list[Path]:
    """The files in ``folder`` that a model's import statements name (a module ``name.py`` or a package
    ``name/``); an unparsable file names none (compiling it reports the syntax error)."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return []
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    found = []
    for name in sorted(names):
        if (folder / f"{name}.py").is_file():
            found.append(folder / f"{name}.py")
        elif (folder / name / "__init__.py").is_file():
            found.extend(sorted(p for p in (folder / name).rglob("*.py") if "__pycache__" not in p.parts))
    return found


def model_sources(path: Path) -> list[tuple[str, bytes]]:
    """The model file and the sibling files it imports, recursively: (name relative to its folder, bytes)."""
    path = Path(path)
    folder = path.resolve().parent
    seen: dict[Path, bytes] = {}
    todo = [path.resolve()]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        data = current.read_bytes()
        seen[current] = data
        todo.extend(p.resolve() for p in _sibling_imports(data, current.parent) if p.resolve() not in seen)
    first = path.resolve()
    ordered = [first] + sorted(p for p in seen if p != first)
    return [(p.relative_to(folder).as_posix() if p.is_relative_to(folder) else p.name, seen[p]) for p in ordered]


def entry_key(path: Path, overrides: dict[str, str] | None = None, flags: dict[str, Any] | None = None) -> str:
    """The cache key of a model file compiled with ``overrides`` (--set text) and ``flags``."""
    path = Path(path)
    material = {
        "format": ENTRY_FORMAT,
        "compiler": compiler_fingerprint(),
        "model": f"{path.resolve().parent.name}/{path.name}",
        "sources": [[name, hashlib.sha256(data).hexdigest()] for name, data in model_sources(path)],
        "overrides": sorted((str(k), str(v)) for k, v in (overrides or {}).items()),
        "flags": sorted((str(k), repr(v)) for k, v in (flags or {}).items()),
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------------------------------------ trust
def folder_problem(path: Path) -> str | None:
    """None when ``path`` is a folder of this user's that no one else may write into; otherwise why not."""
    try:
        info = path.stat()
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    if not stat.S_ISDIR(info.st_mode):
        return "it is not a directory"
    if not hasattr(os, "getuid"):  # not POSIX: no owners or mode bits to check
        return None
    if info.st_uid != os.getuid():
        return f"it is owned by another user (uid {info.st_uid})"
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "other users may write into it (chmod go-w to use it)"
    return None


def _ensure_folder(path: Path) -> str | None:
    """Create ``path`` (0o700) if missing; None when it is then usable, else why not."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as exc:
        return f"it cannot be created ({exc.strerror or exc})"
    return folder_problem(path)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def entry_problem(folder: Path, key: str) -> str | None:
    """None when ``folder`` is a complete, untampered entry for ``key``; otherwise why not, as a phrase."""
    return _verify(folder, key)[0]


def _verify(folder: Path, key: str) -> tuple[str | None, dict, bytes, bytes | None]:
    """(problem or None, the manifest, the module's bytes and its compiled rhs's (None: it has none) as
    verified: the bytes that are then run)."""
    why, manifest, source, contents = _check(folder, key)
    return why, manifest, source, contents.get(kernel_name(manifest.get("stem", ""))) if why is None else None


def _check(folder: Path, key: str) -> tuple[str | None, dict, bytes, dict]:
    from codegen import sidecar_problem
    from codegen.ownership import sign_module

    if folder.is_symlink():
        return "it is a symbolic link", {}, b"", {}
    why = folder_problem(folder)
    if why:
        return why, {}, b"", {}
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
        files = dict(manifest["files"])
        stem = str(manifest["stem"])
        if manifest.get("format") != ENTRY_FORMAT or manifest.get("key") != key:
            return "its manifest names another key", {}, b"", {}
        if not stem or Path(stem).name != stem or stem.startswith("."):
            return "its manifest names no module", {}, b"", {}
    except (OSError, ValueError, KeyError, TypeError):
        return "its manifest is missing or unreadable", {}, b"", {}
    module, npz, kernel = folder / f"{stem}.py", folder / f"{stem}.npz", folder / kernel_name(stem)
    if module.name not in files or not set(files) <= {module.name, npz.name, kernel.name}:
        return "its manifest lists unexpected files", {}, b"", {}
    if kernel.name not in files and (kernel.exists() or kernel.is_symlink()):
        return f"'{kernel.name}' is there but not in its manifest", {}, b"", {}
    if npz.name not in files and (npz.exists() or npz.is_symlink()):
        return f"'{npz.name}' is there but not in its manifest", {}, b"", {}
    contents = {}
    for name, expected in files.items():
        target = folder / name
        if target.is_symlink() or not target.is_file():
            return f"'{name}' is missing", {}, b"", {}
        try:
            contents[name] = target.read_bytes()
        except OSError as exc:
            return f"'{name}' cannot be read ({exc.strerror or exc})", {}, b"", {}
        if hashlib.sha256(contents[name]).hexdigest() != expected:
            return f"'{name}' does not match its recorded sha256", {}, b"", {}
    source = contents[module.name]
    first, _, body = source.partition(b"\n")
    try:
        signed = sign_module(body.decode()).encode() == source
    except UnicodeDecodeError:
        signed = False
    if not signed:
        return f"'{module.name}' has no valid bondgraph digest line", {}, b"", {}
    if npz.name in files:
        why = sidecar_problem(npz)
        if why:
            return f"'{npz.name}': {why}", {}, b"", {}
    return None, manifest, source, contents


# ------------------------------------------------------------------------------------------------- use
@dataclass
class Obtained:
    """A compiled module to import: ``path`` (in the cache, or in a temporary folder), whether it was
    ``reused``, the seconds spent loading and compiling (None when reused) and its source hash."""

    path: Path
    reused: bool
    compile_time: float | None
    source_hash: str
    cached: bool  # the module lives in the cache (it was reused, or stored there for the next run)
    source: bytes  # the module's text as verified (or as just generated): what import_module runs
    kernel: bytes | None = None  # its compiled rhs (codegen/pykernel.py), as verified, when it was asked for

    def note(self, name: str) -> str:
        """One line for the user."""
        if self.reused:
            return f"reused compiled module (source hash {self.source_hash}; --no-cache recompiles)"
        stored = "; cached for the next run" if self.cached else ""
        return f"compiled {name} in {self.compile_time:.1f} s (source hash {self.source_hash}{stored})"


def _source_hash(source: bytes) -> str:
    match = _SOURCE_HASH.search(source.decode(errors="replace"))
    return match.group(1) if match else "unknown"


def import_module(obtained: Obtained):
    """Import the module: the very bytes that were verified (no bytecode file is read or written beside a
    cache entry), with ``__file__`` its path, so that it finds its sidecar there. ModuleLoadError (one line)
    when it cannot be imported."""
    from bondgraph_runtime import ModuleLoadError

    path = obtained.path
    spec = importlib.util.spec_from_file_location(f"_bondgraph_generated_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        exec(compile(obtained.source, str(path), "exec"), module.__dict__)
    except Exception as exc:
        raise ModuleLoadError(f"cannot import generated module '{path}': {type(exc).__name__}: {exc}") from None
    if not hasattr(module, "Model"):
        raise ModuleLoadError(f"'{path}' is not a generated module (no Model)")
    return module


def kernel_name(stem: str) -> str:
    """The file name of a module's compiled rhs in its entry."""
    from codegen.pykernel import SUFFIX

    return f"{stem}.kernel{SUFFIX}"


def _generate(path: Path, overrides: dict[str, str], load, before_compile, compiler: str | None):
    """Load the model and generate its module, and its compiled rhs when ``compiler`` is given (nothing
    written yet): (stem, GeneratedModule, the library's bytes or None)."""
    from codegen import compile_loaded
    from codegen.generator import source_hash
    from codegen.pykernel import kernel_library

    from .language.loader import load_model
    from .passes import derive

    loaded = load() if load is not None else load_model(path, overrides)
    if before_compile is not None:
        before_compile(loaded)
    system = derive(loaded.graph)
    generated = compile_loaded(loaded, system)
    library = None
    if compiler is not None:
        library = kernel_library(system, source_name=f"{loaded.path.resolve().parent.name}/{loaded.path.name}",
                                 source_hash=source_hash(loaded.source, loaded.overrides), compiler=compiler)
    return loaded.stem, generated, library


def _write(folder: Path, stem: str, generated, library: bytes | None) -> None:
    generated.write(folder / f"{stem}.py")
    if library is not None:
        (folder / kernel_name(stem)).write_bytes(library)


def _store(tmp: Path, module: Path, key: str) -> None:
    files = {p.name: _sha256(p) for p in (module, module.with_suffix(".npz"), module.with_name(kernel_name(module.stem)))
             if p.is_file()}
    manifest = {"format": ENTRY_FORMAT, "key": key, "stem": module.stem, "files": files,
                "source_hash": _source_hash(module.read_bytes())}
    (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def _discard(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)


def _sweep_leftovers(entries: Path, age: float = 86400.0) -> None:
    """Remove the temporary folders of compiles that were killed (older than ``age`` seconds)."""
    now = time.time()
    try:
        for folder in entries.iterdir():
            if folder.name.startswith((".tmp-", ".stale-")) and now - folder.lstat().st_mtime > age:
                _discard(folder)
    except OSError:
        pass


def _publish(tmp: Path, final: Path, key: str) -> Path:
    """Rename the finished entry ``tmp`` to ``final``; a broken entry there is moved aside first. Returns
    where the entry now is: ``final``, or ``tmp`` when another process's entry could not be replaced (used
    for this run, removed after it)."""
    for _ in range(2):
        try:
            os.rename(tmp, final)
            return final
        except OSError:
            if not final.exists() and not final.is_symlink():
                continue
            if entry_problem(final, key) is None:  # another process stored the same entry meanwhile
                _discard(tmp)
                return final
            aside = final.with_name(f".stale-{final.name}-{os.getpid()}-{time.monotonic_ns()}")
            try:
                os.rename(final, aside)
            except OSError:
                return tmp
            _discard(aside)
    return tmp


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def compiled_module(path: str | Path, overrides: dict[str, str] | None = None, *, use_cache: bool = True,
                    flags: dict[str, Any] | None = None, load: Callable[[], Any] | None = None,
                    before_compile: Callable[[Any], None] | None = None,
                    warn: Callable[[str], None] = _warn, compiler: str | None = None) -> Iterator[Obtained]:
    """The compiled module of model file ``path`` with ``--set`` ``overrides`` (text), for the duration of the
    ``with`` block: a verified cache entry when there is one, else a fresh compile, stored in the cache for
    the next run (unless ``use_cache`` is False or the cache cannot be used: then it is written into a
    temporary folder removed after the block). ``load`` loads the model (default: load_model(path,
    overrides)); ``before_compile(loaded)`` may refuse it before the compile starts. The model's errors are
    raised as they are; a cache that cannot be used or written is a warning, never an error. ``compiler``
    (a C compiler's path) also builds the module's compiled rhs (Obtained.kernel)."""
    path = Path(path)
    overrides = dict(overrides or {})
    if compiler is not None:
        flags = {**(flags or {}), "kernel": compiler}
    root = cache_dir()
    entries = root / "modules"
    final = key = None
    if use_cache:
        problem = _ensure_folder(root) or _ensure_folder(entries)
        if problem:
            warn(f"compile cache '{root}' not used: {problem}")
        else:
            try:
                key = entry_key(path, overrides, flags)
                final = entries / key[:32]
            except OSError:
                pass  # the model cannot be read: compiling says so properly
    if final is not None and (final.exists() or final.is_symlink()):
        why, manifest, source, kernel_bytes = _verify(final, key)
        stem = manifest.get("stem", "")
        if why is None and compiler is not None and kernel_name(stem) not in manifest["files"]:
            why = "it has no compiled rhs"
        if why is None:
            kernel = kernel_bytes if compiler is not None else None
            yield Obtained(final / f"{stem}.py", True, None, _source_hash(source), True, source, kernel)
            return
        warn(f"compile cache entry '{final.name}' not used ({why}); compiling afresh")
    started = time.perf_counter()
    stem, generated, library = _generate(path, overrides, load, before_compile, compiler)
    elapsed = time.perf_counter() - started
    text = generated.source.encode()
    where = None
    if final is not None:
        tmp = None
        try:
            _sweep_leftovers(entries)
            tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=entries))
            _write(tmp, stem, generated, library)
            _store(tmp, tmp / f"{stem}.py", key)
            where = _publish(tmp, final, key)
            if where == final:  # ours, or an equal entry another process stored meanwhile: run what verifies
                why, _, source, verified_kernel = _verify(final, key)
                if why is not None:
                    raise OSError(f"the entry just stored does not verify ({why})")
                text = source
                library = verified_kernel if library is not None else None
        except (OSError, BondGraphError) as exc:  # a full disk, say: this run goes on without the cache
            warn(f"compile cache '{root}' not written: {one_line(exc)}")
            if tmp is not None:
                _discard(tmp)
            where = None
    if where is not None:
        module = where / f"{stem}.py"
        try:
            yield Obtained(module, False, elapsed, _source_hash(text), where == final, text, library)
        finally:
            if where != final:
                _discard(where)
        return
    with tempfile.TemporaryDirectory() as scratch:
        module = Path(scratch) / f"{stem}.py"
        _write(Path(scratch), stem, generated, library)
        yield Obtained(module, False, elapsed, _source_hash(text), False, text, library)
