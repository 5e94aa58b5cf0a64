"""Fusing products with one matrix in rhs: ``E*K q + b*K f`` becomes ``K (E q + b f)``.

Why: an FEM block's stiffness (C field) and its Rayleigh damping (R field) are separate elements, each with its
own product with the stiffness matrix, summed at the block's 1-junction. A product with the matrix is the
largest single cost of a contact scene's rhs (21 us of 190 on Case 1's mirrored half, twice that for a
complex step); by linearity one product serves both. Only rhs is fused: the other functions (signals, power,
outputs) keep every element's own effort, which they report.

The pass works on the CSE'd assignments: an assignment that sums scalar multiples of products absorbs the
variables it alone reads when they are such sums too and share a matrix with it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Callable

import sympy as sp

from bondgraph.symbols import MatVec


@dataclass
class Fusion:
    """What rhs prints differently: new expressions by assignment index, and the absorbed assignments (index ->
    the index of the assignment that now computes them, and the matrices it fused)."""

    replaced: dict[int, sp.Expr]
    absorbed: dict[int, tuple[int, list[str]]]


def _products(expr: sp.Expr, is_lane: Callable[[sp.Expr], bool]) -> list[tuple[sp.Expr, sp.Expr, sp.Expr]] | None:
    """[(scalar coefficient, matrix, vector)] when ``expr`` is a sum of scalar multiples of products."""
    out = []
    for term in sp.Add.make_args(expr):
        factors = sp.Mul.make_args(term)
        products = [f for f in factors if isinstance(f, MatVec)]
        if len(products) != 1:
            return None
        coefficient = sp.Mul(*[f for f in factors if f is not products[0]])
        if is_lane(coefficient):
            return None
        out.append((coefficient, products[0].args[0], products[0].args[1]))
    return out


def fuse_products(assignments: list[tuple[sp.Symbol, sp.Expr]], readers: Counter,
                  is_lane: Callable[[sp.Expr], bool]) -> Fusion:
    """Plan the fusions. ``assignments``: (target, expression) in rhs order; ``readers``: how many
    expressions of rhs (assignments, temporaries, derivatives, handed-out terms) read each symbol."""
    position = {target: k for k, (target, _) in enumerate(assignments)}
    replaced: dict[int, sp.Expr] = {}
    absorbed: dict[int, tuple[int, list[str]]] = {}
    for j, (_, expr) in enumerate(assignments):
        direct, others, candidates = [], [], {}
        for term in sp.Add.make_args(expr):
            products = _products(term, is_lane)
            if products is not None:
                direct += products
                continue
            coefficient, variable = term.as_coeff_Mul()
            i = position.get(variable)
            if (i is not None and i < j and i not in absorbed and readers[variable] == 1
                    and (inner := _products(assignments[i][1], is_lane)) is not None):
                candidates[i] = [(coefficient * c, m, v) for c, m, v in inner]
            others.append(term)
        count = Counter(m for _, m, _ in direct)
        for inner in candidates.values():
            count.update(m for _, m, _ in inner)
        shared = {m for m, k in count.items() if k > 1}
        taken = {i: inner for i, inner in candidates.items() if any(m in shared for _, m, _ in inner)}
        if not taken:
            continue
        kept = [term for term in others
                if position.get(term.as_coeff_Mul()[1]) not in taken]
        products = direct + [p for inner in taken.values() for p in inner]
        by_matrix: dict[sp.Expr, list[sp.Expr]] = {}
        for c, m, v in products:
            by_matrix.setdefault(m, []).append(c * v)
        fused = [MatVec(m, sp.Add(*vectors)) if len(vectors) > 1 else
                 next(c * MatVec(m, v) for c, mm, v in products if mm == m) for m, vectors in by_matrix.items()]
        replaced[j] = sp.Add(*kept, *fused)
        names = sorted(str(m) for m in shared)
        for i in taken:
            absorbed[i] = (j, names)
    return Fusion(replaced, absorbed)
