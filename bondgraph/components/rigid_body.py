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

A body may be held to fewer axes (``translations="xz", rotations="y"``: the motion of a body on a plane of
mirror symmetry y = const). Its momenta then have one component per free axis, in I elements on junctions
of that size, and a TF embeds their velocities in the 3-vector junctions that forces connect to; the
transposed TF drops the force and torque components along the held axes (the plane's reaction). A body
turning about one axis has no gyroscopic term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..language.elements import MGY, MTF, TF, I, One, Se, Zero
from ..language.errors import ModelError
from ..language.graph import BondGraph
from ..language.symbols import state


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


AXES = "xyz"


def _embedding(axes: str) -> sp.Matrix:
    """The 3 x len(axes) matrix that places the components along ``axes`` into a 3-vector."""
    return sp.Matrix([[1 if row == AXES.index(a) else 0 for a in axes] for row in range(3)])


@dataclass
class RigidBody:
    """Handle of a rigid body in a graph: names of its junctions and placeholders of its states."""

    name: str
    mass: sp.Expr
    inertia: sp.Matrix
    translations: str = AXES  # free axes
    rotations: str = AXES

    @property
    def velocity_junction(self) -> str:
        return f"{self.name}.v"

    @property
    def omega_junction(self) -> str:
        return f"{self.name}.omega"

    def momentum(self) -> sp.Matrix:
        """World-frame momentum, a 3-vector (zero along held axes)."""
        p = state(f"{self.name}.linear", len(self.translations))
        return p if self.translations == AXES else _embedding(self.translations) * p

    def body_angular_momentum(self) -> sp.Matrix:
        """Body-frame angular momentum, a 3-vector (zero along held axes)."""
        h = state(f"{self.name}.angular", len(self.rotations))
        return h if self.rotations == AXES else _embedding(self.rotations) * h

    def position(self) -> sp.Matrix:
        return state(f"{self.name}.position", 3)

    def orientation(self) -> sp.Matrix:
        return state(f"{self.name}.orientation", 4)

    def rotation(self) -> sp.Matrix:
        return quaternion_matrix(self.orientation())

    def omega_body(self) -> sp.Matrix:
        if self.rotations == AXES:
            return self.inertia.inv() * self.body_angular_momentum()
        S = _embedding(self.rotations)
        return S * (S.T * self.inertia * S).inv() * state(f"{self.name}.angular", len(self.rotations))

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


def _held(graph: BondGraph, name: str, junction: str, axes: str, inertia) -> None:
    """An I element with one component per free axis, on a junction of that size, embedded by a TF in the
    3-vector ``junction``."""
    graph.add(One(f"{name}.free", size=len(axes)))
    graph.add(I(name, mass=inertia, size=len(axes)))
    graph.connect(f"{name}.free", name)
    graph.add(TF(f"{name}.embed", _embedding(axes)))
    graph.connect(f"{name}.free", f"{name}.embed")
    graph.connect(f"{name}.embed", junction)


def add_rigid_body(graph: BondGraph, name: str, mass, inertia, *, gravity=(0, 0, 0), position=(0, 0, 0),
                   velocity=(0, 0, 0), orientation=(1, 0, 0, 0), omega=(0, 0, 0), quaternion_gain=1.0,
                   translations: str = "xyz", rotations: str = "xyz") -> RigidBody:
    """Add a rigid body; ``inertia`` is the body-frame inertia tensor (3x3), ``omega`` the initial body-frame
    angular velocity; ``gravity`` an acceleration vector (may hold parameter symbols). ``translations`` and
    ``rotations`` name the free axes (all three by default)."""
    for label, axes in (("translations", translations), ("rotations", rotations)):
        if not axes or set(axes) - set(AXES) or "".join(sorted(axes)) != axes:
            raise ModelError(f"rigid body '{name}': {label} must be distinct axes among 'xyz' in order, "
                             f"got {axes!r}")
    if len(rotations) == 2:
        raise ModelError(f"rigid body '{name}': rotations may be all three axes or one, not {rotations!r}")
    mass = sp.sympify(mass)
    J = sp.Matrix(inertia)
    body = RigidBody(name, mass, J, translations, rotations)
    graph.add(One(body.velocity_junction, size=3))
    if translations == AXES:
        graph.add(I(f"{name}.linear", mass=mass, size=3))
        graph.connect(body.velocity_junction, f"{name}.linear")
    else:
        _held(graph, f"{name}.linear", body.velocity_junction, translations, mass)
    graph.add(One(body.omega_junction, size=3))
    if rotations == AXES:
        graph.add(I(f"{name}.angular", mass=J, size=3))
        graph.connect(body.omega_junction, f"{name}.angular")
        graph.add(MGY(f"{name}.gyro", skew(body.body_angular_momentum()) / 2))
        graph.connect(body.omega_junction, f"{name}.gyro")
        graph.connect(f"{name}.gyro", body.omega_junction)
    else:  # about one axis: h is parallel to omega, so h x omega = 0
        S = _embedding(rotations)
        _held(graph, f"{name}.angular", body.omega_junction, rotations, S.T * J * S)
    g_vec = [sp.sympify(a) for a in gravity]
    if any(a != 0 for a in g_vec):
        graph.add(Se(f"{name}.gravity", effort=[mass * a for a in g_vec]))
        graph.connect(f"{name}.gravity", body.velocity_junction)

    J_num = np.array(sp.Matrix(J).evalf(subs={p.symbol: p.value for p in graph.parameters.values()
                                              if p.lanes == 1}), dtype=float)
    mass_num = float(sp.sympify(mass).evalf(subs={p.symbol: p.value for p in graph.parameters.values()
                                                 if p.lanes == 1}))
    v0, w0 = np.asarray(velocity, dtype=float), np.asarray(omega, dtype=float)
    for label, axes, values in (("velocity", translations, v0), ("omega", rotations, w0)):
        held = [AXES.index(a) for a in AXES if a not in axes]
        if np.any(values[held] != 0):
            raise ModelError(f"rigid body '{name}': the initial {label} must be zero along the held axes")
    free_t, free_r = [AXES.index(a) for a in translations], [AXES.index(a) for a in rotations]
    graph.set_initial(f"{name}.linear", (mass_num * v0)[free_t])
    graph.set_initial(f"{name}.angular", (J_num @ w0)[free_r] if rotations == AXES
                      else J_num[np.ix_(free_r, free_r)] @ w0[free_r])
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
