"""Penalty contact between a rigid sphere and an array of soft-body nodes (normal direction).

Per node i (one lane each), with d_i = s_i - c the vector from the sphere's centre c to the node's current
position s_i, the normal n_i = d_i / |d_i| (eq. 6 of the paper) and the gap g_i = R - |d_i| (the penetration,
positive in contact):

    sphere.v -> spread -> 0_contact <- spread <- sphere.omega ... arm (-[r_i x] R(q), r_i = R n_i)
    0_contact -> node junction (the soft body's attached nodes)
    0_contact -> MTF (n_i^T) -> 1_gap: gap (C, one-sided spring), damping (R, non-tensile)

The gap is a true C state: its rate is the flow n_i . (v_P - v_S), which is exactly the rate of the
geometric gap (n_i . (omega x r_i) = 0), so it is started at the geometric value and stays equal to it; the
spring stores (k/2) max(g, 0)^2. The damper force is max(c dg/dt, -k g) in contact and zero outside, so the
total normal force k g + f_R is never tensile (no glue on unloading) and the damper only dissipates.
The force on the node is f_n n_i; the sphere receives -f_n n_i at P_i = c + R n_i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..language.elements import MTF, TF, C, Modulus, One, R, Zero
from ..fem.component import SoftBody
from ..language.errors import ModelError
from ..language.graph import BondGraph
from ..language.symbols import effort, state
from .rigid_body import RigidBody, quaternion_matrix, skew


#: Where the tangential damper sits in the friction branch (add_sphere_contact's ``stick_law``).
STICK_LAWS = ("spring", "kelvin-voigt")


@dataclass
class SphereContact:
    """Handle of a contact array: its name, the nodes and the expressions of its geometry."""

    name: str
    nodes: np.ndarray
    gap: sp.Expr  # lane expression of the geometric gap (placeholders of the body and field states)
    normal: list  # lane expressions of n_i
    share: sp.Expr = sp.Integer(1)  # the part of each node's contact the lane carries (a lane parameter)


def _add_relaxation(graph: BondGraph, name: str, n: int, gap_state, k_m, tau) -> None:
    """The Maxwell branch: 1_gap_rate -> MTF H(g) -> 0: one-sided spring C and relaxing R."""
    junction = f"{name}.relaxation"
    stretch = state(f"{name}.relaxation_spring")
    graph.add(MTF(f"{name}.relaxation_gate", sp.Matrix([[sp.Heaviside(gap_state, 0)]]), lanes=n))
    graph.add(Zero(junction, size=1, lanes=n))
    graph.add(C(f"{name}.relaxation_spring", energy=lambda s: k_m / 2 * sp.Max(s, 0) ** 2, lanes=n))
    # the flow through the dashpot is s / tau whatever the force: power k_m max(s, 0) s / tau >= 0
    graph.add(R(f"{name}.relaxation_dashpot", flow=lambda e: stretch / tau, lanes=n))
    graph.connect(f"{name}.gap_rate", f"{name}.relaxation_gate")
    graph.connect(f"{name}.relaxation_gate", junction)
    graph.connect(junction, f"{name}.relaxation_spring")
    graph.connect(junction, f"{name}.relaxation_dashpot")


def add_sphere_contact(graph: BondGraph, name: str, body: RigidBody, radius, soft: SoftBody, junction: str,
                       *, stiffness, damping, exponent=1, relaxation_stiffness=None, relaxation_time=0.01,
                       friction=None, stick_stiffness=None, stick_damping=0, slip_viscosity=1e-3,
                       stick_law="spring", share=None) -> SphereContact:
    """Contact between ``body`` (a sphere of ``radius``) and the soft-body nodes attached at ``junction``.

    The normal law per node is a spring k g^e (``exponent`` e; 1 is the paper's linear penalty, 1.5 a
    Hertz-like node law) and a damper: c dg/dt for e = 1, the Hunt-Crossley c g^e dg/dt for e > 1, clipped so
    that the total is never tensile. With e > 1 the force rises from zero as a node touches, so the damper
    has no jump at contact, and a bounce loses energy in proportion to its impact speed
    (restitution about 1 - 2 c v / (3 k)).

    With ``relaxation_stiffness`` k_m, each node also gets a Maxwell branch in parallel (a standard linear
    solid, the usual model of a rubber's rate dependence): a one-sided spring k_m max(s, 0) whose stretch s
    follows the penetration rate and relaxes with the time ``relaxation_time`` tau, ds/dt = H(g) dg/dt -
    s / tau. A fast impact meets the extra stiffness k_m and loses energy in the relaxation; at rest s
    relaxes to zero, so the static law is k g^e alone. The branch never pulls (its force is k_m max(s, 0))
    and, gated by H(g), it exerts nothing out of contact.

    With ``friction`` (the coefficient mu), each node also gets a stick-slip friction branch on the
    tangential relative velocity H(g) P v_rel (P = I - n n^T, gated by contact): a stick spring
    (``stick_stiffness``, a 3-vector C state per node) in series with a slip element, plus a tangential
    damper (``stick_damping``) in parallel (outside the Coulomb limit: the scenes leave it off). The slip
    element lets the tangential part F_t of the spring force slide at
    v_slip = F_t max(|F_t| - mu N, 0) / (``slip_viscosity`` |F_t|), N the node's whole normal force: zero
    while |F_t| is below the Coulomb limit (stick), fast enough above it to hold |F_t| at the limit (slip);
    a normal part of the stretch, left behind as the normal turns, relaxes at the same rate. The stretch is
    therefore defined through every switch: held while sticking, limited while slipping, relaxed to zero
    when contact is lost (the limit is then zero), and zero again when contact is made. P = t t^T + b b^T
    for the paper's moving frame (eqs. 7-9), so the projection gives the same force for isotropic friction
    and has no division by zero when the sliding velocity vanishes.

    ``stick_law`` says where the tangential damper sits. "spring" (the default, as above): the stick spring
    alone is in series with the slip element and the damper acts beside the whole branch, so the Coulomb limit
    bounds the spring force only. "kelvin-voigt" (the paper's, after its refs. 8-9): the spring and the
    damper in parallel (a Kelvin-Voigt element, one 1-junction: a common velocity) in series with the slip
    element (a 0-junction: a common force), so the limit bounds the whole tangential force, damping included:
    |F_t| = mu N + ``slip_viscosity`` |v_slip| while slipping. The slip element's flow law cannot be inverted
    (it is zero over the stick range), so its force is the Kelvin-Voigt element's, k_t s + c_t (v - v_slip),
    which depends on v_slip: a nonlinear algebraic loop of 3 torn variables per node, solved by Newton in the
    generated module (one 3 x 3 Newton per lane, all lanes at once). With ``stick_damping`` 0 the two laws are
    the same.

    ``share`` (one number per node in (0, 1], default all 1) is the part of each node's contact this model
    carries: 1/2 on a plane of mirror symmetry, whose other half is the mirror image. Every coefficient of
    the lane (k, c, k_m, k_t, the tangential damping and the slip viscosity) is scaled by it, so the lane's
    states follow the whole node's (the slip rate is a ratio of two scaled forces) while its forces and
    energies are the share."""
    if stick_law not in STICK_LAWS:
        raise ModelError(f"contact '{name}': stick_law must be one of {', '.join(map(repr, STICK_LAWS))}, "
                         f"got {stick_law!r}")
    nodes, _ = soft.selections[junction]
    n = len(nodes)
    radius, k, c, power = (sp.sympify(v) for v in (radius, stiffness, damping, exponent))
    weight = sp.Integer(1)
    if share is not None:
        share = np.asarray(share, dtype=float)
        if share.shape != (n,) or not np.all((share > 0) & (share <= 1)):
            raise ModelError(f"contact '{name}': share must be {n} numbers in (0, 1], one per node")
        weight = graph.parameter(f"{name}_share", share)
        k, c = weight * k, weight * c
    if not (power.is_number and power >= 1):
        raise ModelError(f"contact '{name}': exponent must be a number >= 1 (a force with a finite slope at "
                         f"touch), got {exponent!r}")
    X = soft.mesh.nodes[nodes]
    ref = [graph.parameter(f"{name}_X{axis}", X[:, a]) for a, axis in enumerate("xyz")]
    u = soft.displacement(junction)
    centre = body.position()
    d = [ref[a] + u[a] - centre[a] for a in range(3)]
    dist = sp.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    normal = [d[a] / dist for a in range(3)]
    gap_geometric = radius - dist

    contact = f"{name}.point"
    graph.add(Zero(contact, size=3, lanes=n))
    graph.add(TF(f"{name}.spread_v", Modulus.spread(n)))
    graph.connect(body.velocity_junction, f"{name}.spread_v")
    graph.connect(f"{name}.spread_v", contact)
    rotation = quaternion_matrix(body.orientation())
    arm = -skew([radius * nk for nk in normal]) * rotation  # omega_world x r = -[r x] R omega_body
    graph.add(TF(f"{name}.spread_w", Modulus.spread(n)))
    graph.add(MTF(f"{name}.arm", arm, lanes=n))
    graph.connect(body.omega_junction, f"{name}.spread_w")
    graph.connect(f"{name}.spread_w", f"{name}.arm")
    graph.connect(f"{name}.arm", contact)
    graph.connect(contact, junction)

    rel = f"{name}.relative"  # common flow v_P - v_S; effort = normal + tangential force
    graph.add(One(rel, size=3, lanes=n))
    graph.connect(contact, rel)
    graph.add(MTF(f"{name}.normal", sp.Matrix([normal]), lanes=n))
    graph.add(One(f"{name}.gap_rate", size=1, lanes=n))
    gap_state = state(f"{name}.gap")
    penetration = sp.Max(gap_state, 0)
    spring_force = k * penetration ** power
    damper_scale = sp.Heaviside(gap_state, 0) if power == 1 else penetration ** power
    graph.add(C(f"{name}.gap", energy=lambda g: k / (power + 1) * sp.Max(g, 0) ** (power + 1), lanes=n))
    graph.add(R(f"{name}.damping", effort=lambda f: sp.Heaviside(gap_state, 0)
                * sp.Max(c * damper_scale * f, -spring_force), lanes=n))
    graph.connect(rel, f"{name}.normal")
    graph.connect(f"{name}.normal", f"{name}.gap_rate")
    graph.connect(f"{name}.gap_rate", f"{name}.gap")
    graph.connect(f"{name}.gap_rate", f"{name}.damping")
    if relaxation_stiffness is not None:
        _add_relaxation(graph, name, n, gap_state, weight * sp.sympify(relaxation_stiffness),
                        sp.sympify(relaxation_time))
    if friction is not None:
        if stick_stiffness is None:
            raise ModelError(f"contact '{name}': friction needs stick_stiffness (the stick spring's k_t)")
        mu, k_t, c_t, eta = (sp.sympify(v) for v in (friction, stick_stiffness, stick_damping, slip_viscosity))
        k_t, eta = weight * k_t, weight * eta
        c_t = weight * c_t if c_t != 0 else c_t
        nn = sp.Matrix(normal)
        # gated by contact: out of contact the friction branch sees no sliding and exerts no force
        graph.add(MTF(f"{name}.tangent", sp.Heaviside(gap_state, 0) * (sp.eye(3) - nn * nn.T), lanes=n))
        graph.add(One(f"{name}.slide", size=3, lanes=n))
        graph.add(Zero(f"{name}.friction", size=3, lanes=n))
        graph.add(C(f"{name}.stick", stiffness=k_t, size=3, lanes=n))
        # the Coulomb limit: mu times the whole normal force on the node (spring, damper and Maxwell branch)
        normal_force = effort(f"{name}.normal->{name}.gap_rate")
        limit = mu * sp.Max(normal_force, 0)

        def slip(force):
            # the tangential part slides at the Coulomb limit; a normal part (left by the normal's turning)
            # relaxes at once, so the stretch stays in the tangent plane
            along = force[0] * nn[0] + force[1] * nn[1] + force[2] * nn[2]
            tangential = [force[a] - along * nn[a] for a in range(3)]
            magnitude = sp.sqrt(sum(f ** 2 for f in tangential) + sp.Float(1e-30))
            rate = sp.Max(magnitude - limit, 0) / (eta * magnitude)
            return sp.Matrix([tangential[a] * rate + along * nn[a] / eta for a in range(3)])

        graph.add(R(f"{name}.slip", flow=slip, size=3, lanes=n))
        graph.connect(rel, f"{name}.tangent")
        graph.connect(f"{name}.tangent", f"{name}.slide")
        graph.connect(f"{name}.slide", f"{name}.friction")
        if stick_law == "kelvin-voigt":  # spring parallel damper (common velocity), in series with the slip
            graph.add(One(f"{name}.kelvin_voigt", size=3, lanes=n))
            graph.connect(f"{name}.friction", f"{name}.kelvin_voigt")
            graph.connect(f"{name}.kelvin_voigt", f"{name}.stick")
            stick_end = f"{name}.kelvin_voigt"
        else:  # the spring alone in series with the slip; the damper beside the whole branch
            graph.connect(f"{name}.friction", f"{name}.stick")
            stick_end = f"{name}.slide"
        graph.connect(f"{name}.friction", f"{name}.slip")
        if c_t != 0:
            graph.add(R(f"{name}.tangential_damping", r=c_t, size=3, lanes=n))
            graph.connect(stick_end, f"{name}.tangential_damping")
    # the gap state starts at the geometric gap of the initial configuration (undeformed block)
    c0 = graph.kinematic[f"{body.name}.position"][0]
    r0 = float(sp.sympify(radius).evalf(subs={p.symbol: p.value for p in graph.parameters.values()
                                              if p.lanes == 1}))
    graph.set_initial(f"{name}.gap", r0 - np.linalg.norm(X - c0[None, :], axis=1))
    return SphereContact(name, np.asarray(nodes), gap_geometric, normal, weight)
