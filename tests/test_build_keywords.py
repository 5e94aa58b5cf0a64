"""One name per number: every keyword of a model's build() is either the run-time parameter of that name or
changes the graph itself (a structural parameter), never both."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps
import sympy as sp

from bondgraph.cli import import_generated
from bondgraph.language.loader import load_model

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted((ROOT / "models").glob("*.py"))
# what a fingerprint leaves out: bookkeeping, the loader's SCENE, and what elements and parameters stand for
UNCOMPARED = {"namer", "nx", "_bonds_at", "_prefix", "_lanes", "scene", "parameters"}


def _array(value) -> tuple:
    value = np.ascontiguousarray(value)
    return "array", value.shape, value.dtype.str, hashlib.sha256(value.tobytes()).hexdigest()


def _law(fn, size) -> object:
    """A law given as a Python function, by what it returns on symbolic arguments (else by its code)."""
    x = sp.Symbol("x_") if (size or 1) == 1 else sp.Matrix(sp.symbols(f"x_0:{size}"))
    try:
        return "law", canonical(fn(x))
    except Exception:
        cells = [c.cell_contents for c in fn.__closure__ or ()]
        return "code", fn.__code__.co_code, canonical(cells)


def canonical(value, size=None) -> object:
    """A comparable, hashable form of a graph's contents: numbers, arrays and sympy objects by value."""
    if isinstance(value, (sp.Basic, sp.MatrixBase)):
        return type(value).__name__, str(value)
    if sps.issparse(value):
        m = sps.csr_matrix(value)
        m.sort_indices()
        return "sparse", m.shape, _array(m.data), _array(m.indices), _array(m.indptr)
    if isinstance(value, np.ndarray):
        return _array(value)
    if isinstance(value, (str, bytes, bool, int, float, complex, type(None), np.generic)):
        return value
    if isinstance(value, dict):
        return tuple((canonical(k), canonical(v)) for k, v in value.items())
    if isinstance(value, (list, tuple, set, frozenset)):
        items = [canonical(v) for v in value]
        return tuple(sorted(items, key=repr) if isinstance(value, (set, frozenset)) else items)
    if callable(value) and hasattr(value, "__code__"):
        return _law(value, size)
    if dataclasses.is_dataclass(value):
        return type(value).__name__, tuple((f.name, canonical(getattr(value, f.name))) for f in
                                           dataclasses.fields(value))
    if hasattr(value, "__dict__"):
        size = getattr(value, "size", None)
        return type(value).__name__, tuple((k, canonical(v, size)) for k, v in sorted(vars(value).items()))
    raise TypeError(f"no canonical form for {type(value).__name__}")


def fingerprint(graph) -> tuple:
    """Everything a compile bakes in: elements and their laws, bonds, matrices, initial state, outputs,
    tables, requirements, and the parameters' names (their values are run-time, except per-instance arrays)."""
    elements = tuple(canonical(e) for e in sorted(graph.elements, key=lambda e: e.name))
    parameters = tuple((p.name, p.symbol.name, p.lanes, canonical(p.value) if p.lanes > 1 else None)
                       for p in graph.parameters.values())
    rest = tuple((k, canonical(v)) for k, v in sorted(vars(graph).items()) if k not in UNCOMPARED)
    return elements, parameters, rest


#: A different value of each text keyword the models have (the contact's stick_law).
OTHER_TEXT = {"spring": "kelvin-voigt"}


def other_value(value):
    """A different value of a keyword's type, in range for every model."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 2  # keeps the parity: a mirrored block needs an even ny
    if isinstance(value, float):
        return value * 0.9 if value else 0.1
    if value in OTHER_TEXT:
        return OTHER_TEXT[value]
    raise TypeError(f"no other value for {value!r}: extend other_value")


@pytest.mark.parametrize("path", MODELS, ids=[p.stem for p in MODELS])
def test_every_build_keyword_is_a_parameter_or_changes_the_graph(path):
    base = load_model(path)
    reference = fingerprint(base.graph)
    assert fingerprint(load_model(path).graph) == reference  # a rebuild is the same graph
    problems = []
    for key, default in base.defaults.items():
        new = other_value(default)
        changed = load_model(path, {key: new}).graph
        same_graph = fingerprint(changed) == reference
        param = base.graph.parameters.get(key)
        if param is not None and param.lanes > 1:
            problems.append(f"{key}: a per-instance parameter cannot be a build keyword")
        elif param is not None:
            if not same_graph:
                problems.append(f"{key}: a run-time parameter that also changes the graph")
            if param.value != default or changed.parameters[key].value != new:
                problems.append(f"{key}: the parameter's value is not the keyword's ({param.value!r} for "
                                f"{default!r})")
        elif same_graph:
            problems.append(f"{key}: neither a run-time parameter of that name nor a change of the graph (a "
                            f"parameter under another name?)")
    assert not problems, "\n".join(problems)

    structural = {k for k in base.defaults if k not in base.graph.parameters}
    assert set(base.structural) == structural
    module = import_generated(ROOT / "generated" / f"{path.stem}.py")
    assert set(module.STRUCTURAL_PARAMETERS) == structural
    assert set(base.defaults) - structural <= set(module.PARAMETERS)


def test_the_fingerprint_sees_a_number_compiled_in_but_not_a_parameter_value():
    from bondgraph import C, BondGraph, I, One

    def graph(k, m, law_exponent=3):
        g = BondGraph("probe")
        g.add(One("v"))
        g.add(C("spring", stiffness=g.parameter("k", k)))
        g.add(I("mass", mass=m))  # a number compiled in
        g.add(C("hard", effort=lambda q: q ** law_exponent))  # a law given as a function
        for name in ("spring", "mass", "hard"):
            g.connect("v", name)
        return g

    reference = fingerprint(graph(1.0, 2.0))
    assert fingerprint(graph(5.0, 2.0)) == reference
    assert fingerprint(graph(1.0, 3.0)) != reference
    assert fingerprint(graph(1.0, 2.0, law_exponent=5)) != reference
