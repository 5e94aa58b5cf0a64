"""The paper's scene: a rigid sphere on the FEM silicone-rubber block (its Fig. 2), assembled from components.

    block (C-, I-, R-fields, bottom face fixed) -- top-face nodes -- contact array -- sphere (rigid body)
    gravity on both; optional push (a time-windowed Se on the sphere) and optional PD controllers

Only what a scene asks for is added: Case 1 has no push and no controllers. The PD controllers hold the
sphere where it is when they engage: their P term acts on the displacement since the engagement time t_c,
a kinematic state e with de/dt = step(t - t_c) v (for rotation, the body-frame rotation vector integrated
the same way), so F = -step(t - t_c) (K_p e + K_d v).

Outputs (``result.outputs``): ``cm``, ``p``, ``L`` (world frame, about the CM), ``orientation``, ``marker``,
``indentation`` (how far the CM is below its height resting on the undeformed block: the paper's
"deformation"), ``max_deformation`` (the largest downward top-face displacement), ``contact_count``,
``contact_area``, ``contact_forces`` (n_t x n_top x 3, force on each top-face node) and ``contact_nodes``.
The table ``contact_forces.nodes`` names the mesh node of each of its lanes (for ParaView export).

``contact_nodes="boundary"`` puts a contact lane on every boundary node of the block instead of the top face
only: an untrimmed variant for measuring what trimming saves (benchmarks/trimming.py). The outputs then run over
those lanes (``contact_area`` weights each node by its share of the block's surface).

``mirror=True`` models half the scene, for a sphere on the block's middle plane y = width / 2 moving in it:
the block's half y <= width / 2 with that plane's y DOFs fixed (its nodes slide in it), the sphere held to
x-z translation and rotation about y with half its mass, inertia, gravity, push and controller forces, and
the plane's contact lanes carrying half their node's contact (``share``). Its states follow the whole scene's
symmetric motion exactly, and no round-off can break the symmetry: the whole scene's symmetric rest is
unstable to rolling sideways (benchmarks/rest_stability.py), and this one holds it. The outputs are the whole
scene's (momenta, counts and areas doubled back; ``contact_forces`` the force on each half-block top node as
the whole scene has it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .components import add_rigid_body, add_sphere_contact
from .language.elements import Se
from .language.errors import ModelError
from .fem import add_soft_body, box_mesh
from .language.graph import BondGraph
from .language.symbols import LaneMin, LaneSum, effort, state, step


@dataclass
class Push:
    """A force ``force`` (3-vector, N) on the sphere's CM from ``start`` for ``duration`` seconds."""

    force: tuple
    start: float
    duration: float


@dataclass
class Controllers:
    """PD controllers on x and y translation and on rotation, engaging at ``start``."""

    start: float
    kp: float  # N/m
    kd: float  # N s/m
    kp_rot: float  # N m/rad
    kd_rot: float  # N m s/rad


def tributary_areas(points: np.ndarray) -> np.ndarray:
    """Area carried by each node of a structured planar grid (x, y columns): a quarter of each adjacent cell."""

    def widths(values):
        axis = np.unique(values)
        half = np.diff(axis) / 2
        width = np.zeros(len(axis))
        width[:-1] += half
        width[1:] += half
        return width[np.searchsorted(axis, values)]

    return widths(points[:, 0]) * widths(points[:, 1])


#: Each face of a box mesh with the two coordinates that span it.
FACE_PLANES = {"xmin": (1, 2), "xmax": (1, 2), "ymin": (0, 2), "ymax": (0, 2), "zmin": (0, 1), "zmax": (0, 1)}


def boundary_nodes(mesh) -> np.ndarray:
    """Every node on the surface of a box mesh, sorted."""
    return np.unique(np.concatenate([mesh.faces[face] for face in FACE_PLANES]))


def surface_areas(mesh, nodes: np.ndarray) -> np.ndarray:
    """Surface area carried by each of ``nodes`` (boundary nodes of a box mesh), summed over the faces it is on."""
    area = np.zeros(mesh.n_nodes)
    for face, plane in FACE_PLANES.items():
        on = mesh.faces[face]
        area[on] += tributary_areas(mesh.nodes[on][:, list(plane)])
    return area[nodes]


