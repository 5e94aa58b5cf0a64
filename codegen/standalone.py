"""`compile --standalone`: a generated module with the runtime package inlined, so that it needs numpy and
scipy only (a one-file module to hand on, and what a sweep ships to remote Dask workers)."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import bondgraph_runtime

from .ownership import DIGEST_PREFIX, sign_module

_IMPORT = re.compile(r"# the runtime package; .*\n"
                     r"from bondgraph_runtime import require\n\n"
                     r"require\('(?P<version>\d+\.\d+)'\)\n"
                     r"from bondgraph_runtime import (?P<names>[\w, ]+)  # noqa: E402\n")
_NEEDS = re.compile(r"Needs numpy, scipy and the bondgraph runtime \d+\.\d+\.")


class StandaloneError(ValueError):
    """The text is not a generated module that imports the runtime package."""


@functools.lru_cache(maxsize=None)
def runtime_text() -> tuple[str, frozenset[str]]:
    """(The runtime's files in dependency order, each file's docstring as a comment and its intra-package
    imports dropped (its names are defined above it); the names they define). Read once per process."""
    folder = Path(bondgraph_runtime.__file__).parent
    parts, defined = [], {}
    for name in bondgraph_runtime.SOURCE_FILES:
        text = (folder / name).read_text(encoding="utf-8")
        for top in _defined_names(text):
            if top in defined:
                raise RuntimeError(f"internal error: runtime files {defined[top]} and {name} both define '{top}'")
            defined[top] = name
        docstring = re.match(r'\s*"""(.*?)"""\n', text, re.S)
        if docstring:
            comment = "\n".join(("# " + line).rstrip() for line in docstring.group(1).strip().splitlines())
            text = comment + "\n" + text[docstring.end():]
        lines = [line for line in text.splitlines() if not line.startswith("from .")]
        parts.append(f"# ---- bondgraph_runtime/{name} " + "-" * (80 - 26 - len(name)) + "\n"
                     + "\n".join(lines).strip())
    return "\n\n\n".join(parts) + "\n", frozenset(defined)


def inline_runtime(source: str) -> str:
    """``source`` (a generated module's text, digest line first) with its runtime import replaced by the
    runtime itself, signed again. A module compiled for a runtime this one cannot serve is refused."""
    first, _, body = source.partition("\n")
    if not first.startswith(DIGEST_PREFIX):
        raise StandaloneError("not a module bondgraph generated (it has no digest line)")
    match = _IMPORT.search(body)
    if match is None:
        raise StandaloneError("not a generated module that imports bondgraph_runtime (is it standalone already?)")
    try:
        bondgraph_runtime.require(match.group("version"))
    except ImportError as exc:
        raise StandaloneError(str(exc)) from None
    runtime, defined = runtime_text()
    clash = sorted(defined & (set(_defined_names(body)) - set(match.group("names").split(", "))))
    if clash:
        raise StandaloneError(f"the module defines {', '.join(clash)}, which the runtime defines too")
    inlined = (f"# ==== bondgraph runtime {bondgraph_runtime.VERSION}, inlined by `compile --standalone` ====\n"
               + runtime + "# ==== end of the runtime ====\n")
    body = body[:match.start()] + inlined + body[match.end():]
    body = _NEEDS.sub("Needs only numpy and scipy (the runtime is inlined).", body, count=1)
    return sign_module(body)


def _defined_names(text: str) -> list[str]:
    """Names a module's top level binds by def, class or assignment (not by import)."""
    names = []
    for node in ast.parse(text).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.append(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names += [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
    return names
