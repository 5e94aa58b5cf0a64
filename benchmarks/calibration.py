"""How the sphere scenes' contact parameters were found (writes calibration.md beside the other reports).

1. Quasi-static force against indentation of the sphere pressed into the FEM block (Newton on
   K u = f_contact(u), no dynamics), for node laws k g^e: what rest at 2.42 mm leaves for the first impact.
2. The first impact of Case 1 (0.15 s) against the Maxwell branch's stiffness k_m.
3. The rolled distance of Case 2 at 1.5 s against the push's duration (two 1.5 s runs; --quick skips it).
"""

from __future__ import annotations

import tempfile
import time

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from bondgraph.fem import box_mesh, constrain, stiffness

from .common import ROOT, out_dir, shown, write_atomically

RADIUS, MASS, G = 0.02, 2.0, 9.81
FALL = 0.08 - (0.03 + RADIUS)  # CM drop to touching

# Measured once, when each value was chosen; main() writes them back unchanged.
BY_HAND = [
    "## 4. Other choices, measured by hand when they were made (not rerun by this command)", "",
    "Case 1 unless said otherwise.", "",
    "- Mass matrix: over the first 0.15 s the consistent mass gives the same first impact as the lumped one "
    "(7.706 mm with either) at 4.5x the rhs calls (85 700 against 19 200: its lighter surface nodes make the "
    "ODE stiffer) and 5.6x the wall time; the block's lowest frequency differs by 2.8 % (tests/test_fem.py).",
    "- Why not the paper's linear spring-damper: with the FEM block in series, a law whose rest is at 2.42 mm "
    "stores only about 0.5 J of elastic work at 7.7 mm (table 1) while the fall releases m g (0.03 + 0.0077) "
    "= 0.74 J, and a parallel damper strong enough to dissipate the rest makes the ODE stiff: c = 4e6 reaches "
    "7.8 mm at 60 000 rhs calls per 0.1 s, 3.5x those of the chosen law.",
    "- The Maxwell branch's damper k_m tau_m has a rate bounded by 1 / tau_m, so it cannot make the ODE stiff. "
    "With tau_m = 1 ms a slow roll (each node loaded over about 0.2 s) meets little of it: rolling loses about "
    "0.1 m/s^2, against 0.16 m/s^2 with tau_m = 10 ms.",
    "- k_n = 1.87e5 N/m^1.5 puts the dynamic drop's rest at the paper's 2.42 mm: friction locks a little "
    "tangential stress in, so the quasi-static 2.009e5 lands 0.05 mm short. k_m = 4.8e4 N/m puts the first "
    "impact at the paper's 7.7 mm (table 2); c_n = 2e5 N s/m^2.5. The bounces then decay with a restitution "
    "of about 0.7.",
    "- Material damping alpha M + beta K (the paper's R-field is a constant times the identity): alpha = 100 1/s, "
    "and beta = 1e-4 s is 3 % of critical at 300 Hz; alpha = 3000 1/s or beta = 3e-4 s move the first impact "
    "by less than 0.1 mm.",
    "- Friction acts on each node's whole normal force (spring, damper and Maxwell branch), with a stick spring "
    "k_t = 2e4 N/m per node and a slip viscosity eta = 1 N s/m; no tangential damper (c_t = 0): beside the "
    "stick spring it would act outside the Coulomb limit. Without friction the sphere resting on the "
    "y = 0.02 m row of nodes is a ball on a ridge.",
    "- Case 2: the PD controllers bring the sphere to rest about 0.5-1 s after they engage (the paper: by "
    "about 2.5 s).",
]


def force_indentation(k: float, e: float, depths, E=1.75971e6, nu=0.45, divisions=(35, 4, 3),
                      centre=(0.1, 0.02)) -> list[tuple[float, float, int]]:
    """(depth, total normal force, nodes in contact) with the sphere's CM held ``depth`` below touching."""
    mesh = box_mesh((0.2, 0.04, 0.03), divisions)
    dofmap = constrain(mesh, ("zmin",))
    K = dofmap.reduce(stiffness(mesh, E, nu)).tocsc()
    top = mesh.faces["zmax"]
    dofs = dofmap.reduced_index()[mesh.dofs_of(top)]
    X = mesh.nodes[top]
    u = np.zeros(dofmap.n_free)
    rows, cols = np.repeat(dofs, 3, axis=1).ravel(), np.tile(dofs, 3).ravel()
    out = []
    for depth in depths:
        c = np.array([centre[0], centre[1], 0.03 + RADIUS - depth])
        for _ in range(400):
            s = X + u[dofs] - c
            r = np.linalg.norm(s, axis=1)
            n = s / r[:, None]
            g = np.maximum(RADIUS - r, 0.0)
            fn = k * g ** e
            f = np.zeros(dofmap.n_free)
            np.add.at(f, dofs, fn[:, None] * n)
            w = np.where(g > 0, k * e * g ** (e - 1) if e != 1 else k, 0.0)  # d fn / d g (normal part only)
            tangent = sps.csc_matrix(((w[:, None, None] * n[:, :, None] * n[:, None, :]).ravel(), (rows, cols)),
                                     shape=K.shape)
            du = spla.spsolve((K + tangent).tocsc(), f - K @ u)
            step = min(1.0, 2e-4 / max(np.abs(du).max(), 1e-300))  # at most 0.2 mm a step: no overshoot
            u += step * du
            if np.abs(du).max() < 1e-13:
                break
        else:
            raise RuntimeError(f"quasi-static contact did not converge (k = {k:g}, e = {e:g}, depth = {depth:g})")
        out.append((depth, float(-(fn[:, None] * n).sum(axis=0)[2]), int((g > 0).sum())))
    return out


