"""The bounds the paper's scenes are held to: the paper's figures with their tolerances, and our own checks of
a clean rest (no drift, no creep). One table, read by the main job's summary, the tests and the benchmarks.

>>> [c["status"] for c in check(1, {"first_impact_indentation_mm": 7.8, "lateral_drift_mm": 0.1})][:2]
['within', 'left out: not reported']
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Bound:
    """A measured number's bound: ``text`` as printed, ``holds`` its test."""
    text: str
    holds: Callable[[object], bool]


def near(centre: float, tolerance: float) -> Bound:
    return Bound(f"{centre:g} +- {tolerance:g}", lambda v: abs(v - centre) <= tolerance)


def below(limit: float) -> Bound:
    return Bound(f"< {limit:g}", lambda v: v < limit)


DECREASING = Bound("at least 2, decreasing", lambda v: len(v) >= 2 and bool(np.all(np.diff(v) < 0)))

# per case, in the order measure() reports them; the paper's figures: Case 1's indentations (Fig. 4),
# Case 2's rolled distance and rolling without slip
BOUNDS = {
    1: {"first_impact_indentation_mm": near(7.7, 0.3),
        "rest_indentation_mm": near(2.42, 0.1),
        "rest_contact_force_over_mg": near(1.0, 1e-3),
        "rest_speed_mm_s": below(1.0),
        "lateral_drift_mm": below(1e-6),
        "bounce_apexes_m": DECREASING},
    2: {"rest_contact_force_over_mg": near(1.0, 1e-3),
        "rest_speed_mm_s": below(1.0),
        "rolled_distance_at_1.5s_m": near(0.1511, 0.005),
        "rolling_ratio_omega_y_R_over_vx": near(1.0, 0.05),
        "at_rest_from_s": below(2.6)},
}


def check(case: int, numbers: dict) -> list[dict]:
    """Each bound of ``case`` against ``numbers`` (as measure() returns them): name, value, bound, and status
    "within", "outside", or "left out: <why>" (the run's reason, from numbers["left_out"])."""
    left_out = numbers.get("left_out", {})
    checks = []
    for name, bound in BOUNDS[case].items():
        value = numbers.get(name)
        if value is None:
            why = next((w for group, w in left_out.items() if _names(group, name)), "not reported")
            status = f"left out: {why}"
        else:
            status = "within" if bound.holds(value) else "outside"
        checks.append({"name": name, "value": value, "bound": bound.text, "status": status})
    return checks


def _names(group: str, name: str) -> bool:
    """Whether a left_out key ("rest_*", or names joined by ", ") covers ``name``."""
    return any(name.startswith(p[:-1]) if p.endswith("*") else name == p
               for p in (p.strip() for p in group.split(",")))
