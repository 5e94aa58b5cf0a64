"""Alias elimination and full substitution. A definition that is a bare symbol (or, for a scalar, a number)
is no assignment: it is substituted into its users. Then every quantity is also written in states,
parameters and time only (the full derivatives, which the Jacobian and the LaTeX form read), each when first
read."""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from ..language.symbols import block_simplify, xreplace_memo
from .laws import Definitions
from .system import Assignment


def eliminate_aliases(d: Definitions, order: list[sp.Symbol]):
    """(assignments in ``order`` without the aliases, state equations with them substituted, the aliases)."""
    alias: dict[sp.Symbol, sp.Expr] = {}
    assignments: list[Assignment] = []
    memo: dict = {}  # valid throughout, as each definition reads only earlier ones
    for v in order:
        expr = xreplace_memo(d.defs[v], alias, memo) if alias else d.defs[v]
        same_kind = (v in d.lanes) == (isinstance(expr, sp.Symbol) and expr in d.lanes)
        if same_kind and (isinstance(expr, sp.Symbol) or (expr.is_number and v not in d.components)):
            alias[v] = expr
            continue
        element, kind, role = d.owner[v]
        assignments.append(Assignment(v, expr, element, kind, role))
    derivatives = [(s, xreplace_memo(e, alias, memo), n) for s, e, n in d.derivatives]
    return assignments, derivatives, alias


def substitute_fully(d: Definitions, alias, assignments: list[Assignment], derivatives):
    """(every assigned symbol and alias in states, parameters and time; each state's derivative so), as
    read-only mappings that substitute an entry when it is first read: a large model's code reads few."""
    full = Substituted(alias, assignments)
    return full, SubstitutedDerivatives(full, derivatives, set(d.lanes))


class Substituted(Mapping):
    """Every assigned symbol and alias in states, parameters and time. Reading one substitutes it and what it
    reads, in causal order (each assignment reads only earlier targets), each distinct subexpression once."""

    def __init__(self, alias: dict, assignments: list[Assignment]):
        self._alias = alias
        self._exprs = {a.target: a.expr for a in assignments}
        self._order = {a.target: k for k, a in enumerate(assignments)}
        self._done: dict = {}
        self._memo: dict = {}

    def __getitem__(self, key):
        if key in self._alias:
            value = self._alias[key]
            return self[value] if value in self._exprs else value
        if key not in self._done:
            for target in self._unsubstituted_reads(key):
                self._done[target] = xreplace_memo(self._exprs[target], self._done, self._memo)
        return self._done[key]

    def _unsubstituted_reads(self, key) -> list:
        """``key`` and the targets it reads, directly or not, that are not substituted yet, in causal order."""
        seen, todo = {key}, [key]
        while todo:
            for s in self._exprs[todo.pop()].free_symbols:
                if s in self._exprs and s not in seen and s not in self._done:
                    seen.add(s)
                    todo.append(s)
        return sorted(seen, key=self._order.__getitem__)

    def __contains__(self, key) -> bool:
        return key in self._alias or key in self._exprs

    def __iter__(self):
        yield from self._alias
        yield from self._exprs

    def __len__(self) -> int:
        return len(self._alias) + len(self._exprs)


class SubstitutedDerivatives(Mapping):
    """Each state's derivative in states, parameters and time (``block_simplify``-ed at block level), made
    when first read."""

    def __init__(self, full: Substituted, derivatives, lanes: set):
        self._full, self._lanes = full, lanes
        self._exprs = {s: e for s, e, _ in derivatives}
        self._done: dict = {}
        self._memo: dict = {}

    def __getitem__(self, state):
        if state not in self._done:
            expr = self._exprs[state].xreplace(self._full)
            self._done[state] = block_simplify(expr, self._lanes, self._memo) if self._lanes else expr
        return self._done[state]

    def __contains__(self, state) -> bool:
        return state in self._exprs

    def __iter__(self):
        return iter(self._exprs)

    def __len__(self) -> int:
        return len(self._exprs)
