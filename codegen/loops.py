"""The Newton solve of each nonlinear algebraic loop as a method of the generated Model: the residual and its
Jacobian printed after a CSE, warm-started from the last solution, the last inputs remembered (rhs, its
Jacobian and power() ask for the same root several times in one evaluation)."""

from __future__ import annotations

from typing import Any

import sympy as sp

from bondgraph.language.limits import NEWTON_MAX_STEPS, NEWTON_RTOL
from bondgraph.language.names import escape, literal


def loop_methods(system, printer, mark_lane=None) -> list[dict[str, Any]]:
    """What the template needs for each loop's method ``_loop<k>``. ``mark_lane(sym)`` tells the printers that
    a CSE temporary holds an array over lanes (so that it prints numpy's functions, not math's)."""
    out = []
    for loop in system.nonlinear_loops:
        scalar = len(loop.tears) == 1
        exprs = list(loop.residual) + list(loop.jacobian)
        repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_n"), order="none")
        if mark_lane is not None:
            for sym, e in repl:
                if printer.is_lane(e) or e.free_symbols & printer.lanes:
                    mark_lane(sym)
        k = len(loop.tears)
        fixed = _invariant(repl, set(loop.tears))
        residual = [printer(e) for e in reduced[:k]]
        jac = [printer(e) for e in reduced[k:]]
        tears = [printer(s) for s in loop.tears]
        args = [printer(s) for s in loop.inputs]
        out.append({
            "method": loop.method,
            "args": args,
            "at": "(" + ", ".join(args) + ("," if len(args) == 1 else "") + ")",
            "tears": tears,
            "scalar": scalar,
            "lanes": system.lanes.get(loop.tears[0]),  # one Newton per lane, vectorized over the lanes
            "residual_rows": residual,
            "jacobian_entries": [(i, j, jac[i * k + j]) for i in range(k) for j in range(k)],
            "elements": escape(", ".join(loop.elements)),
            "title": escape(loop.describe()),
            "invariant": [f"{s.name} = {printer(e)}" for s, e in repl if s in fixed],
            "temporaries": [f"{s.name} = {printer(e)}" for s, e in repl if s not in fixed],
            "residual": residual[0] if scalar else "numpy.array([" + ", ".join(residual) + "])",
            "jacobian": jac[0] if scalar else "numpy.array([" + ", ".join(
                "[" + ", ".join(jac[i * k:(i + 1) * k]) + "]" for i in range(k)) + "])",
            "residual_text": [escape(f"0 = {r}") for r in loop.residual],
            "message": literal(f"the {loop.describe()} did not converge in {NEWTON_MAX_STEPS} Newton steps"),
            "prefix": literal(f"the {loop.describe()} failed: "),
            "max_steps": NEWTON_MAX_STEPS,
            "rtol": "self.loop_rtol",  # NEWTON_RTOL, or what simulate ties to its own rtol
            "sensitivity": _sensitivity(loop, printer, mark_lane) if loop.numeric_sensitivity else None,
        })
    return out


def _sensitivity(loop, printer, mark_lane) -> dict[str, Any]:
    """What the template needs for ``_loop<k>_sensitivity``: dr/dT and dr/du at the root, after a CSE."""
    k, m = len(loop.tears), len(loop.inputs)
    du = sp.Matrix(loop.residual).jacobian(loop.inputs)
    exprs = list(loop.jacobian) + list(du)
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_s"), order="none")
    if mark_lane is not None:
        for sym, e in repl:
            if printer.is_lane(e) or e.free_symbols & printer.lanes:
                mark_lane(sym)
    return {
        "inputs": m,
        "temporaries": [f"{s.name} = {printer(e)}" for s, e in repl],
        "jacobian_entries": [(i, j, printer(reduced[i * k + j])) for i in range(k) for j in range(k)],
        "input_entries": [(i, j, printer(reduced[k * k + i * m + j])) for i in range(k) for j in range(m)
                          if reduced[k * k + i * m + j] != 0],
    }


def _invariant(replacements, tears: set) -> set:
    """The CSE temporaries that do not depend on the torn variables: computed once, before the Newton steps."""
    varying = set(tears)
    for sym, expr in replacements:
        if expr.free_symbols & varying:
            varying.add(sym)
    return {sym for sym, _ in replacements if sym not in varying}
