"""The last pass: every symbol left in the equations is one the printers can evaluate."""

from __future__ import annotations

import sympy as sp
from sympy.core.function import AppliedUndef

from ..language.errors import ModelError
from ..language.symbols import placeholder_element, placeholder_signal, t


def check_atoms(graph, d, assignments, derivatives, element_exprs, outputs) -> None:
    """Every symbol left in the equations is a parameter, a matrix, time, a state or an assigned variable, and
    every function is one the printers know: a model's own sympy object (a Dummy, an undefined function, an
    IndexedBase) carries a name that would be pasted into code as it is."""
    known = ({p.symbol for p in graph.parameters.values()} | {m.symbol for m in graph.matrices.values()} | {t}
             | {s for b in d.states for s in b.symbols} | {a.target for a in assignments} | set(d.lanes))
    who = ([(a.expr, f"{a.kind} '{a.element}'") for a in assignments]
           + [(e, f"the state equation of '{n}'") for _, e, n in derivatives]
           + [(e, f"'{n}'") for n, e in element_exprs]
           + [(e, f"output '{n}'") for n, e in outputs.items()]
           + [(c.expr, "a parameter requirement") for c in d.constraints])
    for expr, user in who:
        expr = sp.sympify(expr)
        for f in expr.atoms(AppliedUndef):
            raise ModelError(f"{user} uses the undefined function '{f.func}': laws and outputs may use "
                             f"sympy's functions of parameters, states, signals and time only")
        for a in expr.atoms(sp.Indexed, sp.IndexedBase, sp.Idx, sp.MatrixSymbol):
            raise ModelError(f"{user} uses '{a}' ({type(a).__name__}), which the compiler cannot evaluate")
        for s in expr.free_symbols:
            if s not in known or type(s) is not sp.Symbol:
                what = ("an unknown state or signal placeholder" if placeholder_element(s) or placeholder_signal(s)
                        else f"a {type(s).__name__} that is no parameter, state or signal")
                raise ModelError(f"{user} uses '{s}', {what}")
