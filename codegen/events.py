"""The code of a model's events: each guard as one number (the least margin of its conditions, >= 0 where the
guard holds: the runtime locates where it rises through zero) and each jump as assignments to a copy of x."""

from __future__ import annotations

from typing import Any

from bondgraph.passes import EquationSystem


def event_code(system: EquationSystem, print_) -> list[dict[str, Any]]:
    """Per event: name, element, the guard's code and text, and its jumps as (offset, code, state element)."""
    offsets = system.offsets
    out = []
    for ev in system.events:
        margins = [print_(m) for _, m in ev.conditions]
        guard = margins[0] if len(margins) == 1 else f"min({', '.join(margins)})"
        out.append({"name": ev.name, "element": ev.element, "guard": guard,
                    "guard_text": ev.guard_text(),
                    "jumps": [(offsets[sym], print_(expr), element) for sym, expr, element in ev.jumps]})
    return out
