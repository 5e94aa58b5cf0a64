"""States of the sphere-on-block scenes built by hand, for benchmarks that must not pay for a simulation first.

The block is undeformed and at rest; the sphere's height and speed are set, and every contact gap state is
set to its node's geometric gap, so the state is consistent (the gap states equal R - |d_i|).
"""

from __future__ import annotations

import numpy as np

BLOCK_TOP = 0.03  # m: the scenes' block height (bondgraph.scenes.sphere_on_block's default size)


def _index(model, name: str) -> int:
    return model.state_names.index(name)


def with_sphere_at(model, height: float, vz: float = 0.0) -> np.ndarray:
    """``model.x0`` with the sphere's CM at ``height`` (m) moving at ``vz`` (m/s) along z, gaps consistent."""
    x = model.x0
    x[_index(model, "ball.position.x[2]")] = height
    x[_index(model, "ball.linear.p[2]")] = model.parameters["mass"] * vz
    centre = x[[_index(model, f"ball.position.x[{a}]") for a in range(3)]]
    nodes = np.column_stack([model.parameters[f"contact_X{axis}"] for axis in "xyz"])
    gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
    x[gaps] = model.parameters["radius"] - np.linalg.norm(nodes - centre, axis=1)
    return x


def pressed(model, depth: float = 1e-3) -> np.ndarray:
    """The sphere ``depth`` (m) into the undeformed block's top face, at rest: a few nodes in contact."""
    return with_sphere_at(model, BLOCK_TOP + model.parameters["radius"] - depth)


def just_above_contact(model, clearance: float = 1e-4, drop_height: float = 0.08) -> np.ndarray:
    """The drop just before it touches: the CM ``clearance`` (m) above touching, falling at the speed of a
    free fall from ``drop_height`` (Case 1's start); the block undeformed (its sag under gravity left out)."""
    height = BLOCK_TOP + model.parameters["radius"] + clearance
    speed = np.sqrt(2 * model.parameters["g_acc"] * (drop_height - height))
    return with_sphere_at(model, height, -speed)