def fitted_stiffness(e: float, rest=2.42e-3) -> float:
    """k for which the quasi-static rest (total force m g) is at ``rest``: bisection in log k."""
    lo, hi = 1e2, {1.0: 1e7, 1.5: 1e9, 2.0: 1e11}.get(e, 1e15)
    while hi / lo > 1.0005:
        k = np.sqrt(lo * hi)
        lo, hi = (lo, k) if force_indentation(k, e, [rest])[0][1] > MASS * G else (k, hi)
    return float(np.sqrt(lo * hi))


def static_table() -> list[str]:
    depths = np.arange(0.25, 8.01, 0.25) * 1e-3
    lines = ["| node law | k | F at 2.42 mm (N) | elastic work to 7.7 mm (J) | needed (J) |", "|---|---|---|---|---|"]
    needed = MASS * G * (FALL + 7.7e-3)
    for e in (1.0, 1.5, 2.0, 3.0):
        k = fitted_stiffness(e)
        curve = force_indentation(k, e, depths)
        F = np.array([f for _, f, _ in curve])
        work = np.concatenate([[F[0] * depths[0] / 2], F[0] * depths[0] / 2
                               + np.cumsum((F[1:] + F[:-1]) / 2 * np.diff(depths))])
        lines.append(f"| k g^{e:g} | {k:.4g} | {np.interp(2.42e-3, depths, F):.2f} | "
                     f"{np.interp(7.7e-3, depths, work):.3f} | {needed:.3f} |")
        print(lines[-1], flush=True)
    rigid = force_indentation(1e7, 1.0, depths)  # a near-rigid penalty: the block alone
    F = np.array([f for _, f, _ in rigid])
    lines.append(f"| block alone (k = 1e7 N/m, linear) | | {np.interp(2.42e-3, depths, F):.2f} | "
                 f"{np.interp(7.7e-3, depths, np.cumsum(F) * 0.25e-3):.3f} | {needed:.3f} |")
    return lines


def _compile(model: str, **overrides):
    from codegen import compile_file

    return compile_file(ROOT / "models" / f"{model}.py", tempfile.mkdtemp(), overrides)


def impact_table(values=(2e4, 4e4, 4.8e4, 6e4, 1e5)) -> list[str]:
    module = _compile("sphere_drop")
    lines = ["| k_m (N/m) | first impact (mm) | rhs calls | wall (s) |", "|---|---|---|---|"]
    for km in values:
        started = time.perf_counter()
        res = module.Model(k_m=km).simulate(0.15, rtol=1e-5, atol=1e-8, max_step=2e-4,
                                             t_eval=np.linspace(0, 0.15, 1501))
        lines.append(f"| {km:.3g} | {res.outputs['indentation'].max() * 1e3:.3f} | {res.stats['nfev']} | "
                     f"{time.perf_counter() - started:.1f} |")
        print(lines[-1], flush=True)
    return lines


def roll_table(values=(0.107, 0.111, 0.12)) -> list[str]:
    module = _compile("sphere_roll")
    lines = ["| push duration (s) | x(1.5 s) - x(0) (m) |", "|---|---|"]
    for duration in values:
        res = module.Model(push_duration=duration).simulate(1.5, rtol=1e-5, atol=1e-8, max_step=2e-4,
                                                            t_eval=np.linspace(0, 1.5, 151))
        lines.append(f"| {duration:g} | {res.outputs['cm'][0, -1] - res.outputs['cm'][0, 0]:.4f} |")
        print(lines[-1], flush=True)
    return lines


def main(quick: bool = False) -> None:
    text = ["# Calibration of the sphere scenes", "",
            "Regenerate with `./run.sh bench calibration --docs` (`--quick` skips the Case 2 runs).", "",
            "## 1. Quasi-static force against indentation (35 x 4 x 3 block, E = 1.76 MPa, nu = 0.45)", "",
            "k is fitted so that the rest (m g = 19.62 N) is at 2.42 mm; the fall from 0.08 m to 7.7 mm "
            "releases the 'needed' energy. No elastic law reaches it, so the first impact must dissipate.", ""]
    text += static_table()
    text += ["", "## 2. Case 1, first impact against the Maxwell branch's stiffness (tau = 1 ms)", ""]
    text += impact_table((4.8e4,) if quick else (2e4, 4e4, 4.8e4, 6e4, 1e5))
    if not quick:
        text += ["", "## 3. Case 2, rolled distance at 1.5 s against the push's duration (5 N)", ""]
        text += roll_table()
    text += ["", *BY_HAND]
    path = out_dir() / "calibration.md"
    write_atomically(path, "\n".join(text) + "\n")
    print(f"wrote {shown(path)}")
