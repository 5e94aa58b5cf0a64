"""rhs's own plan: products with one matrix fused (``E*K q + b*K f`` becomes ``K (E q + b f)``), and what the
state derivatives do not read left out.

Why: an FEM block's stiffness (C field) and its Rayleigh damping (R field) are separate elements, each with its
own product with the stiffness matrix, summed at the block's 1-junction. A product with the matrix is the
largest single cost of a contact scene's rhs; by linearity one product serves both. Only rhs is fused: the
other functions (signals, power, outputs) keep every element's own effort, which they report.

The pass works on the CSE'd assignments: an assignment that sums scalar multiples of products absorbs the
variables it alone reads when they are such sums too and share a matrix with it. Then a backward pass from the
state derivatives drops what none of them reads: a mirrored scene's held torque components, for one, which
signals() and the outputs still compute. Measurements: docs/benchmarks/choices.md.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import sympy as sp

from bondgraph.language.symbols import MatVec


@dataclass
class Fusion:
    """What rhs prints differently: new expressions by assignment index, and the absorbed assignments (index ->
    the index of the assignment that now computes them, and the matrices it fused)."""

    replaced: dict[int, sp.Expr]
    absorbed: dict[int, tuple[int, list[str]]]
    dead: set[int] = field(default_factory=set)  # assignments nothing in rhs reads (after the fusions)
    dead_temporaries: set[sp.Symbol] = field(default_factory=set)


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
        by_matrix: dict[sp.Expr, list[tuple[sp.Expr, sp.Expr]]] = {}
        for c, m, v in products:
            by_matrix.setdefault(m, []).append((c, v))
        fused = [MatVec(m, sp.Add(*(c * v for c, v in scaled))) if len(scaled) > 1 else
                 scaled[0][0] * MatVec(m, scaled[0][1]) for m, scaled in by_matrix.items()]
        replaced[j] = sp.Add(*kept, *fused)
        names = sorted(str(m) for m in shared)
        for i in taken:
            absorbed[i] = (j, names)
    return Fusion(replaced, absorbed)


def prune_dead(fusion: Fusion, assignments: list[tuple[sp.Symbol, sp.Expr]],
               temporaries: dict[int, list[tuple[sp.Symbol, sp.Expr]]], roots: set[sp.Symbol],
               handed_out: set[sp.Symbol]) -> Fusion:
    """Mark the assignments and temporaries that no state derivative reads, directly or through others.
    ``roots``: the symbols the derivative lines (and their temporaries) read; ``handed_out``: the variables rhs
    returns besides dx (they stay)."""
    live = set(roots) | set(handed_out)
    for index in range(len(assignments) - 1, -1, -1):
        target, expr = assignments[index]
        if target in live:
            live |= fusion.replaced.get(index, expr).free_symbols
        else:
            fusion.dead.add(index)
        for sym, e in reversed(temporaries.get(index, [])):
            if sym in live:
                live |= e.free_symbols
            else:
                fusion.dead_temporaries.add(sym)
    return fusion
