"""Human-readable forms of an EquationSystem: text, LaTeX (see ``bondgraph.latex``) and JSON.

Components of a small vector bond are printed together as one vector equation when they share a form
(``e_spring = k q_spring``), never as n scalar copies; lanes (block-level vectors) are already vectors.
"""

from __future__ import annotations

import json
import sympy as sp

from .passes import EquationSystem
from .passes.modes import readable
from .latex import document, equations_latex
from .language.limits import LISTED_STATE_NAMES_MAX
from .language.names import one_line
from .rows import element_groups, vector_rows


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
    if system.switched is not None:
        return "\n".join(lines + _modes_text(system)) + "\n"
    lines += _equations_text(system)
    return "\n".join(lines) + "\n"


def _modes_text(system: EquationSystem) -> list[str]:
    """A switched graph's equations, mode by mode, with the guards that leave it and the jump into it."""
    name = one_line
    sw = system.switched
    lines = ["Switched junctions: " + ", ".join(f"{name(s.junction)} ({s.kind}-junction, initially "
                                                f"{'on' if s.initially else 'off'})" for s in sw.switches)]
    if system.events:
        lines += _events_text(system, "Events in every mode (each jump reads the state before it, then meets the "
                                      "mode's constraints):")
    for mode in sw.modes:
        lines += ["", f"Mode {mode.index}: {name(mode.name)}" + (" (initial)" if mode.index == sw.initial else "")]
        if mode.system is None:
            lines.append(f"  Causal conflict (a run that enters it stops there): {name(mode.conflict)}")
            continue
        lines += ["  " + line if line else line for line in _equations_text(mode.system, events=False)]
        lines.append("  Leaves when:")
        for s, on, (relation, _) in zip(sw.switches, mode.setting, mode.guards):
            lines.append(f"    {name(s.junction)} turns {'off' if on else 'on'}: {name(readable(relation))}")
        lines.append("  Entering it:")
        lines += [f"    {sym} -> {expr}" for sym, expr, _ in mode.enter]
    return lines


def _equations_text(system: EquationSystem, events: bool = True) -> list[str]:
    """Causality, loops, causal assignments, state equations and (``events``) events of one system or mode."""
    name = one_line
    lines = []
    causality = system.causality
    lines.append("Causality: " + ", ".join([f"{name(k)} {v}" for k, v in causality.storage.items()]
                                           + [f"{name(k)} {v}" for k, v in causality.resistors.items()]))
    if system.eliminated:
        lines.append("Derivative causality eliminated: " + ", ".join(map(name, system.eliminated)))
    newton = {tuple(loop.elements): loop for loop in system.nonlinear_loops}
    for loop in system.loops:
        if tuple(loop) not in newton:
            lines.append("Algebraic loop solved through: " + ", ".join(map(name, loop)))
            continue
        nl = newton[tuple(loop)]
        lines.append("Nonlinear algebraic loop through: " + ", ".join(map(name, loop)) + "; solved by Newton on "
                     + ", ".join(map(str, nl.tears)) + " in the module, the residual")
        lines += [f"  0 = {r}" for r in nl.residual]
    for nl in system.nonlinear_loops:
        if nl.title is not None:
            lines.append(f"{one_line(nl.title[0].upper() + nl.title[1:])}: solved by Newton on "
                         f"{', '.join(map(str, nl.tears))} in the module, the residual")
            lines += [f"  0 = {r}" for r in nl.residual]
    lines.append("")
    lines.append("Causal assignments:")
    current = None
    groups = element_groups(system.assignments)
    for element, kind, items in groups:
        if element != current:
            lines.append(f"  # {name(element)} ({kind})")
            current = element
        for target, expr, _ in vector_rows(system, [a.target for a in items], [a.expr for a in items]):
            lines.append(f"  {target} = {_str(expr)}{_lane_note(system, target)}")
    lines.append("")
    lines.append("State equations:")
    syms = [s for s, _, _ in system.derivatives]
    exprs = [e for _, e, _ in system.derivatives]
    for target, expr, _ in vector_rows(system, syms, exprs):
        lines.append(f"  d{target}/dt = {_str(expr)}")
    if system.events and events:
        lines.append("")
        lines += _events_text(system, "Events (located in the module; each jump reads the state before it):")
    return lines


