"""The C printer's functions, compiled: Max and Min are numpy's maximum and minimum (a NaN wins, as in the
numpy module), and half-integer powers (Hertz's 3/2) are products with one sqrt, equal to pow to an ulp (but
NaN at -inf, a negative base like the others, where pow gives +inf)."""

from __future__ import annotations

import ctypes
import re
import shutil
from importlib import resources

import numpy as np
import pytest
import sympy as sp

from codegen.cbuild import shared_library
from codegen.cprinter import CPrinter

pytestmark = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
                                reason="no C compiler")

a, b = sp.symbols("a b")
CASES = {"max2": sp.Max(a, b), "min2": sp.Min(a, b), "max3": sp.Max(a, b, 0), "p15": a ** sp.Rational(3, 2),
         "p25": a ** sp.Rational(5, 2), "pm15": a ** sp.Rational(-3, 2), "p13": a ** sp.Rational(1, 3),
         "pf15": sp.Pow(a, sp.Float(1.5), evaluate=False)}
FORMS = {"max2": np.maximum, "min2": np.minimum, "max3": lambda x, y: np.maximum(np.maximum(x, y), 0.0),
         "p15": lambda x, y: x ** 1.5, "p25": lambda x, y: x ** 2.5, "pm15": lambda x, y: x ** -1.5,
         "p13": lambda x, y: x ** (1 / 3), "pf15": lambda x, y: x ** 1.5}


@pytest.fixture(scope="module")
def functions(tmp_path_factory):
    template = resources.files("codegen").joinpath("templates", "model.c.j2").read_text()
    helper = re.compile(r"static inline double bg_m(ax|in)\(")
    helpers = "\n".join(line for line in template.splitlines() if helper.match(line))
    printer = CPrinter(set())
    export = '__attribute__((visibility("default")))'
    body = "\n".join(f"{export} double f_{name}(double b_a, double b_b) {{ return {printer.doprint(expr)}; }}"
                     for name, expr in CASES.items())
    source = f"#include <math.h>\n{helpers}\n{body}\n"
    path = tmp_path_factory.mktemp("cprinter") / "printed.so"
    path.write_bytes(shared_library({"printed.c": source.encode()}, "printed.c"))
    library = ctypes.CDLL(str(path))
    out = {}
    for name in CASES:
        function = getattr(library, f"f_{name}")
        function.restype, function.argtypes = ctypes.c_double, [ctypes.c_double, ctypes.c_double]
        out[name] = function
    return out


def test_printed_forms(functions):
    printer = CPrinter(set())
    assert "pow" not in printer.doprint(CASES["p15"]) + printer.doprint(CASES["pf15"])
    assert "pow" in printer.doprint(CASES["p13"])
    assert "fmax" not in printer.doprint(CASES["max2"])
    values = [0.0, -0.0, 1.0, -2.5, 3e-7, 7.25, np.inf, -np.inf, np.nan]
    with np.errstate(invalid="ignore", divide="ignore"):
        for name, function in functions.items():
            for x in values:
                for y in values:
                    got, want = function(x, y), float(FORMS[name](np.float64(x), np.float64(y)))
                    if name.startswith("p") and name != "p13" and x == -np.inf:
                        want = np.nan
                    if np.isnan(want):
                        assert np.isnan(got), (name, x, y)
                    else:
                        assert got == want or abs(got - want) <= 2e-16 * abs(want), (name, x, y, got, want)
