"""The definitions in execution order: a dependency graph, its strongly connected components (Tarjan, via
networkx's condensation) in a deterministic topological order. A component beyond a single variable without
a self-dependency is an algebraic loop."""

from __future__ import annotations

import networkx as nx
import sympy as sp

from .laws import Definitions


def _dependency_graph(defs: dict[sp.Symbol, sp.Expr]) -> tuple[nx.DiGraph, list[sp.Symbol]]:
    syms = list(defs)
    index = {v: i for i, v in enumerate(syms)}
    dep = nx.DiGraph()
    dep.add_nodes_from(range(len(syms)))
    for v, expr in defs.items():
        for s in expr.free_symbols:
            if s in index:
                dep.add_edge(index[s], index[v])
    return dep, syms


def _topological(graph: nx.DiGraph, key) -> list[list]:
    """Strongly connected components of ``graph`` in a deterministic topological order."""
    cond = nx.condensation(graph)
    groups: dict[int, list] = {}
    for node, comp in cond.graph["mapping"].items():
        groups.setdefault(comp, []).append(node)
    order = nx.lexicographical_topological_sort(cond, key=lambda c: min(key(n) for n in groups[c]))
    return [sorted(groups[c], key=key) for c in order]


def order_definitions(deriver: Definitions) -> tuple[list[sp.Symbol], list[list[sp.Symbol]]]:
    """Topological order of the definitions, keeping the components of a vector together; strongly
    connected components (beyond a single variable without a self-dependency) are algebraic loops."""
    dep, syms = _dependency_graph(deriver.defs)
    group_of = [deriver.components.get(v, (v.name,))[0] for v in syms]
    first: dict[str, int] = {}
    for i, g in enumerate(group_of):
        first.setdefault(g, i)
    coarse = nx.DiGraph()
    coarse.add_nodes_from(first.values())
    for a, b in dep.edges:
        coarse.add_edge(first[group_of[a]], first[group_of[b]])
    members: dict[int, list[int]] = {}
    for i, g in enumerate(group_of):
        members.setdefault(first[g], []).append(i)
    flat, loops = [], []
    for comp in _topological(coarse, key=lambda n: n):
        nodes = [i for c in comp for i in members[c]]
        inner = dep.subgraph(nodes)
        if len(comp) == 1 and inner.number_of_edges() == 0:
            flat.extend(syms[i] for i in sorted(nodes))
            continue
        for scc in _topological(inner, key=lambda n: n):
            if len(scc) > 1 or dep.has_edge(scc[0], scc[0]):
                loops.append([syms[i] for i in scc])
            flat.extend(syms[i] for i in scc)
    return flat, loops