def _check_mirror(divisions, size, start, velocity, marker, push, contact_nodes) -> None:
    """A mirrored scene must be symmetric about y = width / 2, and its half mesh must end on that plane."""
    if divisions[1] % 2:
        raise ModelError(f"mirror: the block's y divisions must be even to end on its middle plane, got "
                         f"{divisions[1]}")
    if not np.isclose(start[1], size[1] / 2) or velocity[1] != 0:
        raise ModelError(f"mirror: the sphere must start on the middle plane y = {size[1] / 2:g} and move in it "
                         f"(start y = {start[1]:g}, velocity y = {velocity[1]:g})")
    if marker[1] != 0:
        raise ModelError("mirror: the marker must lie in the plane of motion (its y component zero)")
    if push is not None and push.force[1] != 0:
        raise ModelError("mirror: the push must lie in the plane of motion (its y component zero)")
    if contact_nodes != "top":
        raise ModelError("mirror: contact lanes on the top face only")


def sphere_on_block(name: str, *, divisions=(35, 4, 3), size=(0.2, 0.04, 0.03), E=1.75971e6, rho=1148.0,
                    nu=0.45, alpha=0.0, beta=0.0, lumped=True, radius=0.02, mass=2.0, start=(0.1, 0.02, 0.08),
                    velocity=(0.0, 0.0, 0.0), g_acc=9.81, k_n=2e4, c_n=5.0, contact_exponent=1.0, k_m=None,
                    tau_m=0.01, mu=None, k_t=None, c_t=0.0, eta=1.0, stick_law="spring",
                    push: Push | None = None,
                    controllers: Controllers | None = None, marker=(1.0, 0.0, 0.0),
                    contact_nodes: str = "top", mirror: bool = False) -> BondGraph:
    """The sphere-on-block graph; every number that a run may change is a run-time parameter of the same name:
    the normal spring k_n g^e (e = ``contact_exponent``) and damper c_n, a Maxwell branch k_m, tau_m (None: none),
    friction mu (None: none) with stick spring k_t, tangential damper c_t and slip viscosity eta, the damper
    beside the spring-slip branch or, with ``stick_law`` "kelvin-voigt", parallel to the spring inside it (the
    laws: :func:`bondgraph.components.add_sphere_contact`).
    ``contact_nodes`` is "top" (the scenes: only the top face can be touched) or "boundary" (every surface node
    a contact candidate, for comparison); ``mirror`` models half of a scene symmetric about y = width / 2."""
    if contact_nodes not in ("top", "boundary"):
        raise ModelError(f"contact_nodes must be 'top' or 'boundary', got {contact_nodes!r}")
    if mirror:
        _check_mirror(divisions, size, start, velocity, marker, push, contact_nodes)
        size, divisions = (size[0], size[1] / 2, size[2]), (divisions[0], divisions[1] // 2, divisions[2])
    g = BondGraph(name)
    params = dict(E=E, rho=rho, alpha=alpha, beta=beta, g_acc=g_acc, radius=radius, mass=mass, k_n=k_n, c_n=c_n)
    if k_m is not None:
        params.update(k_m=k_m, tau_m=tau_m)
    if mu is not None:
        params.update(mu=mu, k_t=k_t, c_t=c_t, eta=eta)
    symbols = dict(zip(params, g.parameters_from(**params)))
    E, rho, alpha, beta, g_acc = (symbols[k] for k in ("E", "rho", "alpha", "beta", "g_acc"))
    R, m = symbols["radius"], symbols["mass"]

    for key in params:
        positive = key not in ("alpha", "beta", "c_n", "c_t", "mu", "g_acc")
        g.require(symbols[key], ">" if positive else ">=",
                  f"parameter '{key}' must be {'positive' if positive else 'non-negative'}")
    mesh = box_mesh(size, divisions)
    block = add_soft_body(g, "block", mesh, E=E, rho=rho, nu=nu, alpha=alpha, beta=beta,
                          gravity=(0, 0, -g_acc), fixed_faces=("zmin", "ymax:y") if mirror else ("zmin",),
                          lumped=lumped)
    top_nodes = mesh.faces["zmax"] if contact_nodes == "top" else boundary_nodes(mesh)
    top = block.attach(g, top_nodes, contact_nodes)
    # the part of the whole scene this graph carries: all of it, or half (mirror), a plane lane half of that
    part = sp.Rational(1, 2) if mirror else sp.Integer(1)
    share = np.where(np.isclose(mesh.nodes[top_nodes, 1], size[1]), 0.5, 1.0) if mirror else None
    m_body = part * m
    sphere = add_rigid_body(g, "ball", m_body, sp.eye(3) * sp.Rational(2, 5) * m_body * R ** 2,
                            gravity=(0, 0, -g_acc), position=start, velocity=velocity,
                            **(dict(translations="xz", rotations="y") if mirror else {}))
    friction_args = {}
    if mu is not None:
        friction_args = dict(friction=symbols["mu"], stick_stiffness=symbols["k_t"],
                             stick_damping=symbols["c_t"], slip_viscosity=symbols["eta"], stick_law=stick_law)
    contact = add_sphere_contact(g, "contact", sphere, R, block, top, stiffness=symbols["k_n"],
                                 damping=symbols["c_n"], exponent=contact_exponent,
                                 relaxation_stiffness=symbols.get("k_m"),
                                 relaxation_time=symbols.get("tau_m", tau_m), share=share,
                                 **friction_args)

    velocity_cm = sphere.momentum() / m_body
    if push is not None:
        if not np.linalg.norm(push.force) > 0:
            raise ModelError(f"push: the force must be a nonzero 3-vector, got {push.force!r} (leave push out)")
        F, t0, T = g.parameters_from(push_force=float(np.linalg.norm(push.force)), push_start=push.start,
                                     push_duration=push.duration)
        for symbol in (F, t0, T):
            g.require(symbol, ">=", f"parameter '{symbol}' must be non-negative")
        direction = np.asarray(push.force, dtype=float) / np.linalg.norm(push.force)
        window = step(t0) - step(t0 + T)
        g.add(Se("push", effort=[part * F * window * float(d) for d in direction]))
        g.connect("push", sphere.velocity_junction)
    if controllers is not None:
        tc, kp, kd, kr, dr = g.parameters_from(pd_start=controllers.start, pd_kp=controllers.kp,
                                               pd_kd=controllers.kd, pd_kp_rot=controllers.kp_rot,
                                               pd_kd_rot=controllers.kd_rot)
        for symbol in (tc, kp, kd, kr, dr):
            g.require(symbol, ">=", f"parameter '{symbol}' must be non-negative")
        on = step(tc)
        g.kinematic_state("pd.translation", (0.0, 0.0), [on * velocity_cm[0], on * velocity_cm[1]])
        e = state("pd.translation", 2)
        g.add(Se("pd.force", effort=[-part * on * (kp * e[0] + kd * velocity_cm[0]),
                                     -part * on * (kp * e[1] + kd * velocity_cm[1]), 0]))
        g.connect("pd.force", sphere.velocity_junction)
        w = sphere.omega_body()
        g.kinematic_state("pd.rotation", (0.0, 0.0, 0.0), [on * w[a] for a in range(3)])
        theta = state("pd.rotation", 3)
        g.add(Se("pd.torque", effort=[-part * on * (kr * theta[a] + dr * w[a]) for a in range(3)]))
        g.connect("pd.torque", sphere.omega_junction)

    # outputs
    centre = sphere.position()
    g.output("cm", list(centre))
    g.output("p", list(sphere.momentum() / part))
    g.output("L", list(sphere.world_angular_momentum() / part))
    g.output("orientation", list(sphere.orientation()))
    g.output("marker", list(centre + sphere.rotation() * sp.Matrix(marker) * R))
    g.output("indentation", size[2] + R - centre[2])
    uz = block.displacement(top)[2]
    g.output("max_deformation", -LaneMin(uz))
    touching = sp.Heaviside(state("contact.gap"), 0)
    weights = (tributary_areas(mesh.nodes[top_nodes][:, :2]) if contact_nodes == "top"
               else surface_areas(mesh, top_nodes))
    forces = effort(f"{contact.name}.point->{top}", 3)
    if mirror:  # the whole scene: a lane off the plane stands for itself and its mirror image
        images = g.parameter("contact_images", 2 * share)
        g.output("contact_count", LaneSum(images * touching))
        weights = 2 * weights
        forces = forces / contact.share
    else:
        g.output("contact_count", LaneSum(touching))
    area = g.parameter("contact_area_weights", weights)
    g.output("contact_area", LaneSum(area * touching))
    g.output("contact_forces", list(forces))
    g.tables["contact_forces.nodes"] = block.node_table(top_nodes)  # the mesh node of each lane
    g.static_output("contact_nodes", {"x": mesh.nodes[top_nodes, 0], "y": mesh.nodes[top_nodes, 1],
                                      "z": mesh.nodes[top_nodes, 2]})
    return g
