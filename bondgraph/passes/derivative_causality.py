"""Storage in derivative causality eliminated: its Ddt(...) expanded by the chain rule leaves a system linear
in the state derivatives, which is solved; the dependent storage's variables follow from the states."""

from __future__ import annotations

import sympy as sp

from ..language.elements import Se, Sf
from ..language.errors import CausalityError
from ..language.symbols import t
from .system import Assignment, Ddt
from .tearing import solve_linear


def eliminate_dependent(d, assignments, derivatives, full_derivatives, full, state_syms):
    """Expand Ddt(...) by the chain rule and solve the resulting linear system for the state derivatives."""
    if any(s in d.lanes for s in state_syms):
        raise CausalityError("derivative causality at block level (elements "
                             + ", ".join(d.c.derivative) + ") is not eliminated yet")
    xdot = {s: sp.Symbol(f"xdot_{s.name}", real=True) for s in state_syms}

    def expand(expr):
        return expr.replace(lambda e: isinstance(e, Ddt), lambda e: _chain_rule(e.args[0], xdot))

    lhs = [xdot[s] for s, _, _ in derivatives]
    eqs = [xdot[s] - expand(full_derivatives[s]) for s, _, _ in derivatives]
    which = "derivative causality of " + ", ".join(d.c.derivative)
    sol = [sp.simplify(s) for s in solve_linear(
        eqs, lhs, nonlinear=which + " is not linear in the state derivatives",
        singular=which + " gives a singular system (the dependent storage has no independent state)")]
    solved = dict(zip(lhs, sol))
    new_derivs = [(s, solved[xdot[s]], n) for s, _, n in derivatives]
    new_full = {s: solved[xdot[s]] for s, _, _ in derivatives}
    kept, dependent = [], []
    for a in assignments:
        if a.expr.has(Ddt) or any(isinstance(x, sp.Symbol) and x in {b.target for b in dependent}
                                  for x in a.expr.free_symbols):
            expr = sp.simplify(expand(full[a.target]).xreplace(solved))
            dependent.append(Assignment(a.target, expr, a.element, a.kind, "dependent"))
        else:
            kept.append(a)
    _check_differentiable(d, [e for _, e, _ in new_derivs] + [a.expr for a in dependent])
    # state derivatives no longer reference dependent variables: they are explicit in states
    return kept + dependent, [(s, e, n) for s, e, n in new_derivs], new_full


#: What a time derivative may leave that is no function to evaluate: a step's derivative (a Dirac delta), an
#: undefined function's derivative, an unexpanded Ddt.
_NOT_A_FUNCTION = (sp.DiracDelta, sp.Derivative, sp.Subs, Ddt)


def _check_differentiable(d, exprs) -> None:
    """Storage in derivative causality takes the time derivative of what imposes its co-energy variable (an Se
    on a C: the C's flow is its capacitance times d/dt of the source's effort). Refuse, naming the storage
    and the sources, when that derivative is not a function (a step source's is a Dirac delta)."""
    if not any(sp.sympify(e).has(*_NOT_A_FUNCTION) for e in exprs):
        return
    storage = ", ".join(f"{d.g.element(n).kind} '{n}'" for n in d.c.derivative)
    culprits = []
    for el in d.g.elements:
        if isinstance(el, (Se, Sf)):
            law = el.law(d.g.bonds_of(el.name)[0].size)
            if any(sp.diff(x, t).has(*_NOT_A_FUNCTION) for x in law):
                culprits.append(f"{el.kind} '{el.name}' ({'effort' if isinstance(el, Se) else 'flow'} "
                                f"{law[0] if law.rows == 1 else list(law)})")
    sources = (" of " + ", ".join(culprits)) if culprits else ""
    raise CausalityError(f"{storage} in derivative causality needs the time derivative{sources}, which is not a "
                         f"function (a step's derivative is a Dirac delta); smooth the source or put a "
                         f"resistance between it and the storage")


def _chain_rule(expr: sp.Expr, xdot: dict[sp.Symbol, sp.Symbol]) -> sp.Expr:
    total = sp.diff(expr, t)
    for s in expr.free_symbols:
        if s in xdot:
            total += sp.diff(expr, s) * xdot[s]
    return total
