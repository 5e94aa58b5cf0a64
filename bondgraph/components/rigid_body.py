"""A 3-D rigid body as a multibond graph (size-3 bonds), with its orientation as a unit quaternion.

    gravity (Se) -> <name>.v (1): <name>.linear (I, mass m)                  world-frame CM velocity
                    <name>.omega (1): <name>.angular (I-field, inertia J)     body-frame angular velocity
                                      <name>.gyro (MGY ring, 1/2 [h x])       Euler's gyroscopic term

The gyroscopic MGY is joined to the omega junction by two bonds (out and back in), so the junction sees
e2 - e1 = (1/2 [h x] + 1/2 [h x]) omega = h x omega: dh/dt = tau + h x omega, Euler's equations, with no power
(the term is skew). Position and orientation are kinematic states (no energy): dr/dt = p / m and
dq/dt = 1/2 q (x) (0, omega) + gain (1 - |q|^2) q, the last term holding |q| at 1 against round-off without
changing the exact solution. :meth:`RigidBody.point` adds the velocity of a body point, the paper's eq. 4,
through an MTF with modulus R(q) [r x].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..elements import MGY, MTF, I, One, Se, Zero
from ..graph import BondGraph
from ..symbols import state


def skew(v) -> sp.Matrix:
    """[v x]: the matrix with [v x] w = v x w."""
    x, y, z = v
    return sp.Matrix([[0, -z, y], [z, 0, -x], [-y, x, 0]])


def quaternion_matrix(q) -> sp.Matrix:
    """Rotation matrix (body to world) of the quaternion q = (w, x, y, z), normalised by |q|^2 so that it is
    a rotation even while |q| drifts from 1."""
    w, x, y, z = q
    n = w * w + x * x + y * y + z * z
    return sp.Matrix([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]) / n


@dataclass
class RigidBody:
    """Handle of a rigid body in a graph: names of its junctions and placeholders of its states."""

    name: str
    mass: sp.Expr
    inertia: sp.Matrix

    @property
    def velocity_junction(self) -> str:
        return f"{self.name}.v"

    @property
    def omega_junction(self) -> str:
        return f"{self.name}.omega"

    def momentum(self) -> sp.Matrix:
        return state(f"{self.name}.linear", 3)

    def body_angular_momentum(self) -> sp.Matrix:
        return state(f"{self.name}.angular", 3)

    def position(self) -> sp.Matrix:
        return state(f"{self.name}.position", 3)

    def orientation(self) -> sp.Matrix:
        return state(f"{self.name}.orientation", 4)

    def rotation(self) -> sp.Matrix:
        return quaternion_matrix(self.orientation())

    def omega_body(self) -> sp.Matrix:
        return self.inertia.inv() * self.body_angular_momentum()

    def world_angular_momentum(self) -> sp.Matrix:
        """Angular momentum about the CM in the world frame: R h."""
        return self.rotation() * self.body_angular_momentum()

    def point(self, graph: BondGraph, name: str, r_body) -> str:
        """A 0-junction ``name`` for the body-fixed point r_body (from the CM, body frame). Bond a source or a
        contact into it: its effort is the world-frame force applied to the body at that point, its flow the
        point's world velocity v_P = v_C + R (omega x r) (eq. 4 of the paper).

        Power flows from the point into the body: point -> v junction carries v_C; the arm MTF (omega in at
        port 1, modulus R [r x]) delivers -R (omega x r) into the point, so the 0-junction's balance leaves
        v_C + R (omega x r) for the external bond, and the torque r x R^T F reaches the omega junction."""
        graph.add(Zero(name, size=3))
        graph.add(MTF(f"{name}.arm", self.rotation() * skew(sp.Matrix(r_body))))
        graph.connect(name, self.velocity_junction)
        graph.connect(self.omega_junction, f"{name}.arm")
        graph.connect(f"{name}.arm", name)
        return name


def add_rigid_body(graph: BondGraph, name: str, mass, inertia, *, gravity=(0, 0, 0), position=(0, 0, 0),
                   velocity=(0, 0, 0), orientation=(1, 0, 0, 0), omega=(0, 0, 0), quaternion_gain=1.0
                   ) -> RigidBody:
    """Add a rigid body; ``inertia`` is the body-frame inertia tensor (3x3), ``omega`` the initial body-frame
    angular velocity; ``gravity`` an acceleration vector (may hold parameter symbols)."""
    mass = sp.sympify(mass)
    J = sp.Matrix(inertia)
    body = RigidBody(name, mass, J)
    graph.add(One(body.velocity_junction, size=3))
    graph.add(I(f"{name}.linear", mass=mass, size=3))
    graph.connect(body.velocity_junction, f"{name}.linear")
    graph.add(One(body.omega_junction, size=3))
    graph.add(I(f"{name}.angular", mass=J, size=3))
    graph.connect(body.omega_junction, f"{name}.angular")
    graph.add(MGY(f"{name}.gyro", skew(body.body_angular_momentum()) / 2))
    graph.connect(body.omega_junction, f"{name}.gyro")
    graph.connect(f"{name}.gyro", body.omega_junction)
    g_vec = [sp.sympify(a) for a in gravity]
    if any(a != 0 for a in g_vec):
        graph.add(Se(f"{name}.gravity", effort=[mass * a for a in g_vec]))
        graph.connect(f"{name}.gravity", body.velocity_junction)

    J_num = np.array(sp.Matrix(J).evalf(subs={p.symbol: p.value for p in graph.parameters.values()
                                              if p.lanes == 1}), dtype=float)
    mass_num = float(sp.sympify(mass).evalf(subs={p.symbol: p.value for p in graph.parameters.values()
                                                 if p.lanes == 1}))
    graph.set_initial(f"{name}.linear", mass_num * np.asarray(velocity, dtype=float))
    graph.set_initial(f"{name}.angular", J_num @ np.asarray(omega, dtype=float))
    graph.kinematic_state(f"{name}.position", position, list(body.momentum() / mass))
    q = body.orientation()
    w = body.omega_body()
    qw, qx, qy, qz = q
    half = sp.Rational(1, 2)
    rate = [half * (-qx * w[0] - qy * w[1] - qz * w[2]),
            half * (qw * w[0] + qy * w[2] - qz * w[1]),
            half * (qw * w[1] - qx * w[2] + qz * w[0]),
            half * (qw * w[2] + qx * w[1] - qy * w[0])]
    drift = quaternion_gain * (1 - (qw ** 2 + qx ** 2 + qy ** 2 + qz ** 2))
    graph.kinematic_state(f"{name}.orientation", orientation, [r + drift * c for r, c in zip(rate, q)])
    return body
