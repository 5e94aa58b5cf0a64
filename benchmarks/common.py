"""Timing helpers shared by the benchmarks: best-of-repeats, interleaved so both sides see the same machine."""

from __future__ import annotations

import importlib.util
import os
import tempfile
import time
from pathlib import Path
from typing import Callable

from sympy.core.cache import clear_cache

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "benchmarks"  # the tracked reports: rewritten only on request (--docs)
DEFAULT_OUT = ROOT / "out" / "benchmarks"  # git-ignored: where every other run writes
_out = DEFAULT_OUT


def out_dir() -> Path:
    """The folder this run's reports go to (``python -m benchmarks`` sets it from --docs or --out)."""
    return _out


def set_out_dir(path: Path) -> None:
    global _out
    _out = Path(path).resolve()


def best_time(fn: Callable[[], object], min_total: float = 0.2, repeats: int = 5) -> float:
    """Best per-call time of ``fn`` over ``repeats`` batches, each long enough to time reliably."""
    n = 1
    while True:
        start = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - start
        if elapsed > min_total / repeats or n > 1_000_000:
            break
        n *= 4
    best = elapsed / n
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - start) / n)
    return best


def interleaved(a: Callable[[], object], b: Callable[[], object], rounds: int = 3) -> tuple[float, float]:
    """Best times of a and b, measured alternately."""
    ta, tb = float("inf"), float("inf")
    for _ in range(rounds):
        ta = min(ta, best_time(a))
        tb = min(tb, best_time(b))
    return ta, tb


def compile_model(name: str, out_dir: Path, **overrides) -> tuple[object, float]:
    """Compile models/<name>.py with overrides; return (generated module, compile seconds)."""
    from bondgraph.language.loader import load_model
    from codegen import compile_loaded

    clear_cache()
    start = time.perf_counter()
    model = load_model(ROOT / "models" / f"{name}.py", {k: str(v) for k, v in overrides.items()})
    generated = compile_loaded(model)
    target = out_dir / f"{name}_{'_'.join(f'{k}{v}' for k, v in overrides.items())}.py"
    generated.write(target)
    seconds = time.perf_counter() - start
    spec = importlib.util.spec_from_file_location(target.stem, target)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, seconds


def workdir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="bondgraph-bench-")


def scratch_dir() -> Path:
    """A directory for generated modules that outlives the run (the modules stay importable)."""
    return Path(tempfile.mkdtemp(prefix="bondgraph-bench-"))


def write_atomically(path: Path, text: str) -> None:
    """Write through a scratch file and a rename, so a reader never sees half a report."""
    path.parent.mkdir(parents=True, exist_ok=True)
    scratch = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    scratch.write_text(text)
    os.replace(scratch, path)


def write_report(name: str, text: str) -> None:
    """Write <out>/<name>.md."""
    out = out_dir() / f"{name}.md"
    write_atomically(out, text)
    print(f"wrote {shown(out)}")


def shown(path: Path) -> str:
    """A written path as the user reads it: relative to the repository when inside it."""
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