def _events_text(system: EquationSystem, heading: str) -> list[str]:
    lines = [heading]
    for ev in system.events:
        lines.append(f"  {one_line(ev.name)} ({one_line(ev.element)}): when {ev.guard_text()}")
        lines += [f"    {sym} -> {expr}" for sym, expr, _ in ev.jumps]
    return lines


def _str(expr) -> str:
    if isinstance(expr, sp.MatrixBase):
        return "[" + ", ".join(str(e) for e in expr) + "]"
    return str(expr)


def to_latex(system: EquationSystem, standalone: bool = True) -> str:
    """The equations as a standalone LaTeX document, or (``standalone=False``) as one math-mode block."""
    return document(system) if standalone else equations_latex(system)


def to_json(system: EquationSystem) -> str:
    def rows(targets, exprs):
        return [{"target": str(t), "expr": _str(e), "form": form or "scalar"}
                for t, e, form in vector_rows(system, targets, exprs)]

    def equations(system):
        return {
            "causality": {"storage": system.causality.storage, "resistors": system.causality.resistors,
                          "bonds": system.causality.effort_by},
            "eliminated": system.eliminated,
            "loops": system.loops,
            "nonlinear_loops": [{"elements": nl.elements, "tears": [str(v) for v in nl.tears],
                                 "inputs": [str(v) for v in nl.inputs], "residual": [str(r) for r in nl.residual]}
                                for nl in system.nonlinear_loops],
            "assignments": [{"element": el, "kind": kind, "equations": rows([a.target for a in items],
                                                                             [a.expr for a in items])}
                            for el, kind, items in element_groups(system.assignments)],
            "state_equations": rows([s for s, _, _ in system.derivatives], [e for _, e, _ in system.derivatives]),
        }

    data = {
        "name": system.name,
        "n_states": system.n_states,
        "states": [{"element": b.element, "state": b.letter, "components": len(b.symbols), "lanes": b.lanes,
                    "offset": b.offset, "names": b.names() if b.size <= LISTED_STATE_NAMES_MAX else None} for b in system.states],
        "parameters": {p.name: (p.value if p.lanes == 1 else list(map(float, p.value)))
                       for p in system.parameters.values()},
        "matrices": {m.name: list(m.value.shape) for m in system.matrices.values()},
        **equations(system),
        "events": [{"name": ev.name, "element": ev.element, "guard": [str(rel) for rel, _ in ev.conditions],
                    "jumps": [{"target": str(sym), "expr": str(expr), "state": element}
                              for sym, expr, element in ev.jumps]} for ev in system.events],
    }
    sw = system.switched
    if sw is not None:
        data["switches"] = [{"junction": s.junction, "kind": s.kind, "on": readable(s.on), "off": readable(s.off),
                             "initially": s.initially} for s in sw.switches]
        data["modes"] = [{"index": mode.index, "name": mode.name, "conflict": mode.conflict}
                         if mode.system is None else
                         {"index": mode.index, "name": mode.name, "initial": mode.index == sw.initial,
                          **equations(mode.system),
                          "leaves": [{"junction": s.junction, "turns": "off" if on else "on",
                                      "when": readable(relation), "margin": str(m)}
                                     for s, on, (relation, m) in zip(sw.switches, mode.setting, mode.guards)],
                          "enter": [{"target": str(sym), "expr": str(expr), "state": element}
                                    for sym, expr, element in mode.enter]} for mode in sw.modes]
    return json.dumps(data, indent=2, sort_keys=False, default=str) + "\n"


FORMATS = {"text": to_text, "latex": to_latex, "json": to_json}
