"""The system's C compiler, found and run: C sources in, the bytes of a shared library out."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from bondgraph.language.errors import BondGraphError
from bondgraph.language.names import one_line


class BuildError(BondGraphError):
    """The C compiler is missing or refused the sources."""


def find_compiler(compiler: str | None = None) -> str:
    """The C compiler: ``compiler`` if given, else $CC if set, else the first of cc, gcc and clang on PATH."""
    if compiler or os.environ.get("CC"):
        name, where = (compiler, "--cc") if compiler else (os.environ["CC"], "$CC")
        found = shutil.which(name)
        if not found:
            raise BuildError(f"{where} '{one_line(name)}': no such C compiler on PATH")
        return found
    for candidate in ("cc", "gcc", "clang"):
        found = shutil.which(candidate)
        if found:
            return found
    raise BuildError("no C compiler found (set CC, or install cc, gcc or clang)")


def shared_library(files: dict[str, bytes], main: str, compiler: str | None = None, what: str = "the sources") -> bytes:
    """Compile ``main`` (which includes the other ``files``) into a shared library; its bytes. The files are
    compiled under relative names in a folder of their own: no temporary path gets into the binary, so the
    same sources give the same bytes."""
    cc = find_compiler(compiler)
    with tempfile.TemporaryDirectory(prefix="bondgraph-c-") as folder:
        for name, data in files.items():
            Path(folder, name).write_bytes(data)
        # -ffp-contract=off: no fused multiply-adds, so the C RK45 rounds as numpy does (clang fuses by default);
        # -O3 vectorises the lane loops and the integrator's sweeps without reordering any sum (no fast-math):
        # the same numbers as -O2, bit for bit, in about 15 % less time on sphere_drop's run
        command = [cc, "-std=c99", "-O3", "-ffp-contract=off", "-shared", "-fPIC", "-fvisibility=hidden", "-o",
                   "library.so", main, "-lm"]
        done = subprocess.run(command, capture_output=True, text=True, cwd=folder)
        target = Path(folder, "library.so")
        if done.returncode != 0 or not target.is_file():
            first = next((line for line in done.stderr.splitlines() if "error" in line), done.stderr.strip())
            raise BuildError(f"the C compiler '{cc}' failed on {what}: {one_line(first.replace(folder, ''))}")
        return target.read_bytes()
