"""Human-readable forms of an EquationSystem: text, LaTeX (see ``bondgraph.latex``) and JSON.

Components of a small vector bond are printed together as one vector equation when they share a form
(``e_spring = k q_spring``), never as n scalar copies; lanes (block-level vectors) are already vectors.
"""

from __future__ import annotations

import json
from typing import Any

import sympy as sp

from .equations import Assignment, EquationSystem
from .names import one_line


def _vectorize(system: EquationSystem, targets: list[sp.Symbol], exprs: list[sp.Expr]):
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


def _lane_note(system: EquationSystem, sym: sp.Symbol) -> str:
    n = system.lanes.get(sym)
    return f"  [lane of {n}]" if n else ""


def to_text(system: EquationSystem) -> str:
    name = one_line  # user names are shown escaped: a terminal's control sequences are not names
    lines = [f"Equations of '{name(system.name)}': {system.n_states} states"]
    lines.append("")
    lines.append("States:")
    for block in system.states:
        shape = f"{len(block.symbols)}" + (f" x {block.lanes} lanes" if block.lanes > 1 else "")
        lines.append(f"  {name(block.element)}.{block.letter}  ({shape})")
    if system.parameters:
        lines.append("Parameters: " + ", ".join(f"{name(p.name)}={p.value if p.lanes == 1 else f'[{p.lanes}]'}"
                                                 for p in system.parameters.values()))
    if system.matrices:
        lines.append("Numeric matrices: " + ", ".join(f"{name(m.name)} {m.value.shape[0]}x{m.value.shape[1]}"
                                                       for m in system.matrices.values()))
    causality = system.causality
    lines.append("Causality: " + ", ".join([f"{name(k)} {v}" for k, v in causality.storage.items()]
                                           + [f"{name(k)} {v}" for k, v in causality.resistors.items()]))
    if system.eliminated:
        lines.append("Derivative causality eliminated: " + ", ".join(map(name, system.eliminated)))
    for loop in system.loops:
        lines.append("Algebraic loop solved through: " + ", ".join(map(name, loop)))
    lines.append("")
    lines.append("Causal assignments:")
    current = None
    groups = _groups(system.assignments)
    for element, kind, items in groups:
        if element != current:
            lines.append(f"  # {name(element)} ({kind})")
            current = element
        for target, expr, _ in _vectorize(system, [a.target for a in items], [a.expr for a in items]):
            lines.append(f"  {target} = {_str(expr)}{_lane_note(system, target)}")
    lines.append("")
    lines.append("State equations:")
    syms = [s for s, _, _ in system.derivatives]
    exprs = [e for _, e, _ in system.derivatives]
    for target, expr, _ in _vectorize(system, syms, exprs):
        lines.append(f"  d{target}/dt = {_str(expr)}")
    return "\n".join(lines) + "\n"


def _str(expr) -> str:
    if isinstance(expr, sp.MatrixBase):
        return "[" + ", ".join(str(e) for e in expr) + "]"
    return str(expr)


def _groups(assignments: list[Assignment]):
    out: list[tuple[str, str, list[Assignment]]] = []
    for a in assignments:
        if out and out[-1][0] == a.element:
            out[-1][2].append(a)
        else:
            out.append((a.element, a.kind, [a]))
    return out


def to_latex(system: EquationSystem, standalone: bool = True) -> str:
    """The equations as a standalone LaTeX document, or (``standalone=False``) as one math-mode block."""
    from .latex import document, equations_latex

    return document(system) if standalone else equations_latex(system)


def to_json(system: EquationSystem) -> str:
    def rows(targets, exprs):
        return [{"target": str(t), "expr": _str(e), "form": form or "scalar"}
                for t, e, form in _vectorize(system, targets, exprs)]

    data = {
        "name": system.name,
        "n_states": system.n_states,
        "states": [{"element": b.element, "state": b.letter, "components": len(b.symbols), "lanes": b.lanes,
                    "offset": b.offset, "names": b.names() if b.size <= 200 else None} for b in system.states],
        "parameters": {p.name: (p.value if p.lanes == 1 else list(map(float, p.value)))
                       for p in system.parameters.values()},
        "matrices": {m.name: list(m.value.shape) for m in system.matrices.values()},
        "causality": {"storage": system.causality.storage, "resistors": system.causality.resistors,
                      "bonds": system.causality.effort_by},
        "eliminated": system.eliminated,
        "loops": system.loops,
        "assignments": [{"element": el, "kind": kind, "equations": rows([a.target for a in items],
                                                                         [a.expr for a in items])}
                        for el, kind, items in _groups(system.assignments)],
        "state_equations": rows([s for s, _, _ in system.derivatives], [e for _, e, _ in system.derivatives]),
    }
    return json.dumps(data, indent=2, sort_keys=False, default=str) + "\n"


FORMATS = {"text": to_text, "latex": to_latex, "json": to_json}
