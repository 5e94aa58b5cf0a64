"""dH/dt = P_in - P_dissipated at random states, for every model: catches any sign error in a junction."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import MODEL_NAMES, power_residual


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_power_balance_at_random_states(compiled, name):
    model = compiled(name).Model()
    rng = np.random.default_rng(7)
    n = len(model.x0)
    for _ in range(5):
        x = model.x0 + rng.normal(size=n) * 0.05
        t = float(rng.uniform(0.01, 0.2))
        residual, allowed = power_residual(model, x, t)
        assert abs(residual) <= allowed, (name, residual, allowed)
        assert model.power(t, x)["dissipated"] >= -1e-12
