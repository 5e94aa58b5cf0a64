"""Alias elimination and full substitution. A definition that is a bare symbol (or, for a scalar, a number)
is no assignment: it is substituted into its users. Then every quantity is also written in states,
parameters and time only (the full derivatives, which the Jacobian and the LaTeX form read)."""

from __future__ import annotations

import sympy as sp

from ..language.symbols import block_simplify
from .laws import Definitions
from .system import Assignment


def eliminate_aliases(d: Definitions, order: list[sp.Symbol]):
    """(assignments in ``order`` without the aliases, state equations with them substituted, the aliases)."""
    alias: dict[sp.Symbol, sp.Expr] = {}
    assignments: list[Assignment] = []
    for v in order:
        expr = d.defs[v].xreplace(alias) if alias else d.defs[v]
        same_kind = (v in d.lanes) == (isinstance(expr, sp.Symbol) and expr in d.lanes)
        if same_kind and (isinstance(expr, sp.Symbol) or (expr.is_number and v not in d.components)):
            alias[v] = expr
            continue
        element, kind, role = d.owner[v]
        assignments.append(Assignment(v, expr, element, kind, role))
    derivatives = [(s, e.xreplace(alias), n) for s, e, n in d.derivatives]
    return assignments, derivatives, alias


def substitute_fully(d: Definitions, alias, assignments: list[Assignment], derivatives):
    """(every assigned symbol and alias in states, parameters and time; each state's derivative so)."""
    full: dict[sp.Symbol, sp.Expr] = dict(alias)
    memo: dict = {}  # valid throughout, as each assignment reads only earlier targets
    for a in assignments:
        full[a.target] = _replace(a.expr, full, memo)
    full = {k: v.xreplace(full) if any(s in full for s in v.free_symbols) else v for k, v in full.items()}
    full_derivatives = {s: e.xreplace(full) for s, e, _ in derivatives}
    if d.lanes:
        lane_syms, memo = set(d.lanes), {}
        full_derivatives = {s: block_simplify(e, lane_syms, memo) for s, e in full_derivatives.items()}
    return full, full_derivatives


def _replace(expr: sp.Basic, rule: dict, memo: dict) -> sp.Basic:
    """``expr.xreplace(rule)``, each distinct subexpression rebuilt once (``memo``, kept across calls)."""
    return _xreplace(expr, rule, memo)[0]


def _xreplace(expr, rule, memo):
    """(result, whether anything was replaced), as sympy's own ``_xreplace`` gives them."""
    if expr in rule:
        return rule[expr], True
    if not expr.args:
        return expr, False
    if expr not in memo:
        args, changed = [], False
        for a in expr.args:
            value, hit = _xreplace(a, rule, memo)
            args.append(value)
            changed |= hit
        memo[expr] = (expr.func(*args), True) if changed else (expr, False)
    return memo[expr]
