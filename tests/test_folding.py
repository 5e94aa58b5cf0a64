"""Unit factors folded out before printing: ``1.0*x`` in the equations, identity matrices and scales of 1 or -1
in the Jacobian's operators and in its forward-mode program."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import sympy as sp

from bondgraph.passes.jacobian import Compose, Diag, Mat, SumOp, derivative_program
from bondgraph.language.symbols import drop_unit_floats
from codegen.printer import CodePrinter


def test_unit_floats_are_dropped_and_other_floats_kept():
    x, y = sp.symbols("x y")
    assert drop_unit_floats(sp.Float(1.0) * x) == x
    assert drop_unit_floats(sp.Float(-1.0) * x * y) == -x * y
    folded = drop_unit_floats(sp.Float(1.0) * (1 - x ** 2))  # 1.0 - 1.0*x**2: the constant term stays a float
    assert folded == sp.Float(1.0) - x ** 2
    assert drop_unit_floats(sp.Float(1.5) * x) == sp.Float(1.5) * x
    assert drop_unit_floats(sp.Matrix([sp.Float(1.0) * x, y])) == sp.Matrix([x, y])


def test_operators_print_without_unit_scales():
    x, k = sp.symbols("x k")
    A = Mat(sp.Symbol("A"))
    printer = CodePrinter({x}, {"A": (4, 4)})
    assert printer.op(Diag(sp.S.One), 4) == "scipy.sparse.identity(4, format='csr')"
    assert printer.op(Compose(Diag(sp.S.NegativeOne), A), 4) == "(-A)"
    assert printer.op(Compose(Diag(sp.S.NegativeOne), Compose(A, Diag(k))), 4) == "((-k)*A)"
    assert printer.op(SumOp((Compose(Diag(sp.S.NegativeOne), A), Diag(sp.S.One))), 4) == \
        "(-A + scipy.sparse.identity(4, format='csr'))"
    assert printer.op(Compose(Diag(x), A), 4) == "(scipy.sparse.diags(x) @ A)"  # a lane diagonal stays


@pytest.mark.parametrize("name", ["chain", "soft_block"])
def test_the_program_copies_nothing_and_scales_by_scalars(name):
    from bondgraph.passes import derive
    from bondgraph.language.loader import load_model

    from .conftest import MODELS

    system = derive(load_model(MODELS / f"{name}.py").graph)
    program = derivative_program(system)
    names = {statement for statement, _, _, _ in program.statements}
    assert set(program.blocks.values()) <= names
    assert all(n in names for by_state in program.variables.values() for n in by_state.values())
    for statement, terms, _, _ in program.statements:
        assert all(source is None or source in names for _, source, _ in terms), statement
        assert not any(source is not None and isinstance(p, Diag) and not p.d.free_symbols & set(system.lanes)
                       for p, source, _ in terms), statement  # a scalar diagonal on a source is a scale
        if len(terms) == 1 and terms[0][1] is not None:
            assert terms[0][0] != 1, statement  # a copy


def test_a_contact_scene_prints_no_unit_factors(coarse):
    source = Path(coarse.__file__).read_text()
    assert "(1)*scipy.sparse.identity" not in source and "(-1)*scipy.sparse.identity" not in source
    assert not re.search(r"(?<![\w.])1\.0\*", source)
