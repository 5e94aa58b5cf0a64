"""Equations as rows to read: grouped by element, and a small vector's components as one vector row when
they share a form (``e_spring = k q_spring``), never as n scalar copies. Shared by the text, JSON and LaTeX
forms."""

from __future__ import annotations

from typing import Any

import sympy as sp

from .passes import Assignment, EquationSystem


def element_groups(assignments: list[Assignment]):
    """Consecutive assignments of one element as (element, kind, [assignments]) groups."""
    out: list[tuple[str, str, list[Assignment]]] = []
    for a in assignments:
        if out and out[-1][0] == a.element:
            out[-1][2].append(a)
        else:
            out.append((a.element, a.kind, [a]))
    return out


def vector_rows(system: EquationSystem, targets: list[sp.Symbol], exprs: list[sp.Expr]):
    """Group consecutive components of one vector into (vector symbol, expression, is_vector) rows."""
    comps = system.components
    rows: list[tuple[Any, Any, str]] = []
    i = 0
    while i < len(targets):
        info = comps.get(targets[i])
        if info is None or info[1] != 0 or i + info[2] > len(targets):
            rows.append((targets[i], exprs[i], ""))
            i += 1
            continue
        name, _, n = info
        group_t, group_e = targets[i:i + n], exprs[i:i + n]
        if [comps.get(s, (None,))[0] for s in group_t] != [name] * n:
            rows.append((targets[i], exprs[i], ""))
            i += 1
            continue
        vector = sp.Symbol(name)
        generic = []
        for k, e in enumerate(group_e):  # replace k-th components by their vector symbols
            swap = {s: sp.Symbol(comps[s][0]) for s in e.free_symbols if s in comps and comps[s][1] == k}
            generic.append(e.xreplace(swap))
        if all(g == generic[0] for g in generic) and generic[0].free_symbols & {sp.Symbol(v) for v, _, _ in
                                                                                 comps.values()}:
            rows.append((vector, generic[0], "vector"))
        else:
            rows.append((vector, sp.Matrix(group_e), "components"))
        i += n
    return rows
