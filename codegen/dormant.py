"""Dormant lanes: a lane loop of the C rhs computes, for the lanes whose switches are off and whose latent
states are zero, a body simplified under those facts (a contact node away from the sphere: no force, no
friction, only its gap's rate), and the full body for the others.

The facts, for the lanes of one size:

- a *switch state* is a lane state that a switch reads directly (``Heaviside(q)``, ``Max(0, q)``,
  ``Min(0, q)``); off means ``q < 0``, or ``q <= 0`` where the body with such switches at zero is the body
  below zero evaluated there;
- a *latent state* is any other lane state of that size whose rate is zero under the facts when it is zero
  itself (a stick spring's stretch away from contact), found as a fixpoint from all of them.

The simplified body is the full one with the facts substituted, each lane signal that becomes a number
carried into the signals after it, and what then reaches no stored array, no rate and no sum dropped. Its
numbers equal the full body's for those lanes to round-off (sympy folds what the facts make constant; the
full body computes the same zeros in floating point, unless another input of the lane is not finite: then
0 * inf is NaN there and 0 here). A lane where a test fails or a tested state is NaN takes the full body; a
loop whose simplified body would divide by a carried zero or take a root of a negative state has no gate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import sympy as sp

from .cprinter import PREFIX, c_name

#: the simplified body must drop at least this share of the full body's statements to be worth a branch
MIN_SAVING = 0.25


@dataclass
class Gate:
    """The facts for the lanes of size ``n``: (state, strict) switch states, latent states, and each loop
    statement's simplified C text (by the statement's index; None: dropped)."""

    n: int
    switches: list = field(default_factory=list)
    latent: list = field(default_factory=list)
    texts: dict = field(default_factory=dict)

    @property
    def condition(self) -> str:
        tests = [f"{c_name(q)}[i] {'<' if strict else '<='} 0" for q, strict in self.switches]
        tests += [f"{c_name(q)}[i] == 0" for q in self.latent]
        return " && ".join(tests)


def _switch_states(items, states: set) -> set:
    found = set()
    for item in items:
        for h in item.expr.atoms(sp.Heaviside):
            if h.args[0] in states:
                found.add(h.args[0])
        for m in item.expr.atoms(sp.Max, sp.Min):
            if any(a == 0 for a in m.args):
                found |= {a for a in m.args if a in states}
    return found


def _simplified(items, facts: dict, exprs=None) -> tuple[list, dict]:
    """Each item's expression (or its entry of ``exprs``) under ``facts`` (symbol -> value), the lane signals
    that become numbers carried on; and the facts with those signals."""
    known = dict(facts)
    out = []
    for item, expr in zip(items, exprs if exprs is not None else [item.expr for item in items]):
        value = expr.xreplace(known)
        out.append(value)
        if item.target is not None and item.op == "=" and value.is_Number:
            known[item.target] = value
    return out, known


def _under(items, switches, latent, at_zero=()) -> tuple[list, dict]:
    """The items' expressions with the switch states negative (those in ``at_zero``: zero) and the latent
    states zero, written in the states again; and the facts with the signals that became numbers."""
    dummies = {q: sp.Dummy(f"neg_{q.name}", positive=True) for q in switches if q not in at_zero}
    facts = {q: -z for q, z in dummies.items()}
    facts.update({q: sp.Integer(0) for q in list(latent) + list(at_zero)})
    values, known = _simplified(items, facts)
    back = {z: -q for q, z in dummies.items()}
    return [v.xreplace(back) for v in values], known


def _off_at_zero(items, switches, latent, values, most: int = 6) -> set:
    """The switches that are off at zero as below it: those for which the body with any of them at zero (the
    others below) is the body below zero evaluated there. All or none of those found one at a time; none
    past ``most`` of them (2**most bodies to compare)."""
    def same(at_zero) -> bool:
        body, _ = _under(items, switches, latent, at_zero=at_zero)
        return _simplified(items, {q: sp.Integer(0) for q in at_zero}, values)[0] == body

    single = [q for q in switches if same((q,))]
    if len(single) > most:
        return set()
    for size in range(2, len(single) + 1):
        if not all(same(subset) for subset in combinations(single, size)):
            return set()
    return set(single)


def find_gate(items, states: set, rates: dict, n: int, printer) -> Gate | None:
    """The gate of one loop's statements ``items`` over ``n`` lanes (each with .expr, .target (a lane signal
    or None), .op ("=", "+=" or another reduction), .fmt (its C with {v} for the value), .local and
    .accumulates), given the lane states of that size, each one's rate (an expression) and ``printer``
    (expression -> C); None when the facts leave too little out."""
    if not items:
        return None
    switches = sorted(_switch_states(items, states), key=lambda s: s.name)
    read = set().union(*(item.expr.free_symbols for item in items))
    latent = sorted((q for q in states & read if q not in switches), key=lambda s: s.name)
    while True:  # the latent states: those whose rate is zero when they all are
        _, known = _under(items, switches, latent)
        keep = [q for q in latent if q in rates and rates[q].xreplace(known) == 0]
        if keep == latent:
            break
        latent = keep
    if not switches and not latent:
        return None
    values, _ = _under(items, switches, latent)
    gentle = _off_at_zero(items, switches, latent, values)
    strict = [(q, q not in gentle) for q in switches]
    if any(v.has(sp.zoo, sp.nan, sp.oo, sp.I) for v in values):  # a carried zero divides, a root of q < 0
        return None
    gate = Gate(n, strict, latent)
    needed: set = set()
    kept = 0
    for index in range(len(items) - 1, -1, -1):  # backward: what the simplified body still needs
        item, value = items[index], values[index]
        carried = item.target is not None and item.op == "=" and value.is_Number
        unread = item.target is not None and PREFIX + item.target.name not in needed
        if item.local and (carried or unread) or item.op == "+=" and value == 0:
            gate.texts[index] = None  # carried into its readers, read by none, or a sum's zero
            continue
        gate.texts[index] = item.fmt.format(v=printer(value))
        needed |= {PREFIX + s.name for s in value.free_symbols} | set(item.accumulates)
        kept += 1
    if kept > (1.0 - MIN_SAVING) * len(items):
        return None
    return gate
