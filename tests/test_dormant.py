"""codegen/dormant.py on a few statements: which lane states are switches (and whether off includes zero),
which are latent, and what the simplified body keeps."""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from codegen.dormant import find_gate

q, r, v, k, c = sp.symbols("q r v k c")
s1, s2, s3, f_r = sp.symbols("s1 s2 s3 f_r")


@dataclass
class Item:
    target: object
    expr: object
    local: bool = True
    op: str = "="
    accumulates: set = field(default_factory=set)

    @property
    def fmt(self):
        return f"{'dx' if self.target is None else self.target}[i] = {{v}};"


def _items(at_switch):
    return [Item(s1, k * sp.Max(0, q) ** sp.Rational(3, 2)),
            Item(s2, at_switch * v, local=False),  # read after the loop
            Item(s3, sp.sqrt(v ** 2 + r ** 2) * s1 + c * r),  # read by the rates only
            Item(f_r, -c * r * s2 + s3 * r, local=False),
            Item(None, s1 + v),  # q's rate: not zero away from contact
            Item(None, f_r)]


def test_a_switch_that_is_half_on_at_zero_is_tested_strictly():
    rates = {q: s1 + v, r: f_r}
    gate = find_gate(_items(sp.Heaviside(q)), {q, r}, rates, 4, str)
    assert gate.switches == [(q, True)] and gate.latent == [r]
    assert gate.condition == "b_q[i] < 0 && b_r[i] == 0"
    # s1 and s3 are carried as zeros; s2 and f_r are stored as zeros, and f_r carried into its rate
    assert [gate.texts[i] for i in range(6)] == [None, "s2[i] = 0;", None, "f_r[i] = 0;", "dx[i] = v;",
                                               "dx[i] = 0;"]


def test_a_switch_off_at_zero_is_tested_with_zero_included():
    gate = find_gate(_items(sp.Heaviside(q) * sp.Max(0, q)), {q, r}, {q: s1 + v, r: f_r}, 4, str)
    assert gate.switches == [(q, False)] and gate.condition == "b_q[i] <= 0 && b_r[i] == 0"


def test_a_state_whose_rate_stays_is_not_latent_and_too_little_left_out_is_no_gate():
    items = [Item(s1, v * r, local=False), Item(None, s1 + c)]  # r's rate is c when r = 0: not latent
    assert find_gate(items, {r}, {r: s1 + c}, 4, str) is None


def test_switches_off_at_zero_one_at_a_time_but_not_together_are_tested_strictly():
    q2 = sp.Symbol("q2")
    both = c * sp.Heaviside(q, 1) * sp.Heaviside(q2, 1)  # at q = q2 = 0 only: c
    items = [Item(s1, both * v ** 3), Item(s2, s1 + v, local=False), Item(None, s2), Item(None, s2 * 0 + v)]
    gate = find_gate(items, {q, q2}, {q: s2, q2: v}, 4, str)
    assert gate.condition == "b_q[i] < 0 && b_q2[i] < 0"  # each alone at zero is off, both at once not


def test_no_gate_where_the_simplified_body_divides_by_a_carried_zero_or_roots_a_negative_state():
    divides = [Item(s1, k * sp.Max(0, q)), Item(s2, v / s1, local=False), Item(s3, v * s1), Item(None, s3 + v)]
    assert find_gate(divides, {q}, {q: s3 + v}, 4, str) is None
    roots = [Item(s1, k * sp.Max(0, q)), Item(s2, v * sp.sqrt(q), local=False), Item(s3, s1 * c),
             Item(None, s3 + v)]
    assert find_gate(roots, {q}, {q: s3 + v}, 4, str) is None  # sqrt(q) below zero: imaginary
    assert find_gate(roots[:1] + roots[2:], {q}, {q: s3 + v}, 4, str).condition == "b_q[i] <= 0"
