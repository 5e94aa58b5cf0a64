"""dH/dt = P_in - P_dissipated at random states, for every model: catches any sign error in a junction."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import MODEL_NAMES


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_power_balance_at_random_states(compiled, name):
    model = compiled(name).Model()
    rng = np.random.default_rng(7)
    n = len(model.x0)
    for _ in range(5):
        x = model.x0 + rng.normal(size=n) * 0.05
        t = float(rng.uniform(0.01, 0.2))
        dx = model.rhs(t, x)
        h = 1e-3 * (np.linalg.norm(x) + 1e-3) / (np.linalg.norm(dx) + 1e-30)

        def central(step):
            return (model.energy(x + step * dx, t) - model.energy(x - step * dx, t)) / (2 * step)

        dH = (4 * central(h / 2) - central(h)) / 3  # Richardson: O(h^4), exact for quadratic energies
        p = model.power(t, x)
        balance = p["in"] - p["dissipated"]
        rounding = 1e3 * np.finfo(float).eps * abs(model.energy(x, t)) / h  # cancellation in the difference
        scale = abs(dH) + abs(p["in"]) + abs(p["dissipated"])
        assert abs(dH - balance) <= 1e-7 * scale + rounding, (dH, p)
        assert p["dissipated"] >= -1e-12
