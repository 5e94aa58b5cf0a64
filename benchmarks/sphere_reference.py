"""A hand-written numpy rhs of the sphere-on-block scene (no push, no controllers), derived on paper from the
same physics as ``bondgraph.scenes.sphere_on_block``: the independent check of the generated equations and the
baseline that speed comparisons are made against.

Block (lumped mass m, K = E K1, damping alpha M + beta K, gravity loads), sphere (m, J = 2/5 m R^2), and per
top-face node: penetration state g, Maxwell stretch s, stick stretch sigma (3-vector), with

    n = (X + u - c) / |X + u - c|,  v_rel = v_P - v_S,  v_P = v_c + omega_w x (R n),  g' = n . v_rel
    N = k g+^e + H(g) max(c g+^e g', -k g+^e) + H(g) k_m s+          s' = H(g) g' - s / tau
    F = k_t sigma,  F_t = F - (F.n) n,  slip = F_t max(|F_t| - mu N+, 0) / (eta |F_t|) + (F.n) n / eta
    sigma' = H(g) (I - n n^T) v_rel - slip,  force on the node f = N n + H(g) (I - n n^T) F
    sphere: p' = m g_vec - sum f,  h' = R^T sum (R n) x (-f) + h x omega_b,  x' = p / m,
    q' = 1/2 q (x) (0, omega_b) + (1 - |q|^2) q.
"""

from __future__ import annotations

import numpy as np

from bondgraph.fem import box_mesh, constrain, mass, stiffness


class HandWrittenScene:
    """rhs(t, x) of the scene in the state layout ``layout`` of a generated module (its STATE_LAYOUT)."""

    def __init__(self, layout, *, divisions=(35, 4, 3), size=(0.2, 0.04, 0.03), E=1.75971e6, rho=1148.0,
                 nu=0.45, alpha=100.0, beta=1e-4, g_acc=9.81, radius=0.02, mass_ball=2.0, k_n=1.87e5,
                 c_n=2e5, exponent=1.5, k_m=4.8e4, tau_m=1e-3, mu=0.5, k_t=2e4, eta=1.0):
        self.slices = {f"{element}.{letter}": slice(offset, offset + n) for element, letter, offset, n in layout}
        mesh = box_mesh(size, divisions)
        dofmap = constrain(mesh, ("zmin",))
        self.K = (E * dofmap.reduce(stiffness(mesh, 1.0, nu))).tocsr()
        self.m = rho * dofmap.reduce(mass(mesh, 1.0, lumped=True)).diagonal()
        self.C = (alpha * rho * dofmap.reduce(mass(mesh, 1.0, lumped=True)) + beta * self.K).tocsr()
        self.gravity = np.where(dofmap.free % 3 == 2, -g_acc * self.m, 0.0)
        top = mesh.faces["zmax"]
        self.X = mesh.nodes[top]
        index = dofmap.reduced_index()
        self.dofs = index[mesh.dofs_of(top)]  # (n_top, 3), -1 where fixed (none on the top face)
        self.R, self.M, self.J = radius, mass_ball, 0.4 * mass_ball * radius ** 2
        self.g_vec = np.array([0.0, 0.0, -g_acc])
        self.k_n, self.c_n, self.e, self.k_m, self.tau = k_n, c_n, exponent, k_m, tau_m
        self.mu, self.k_t, self.eta = mu, k_t, eta

    def rhs(self, t, x):
        sl = self.slices
        p, q = x[sl["block.inertia.p"]], x[sl["block.stiffness.q"]]
        pb, h = x[sl["ball.linear.p"]], x[sl["ball.angular.p"]]
        g, s = x[sl["contact.gap.q"]], x[sl["contact.relaxation_spring.q"]]
        sigma = x[sl["contact.stick.q"]].reshape(3, -1).T  # component-major in the state vector
        c, quat = x[sl["ball.position.x"]], x[sl["ball.orientation.x"]]
        v = p / self.m
        rot = _rotation(quat)
        v_c, omega_b = pb / self.M, h / self.J
        omega_w = rot @ omega_b
        d = self.X + q[self.dofs] - c
        n = d / np.linalg.norm(d, axis=1)[:, None]
        arm = self.R * n
        v_rel = v_c + np.cross(omega_w, arm) - v[self.dofs]
        g_rate = np.sum(n * v_rel, axis=1)
        touching = (g > 0).astype(float)
        pen = np.maximum(g, 0.0) ** self.e
        spring = self.k_n * pen
        damper = touching * np.maximum(self.c_n * pen * g_rate, -spring)
        maxwell = touching * self.k_m * np.maximum(s, 0.0)
        normal = spring + damper + maxwell
        F = self.k_t * sigma
        along = np.sum(F * n, axis=1)
        F_t = F - along[:, None] * n
        size = np.sqrt(np.sum(F_t ** 2, axis=1) + 1e-30)
        rate = np.maximum(size - self.mu * np.maximum(normal, 0.0), 0.0) / (self.eta * size)
        slip = F_t * rate[:, None] + along[:, None] * n / self.eta
        tangential_v = touching[:, None] * (v_rel - np.sum(v_rel * n, axis=1)[:, None] * n)
        friction = touching[:, None] * (F - np.sum(F * n, axis=1)[:, None] * n)
        f = normal[:, None] * n + friction  # force on each node
        dx = np.empty_like(x)
        node_forces = np.zeros_like(p)
        np.add.at(node_forces, self.dofs.ravel(), f.ravel())
        dx[sl["block.inertia.p"]] = -(self.K @ q) - self.C @ v + self.gravity + node_forces
        dx[sl["block.stiffness.q"]] = v
        dx[sl["ball.linear.p"]] = self.M * self.g_vec - f.sum(axis=0)
        torque_w = np.cross(arm, -f).sum(axis=0)
        dx[sl["ball.angular.p"]] = rot.T @ torque_w + np.cross(h, omega_b)
        dx[sl["contact.gap.q"]] = g_rate
        dx[sl["contact.relaxation_spring.q"]] = touching * g_rate - s / self.tau
        dx[sl["contact.stick.q"]] = (tangential_v - slip).T.ravel()
        dx[sl["ball.position.x"]] = v_c
        w, xq, yq, zq = quat
        ox, oy, oz = omega_b
        dq = 0.5 * np.array([-xq * ox - yq * oy - zq * oz, w * ox + yq * oz - zq * oy,
                             w * oy - xq * oz + zq * ox, w * oz + xq * oy - yq * ox])
        dx[sl["ball.orientation.x"]] = dq + (1.0 - quat @ quat) * quat
        return dx


def _rotation(q) -> np.ndarray:
    """Body-to-world rotation of q = (w, x, y, z), normalised by |q|^2."""
    w, x, y, z = q
    n = w * w + x * x + y * y + z * z
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]]) / n
