"""Hard cases for the integrators and the contact law (issue 5, item 4), on the coarse 8 x 2 x 2 scene.

Each case either meets an accuracy criterion or ends with a diagnostic the user sees; none may return a
silent NaN or run without bound (every run here has an rhs-call budget, see ``budget``):

1. nu = 0.49: hex8 bricks lock (measured), ``add_soft_body`` warns; the scene still integrates accurately.
2. contact stiffness x10 and x100: RosenbrockW against a tight DOP853 reference through the impact.
3. no damping anywhere: 50 bounces, ``power`` says nothing is dissipated, energy drift per method.
4. resting with friction for 10 s: no lateral creep, no chatter, a bounded number of steps.
5. a grazing contact: finite, small forces, finite Jacobians at the exact tangency.
6. (the zero-slip tangent: rhs, jac and outputs in ``test_scenes.py``; the integration through stick and
   slip is the settling in case 4.)
7. a chain with a stiffness ratio of 1e6: implicit methods against the exact solution (matrix exponential).

Measured numbers (rhs calls, drift, wall) are printed as tables; run with ``-s`` to see them.
"""

from __future__ import annotations

import contextlib
import time
import warnings
from typing import Iterator

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse.linalg

from bondgraph.fem import LockingWarning, add_soft_body, box_mesh, constrain, mass, stiffness
from bondgraph.language.graph import BondGraph
from bondgraph.scenes import sphere_on_block

from .conftest import COARSE, MODELS, compile_graph, compile_to

RADIUS, MASS, G = 0.02, 2.0, 9.81
TOP = 0.03  # height of the block's top face
MIDDLE = (0.1, 0.02)  # a top-face node at the middle of the coarse block


class BudgetExceeded(RuntimeError):
    """A run needed more rhs calls than its test allows (the test's guard against a hang)."""


@contextlib.contextmanager
def budget(model, calls: int) -> Iterator[list[int]]:
    """Count the model's rhs calls (integrator and Jacobian differences alike) and stop the run with
    BudgetExceeded after ``calls`` of them; yields a one-element list with the count."""
    count = [0]
    rhs = model.rhs

    def counted(t, x, *terms):  # terms: the list the structured Jacobian collects lane terms in
        count[0] += 1
        if count[0] > calls:
            raise BudgetExceeded(f"more than {calls} rhs calls by t = {t:.6g}")
        return rhs(t, x, *terms)

    model.rhs = counted
    try:
        yield count
    finally:
        del model.rhs


def run(model, t_end: float, method: str, calls: int, **options):
    """(result or None if over budget, rhs calls, wall seconds) of one simulate() under a budget."""
    started = time.perf_counter()
    with budget(model, calls) as count:
        try:
            result = model.simulate(t_end, method=method, **options)
        except BudgetExceeded:
            result = None
    return result, count[0], time.perf_counter() - started


def place(model, centre, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    """model.x0 with the sphere's centre and velocity replaced, every gap state set to its node's geometric
    gap (the block undeformed), so that the contact starts consistent."""
    names = model.state_names
    x = model.x0
    for a in range(3):
        x[names.index(f"ball.position.x[{a}]")] = centre[a]
        x[names.index(f"ball.linear.p[{a}]")] = model.parameters["mass"] * velocity[a]
    nodes = model.table("contact_nodes")
    d = np.column_stack([nodes["x"], nodes["y"], nodes["z"]]) - np.asarray(centre)
    x[[i for i, n in enumerate(names) if n.startswith("contact.gap")]] = RADIUS - np.linalg.norm(d, axis=1)
    return x


def gravity_potential(model, x: np.ndarray) -> float:
    """Potential of the gravity sources (block and sphere): the scene's H(x) holds only stored energy and
    gravity enters as source power, so H + V is what a conservative run keeps."""
    p = model.parameters
    q = x[[i for i, n in enumerate(model.state_names) if n.startswith("block.stiffness.q")]]
    z = x[model.state_names.index("ball.position.x[2]")]
    return p["g_acc"] * (p["rho"] * (p["block_load_z"] @ q) + p["mass"] * z)


def table(title: str, header: list[str], rows: list[list]) -> None:
    print(f"\n{title}")
    print(" | ".join(header))
    for row in rows:
        print(" | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in row))


# -- 1. nu = 0.49 -------------------------------------------------------------------------------------------

def block_sag(divisions: tuple[int, int, int], nu: float) -> float:
    """Mean downward top-face displacement of the paper's block (bottom fixed) under its own weight."""
    mesh = box_mesh((0.2, 0.04, 0.03), divisions)
    dofs = constrain(mesh, ("zmin",))
    K = dofs.reduce(stiffness(mesh, 1.75971e6, nu))
    weight = np.zeros(mesh.n_dofs)
    weight[2::3] = -G
    f = mass(mesh, 1148.0, lumped=True) @ weight
    u = dofs.expand(scipy.sparse.linalg.spsolve(K.tocsc(), f[dofs.free]))
    return -u[3 * mesh.faces["zmax"] + 2].mean()


def test_hex8_locks_at_nu_049_and_the_soft_body_says_so():
    """Volumetric locking, measured: the coarse block's sag under its weight against a 4x finer mesh is 61 %
    at nu = 0.49 (90 % at 0.45, 99 % at 0.3), so a coarse nu = 0.49 answer is too stiff by far, and
    add_soft_body warns from nu = 0.48 on (not at the paper's 0.45)."""
    ratios = {}
    for nu in (0.3, 0.45, 0.49):
        sags = [block_sag((8 * k, 2 * k, 2 * k), nu) for k in (1, 2, 4)]
        assert sags[0] < sags[1] < sags[2]  # refining softens: converging from the stiff side
        ratios[nu] = sags[0] / sags[2]
    table("coarse / 4x finer sag", ["nu", "ratio"], [[nu, r] for nu, r in ratios.items()])
    assert ratios[0.3] > 0.98 and ratios[0.45] > 0.85
    assert ratios[0.49] < 0.7  # locked: more than 30 % too stiff

    mesh = box_mesh((0.2, 0.04, 0.03), (2, 1, 1))
    with pytest.warns(LockingWarning, match="soft body 'block': nu = 0.49"):
        add_soft_body(BondGraph("locking"), "block", mesh, E=1e6, rho=1e3, nu=0.49)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LockingWarning)
        add_soft_body(BondGraph("paper"), "block", mesh, E=1e6, rho=1e3, nu=0.45)


@pytest.mark.slow
def test_nu_049_scene_integrates_accurately(tmp_path):
    """The coarse drop at nu = 0.49 compiles (with the locking warning) and RosenbrockW at rtol 1e-5 follows
    DOP853 at 1e-10 through the first impact within 1 um; the stiffer volumetric modes make RK45 pay
    (measured: RK45 2798 rhs calls, RosenbrockW 1457 with its Jacobian differences, DOP853 reference
    7487; at nu = 0.45, RK45 1106)."""
    with pytest.warns(LockingWarning):
        graph = sphere_on_block("nu49", start=(0.1, 0.02, 0.0505), **dict(COARSE, nu=0.49))
    model = compile_graph(graph, tmp_path).Model()
    z = model.state_names.index("ball.position.x[2]")
    t = np.linspace(0.0, 0.025, 51)
    reference, ref_calls, ref_wall = run(model, 0.025, "DOP853", 30000, rtol=1e-10, atol=1e-13, t_eval=t)
    rows = [["DOP853 1e-10", ref_calls, ref_wall, 0.0]]
    for method, calls in (("RosenbrockW", 20000), ("RK45", 20000)):
        # atol on the states as they are, as the budgets were measured (mass-scaled, RosenbrockW needs 10x more)
        result, n, wall = run(model, 0.025, method, calls, rtol=1e-5, atol=1e-8, t_eval=t, scale_atol=False)
        assert result is not None, f"{method}: over its budget"
        error = np.abs(result.y[z] - reference.y[z]).max()
        rows.append([f"{method} 1e-5", n, wall, error])
        if method == "RosenbrockW":
            assert error < 1e-6
    table("nu = 0.49, 25 ms drop", ["method", "rhs calls", "wall s", "max |z - z_ref| m"], rows)
    assert reference.outputs["indentation"].max() > 0.001  # it did hit and press in


# -- 2. contact stiffness x10 and x100 -----------------------------------------------------------------------

def stiff_contact_table(coarse, factor: int, methods) -> list[list]:
    """Each method on the coarse drop with k_n scaled by ``factor`` over the first impact (25 ms), against
    DOP853 at 1e-10; rows of (method, rhs calls, wall, error of the CM height or 'over budget')."""
    model = coarse.Model(k_n=COARSE["k_n"] * factor)
    z = model.state_names.index("ball.position.x[2]")
    t = np.linspace(0.0, 0.025, 51)
    reference, ref_calls, ref_wall = run(model, 0.025, "DOP853", 30000, rtol=1e-10, atol=1e-13, t_eval=t)
    assert reference is not None and reference.outputs["contact_count"].max() >= 1
    rows = [["DOP853 1e-10", ref_calls, ref_wall, 0.0]]
    for method, calls in methods:
        # atol on the states as they are, as the budgets were measured (mass-scaled, RosenbrockW needs 10x more)
        result, n, wall = run(model, 0.025, method, calls, rtol=1e-5, atol=1e-8, t_eval=t, scale_atol=False)
        error = "over budget" if result is None else float(np.abs(result.y[z] - reference.y[z]).max())
        rows.append([f"{method} 1e-5", n, wall, error])
    table(f"contact stiffness x{factor}, 25 ms drop", ["method", "rhs calls", "wall s", "max |z - z_ref| m"],
          rows)
    return rows


def test_contact_stiffness_x10_rosenbrock_agrees_with_reference(coarse):
    """k_n x10 (2e6 N/m^1.5): RosenbrockW at rtol 1e-5 within 1 um of DOP853 at 1e-10 through the impact,
    within a budget (measured: 1288 rhs calls with its Jacobian differences; RK45 1058; reference 4283)."""
    rows = stiff_contact_table(coarse, 10, [("RosenbrockW", 10000), ("RK45", 10000)])
    for method, _, _, error in rows[1:]:
        assert error != "over budget", method
        assert error < 1e-6, method


@pytest.mark.slow
def test_contact_stiffness_x100_every_method_is_bounded(coarse):
    """k_n x100 (2e7 N/m^1.5): RosenbrockW within 1 um of the reference; every other method either agrees
    within 10 um or is reported over its budget (none hangs). On this coarse drop the contact is not the
    stiffest part (the block is), so RK45 is not hopeless: measured RK45 1214 rhs calls, RosenbrockW 1995,
    Radau 1719, BDF 1142, DOP853 reference 5207."""
    rows = stiff_contact_table(coarse, 100, [("RosenbrockW", 10000), ("RK45", 10000), ("Radau", 5000),
                                             ("BDF", 5000)])
    errors = {row[0].split()[0]: row[3] for row in rows[1:]}
    assert errors["RosenbrockW"] != "over budget" and errors["RosenbrockW"] < 1e-6
    for method, error in errors.items():
        assert error == "over budget" or error < 1e-5, method


# -- 3. no damping anywhere: 50 bounces ----------------------------------------------------------------------

FREE = dict(COARSE, alpha=0.0, beta=0.0, c_n=0.0, k_m=None, mu=None, k_t=None)
LIGHT, DROP = 0.005, 1e-5  # a 5 g sphere dropped 10 um: about 11.5 ms a bounce (contact about 8.6 ms)
BOUNCE_TIME = 0.57  # the 50th contact begins at 0.5673 s


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    graph = sphere_on_block("free_bounce", start=(0.1, 0.02, 0.0505), **FREE)
    return compile_graph(graph, tmp_path_factory.mktemp("free"))


@pytest.mark.slow
@pytest.mark.parametrize("method, rtol, drift_bound", [
    ("RK45", 1e-6, 0.05), ("DOP853", 1e-6, None), ("RosenbrockW", 1e-5, None), ("RosenbrockW", 1e-6, None)])
def test_undamped_bounces_conserve_energy(free, method, rtol, drift_bound):
    """A 5 g sphere bouncing 50 times on the undamped, frictionless coarse block: power() says nothing is
    dissipated and H + V is conserved by the model, so the drift of H + V is the integrator's. Measured
    (0.57 s; drift against the bounce energy m g h = 4.9e-7 J): RK45 1e-6: 38966 rhs calls, 0.8 %; DOP853
    1e-6: 26126, 4.3 %; RosenbrockW 1e-5: 31618, 198 %; RosenbrockW 1e-6: over its 60000-call budget (its
    L-stable damping of the undamped block's fast modes drains the bounce; with the RMS error norm it first
    had, 1e-5 took 7450 calls for 263 %, 1e-6 31667 for 166 %, and 1e-7 123622 for 4.6 %; the max norm holds
    every node to its tolerance). Recommended for an undamped scene: RK45 at 1e-6, bounded by 5 % of m g h
    (the apex then stays within 5 % of the drop height after 50 bounces); the others are measured, not
    bounded."""
    model = free.Model(mass=LIGHT)
    x0 = place(model, (*MIDDLE, TOP + RADIUS + DROP))
    rng = np.random.default_rng(2)
    x = x0 + rng.normal(size=x0.size) * 1e-6
    dx, h = model.rhs(0.0, x), 1e-6
    dV = (gravity_potential(model, x + h * dx) - gravity_potential(model, x - h * dx)) / (2 * h)
    assert dV == pytest.approx(-model.power(0.0, x)["in"], rel=1e-6)  # V is the sources' potential

    t = np.linspace(0.0, BOUNCE_TIME, 5701)
    result, calls, wall = run(model, BOUNCE_TIME, method, 60000, rtol=rtol, atol=rtol * 1e-3, t_eval=t,
                              x0=x0)
    if result is None:  # measured as too costly for a test, which is itself the finding
        assert drift_bound is None, f"{method}: over its budget"
        table("undamped, 50 bounces", ["method", "rtol", "rhs calls", "wall s"], [[method, rtol, f">{calls}", wall]])
        return
    count = result.outputs["contact_count"]
    assert np.count_nonzero((count[1:] > 0) & (count[:-1] == 0)) >= 50
    assert all(model.power(tk, result.y[:, k])["dissipated"] == 0.0 for k, tk in enumerate(t[::50]))
    energy = np.array([model.energy(y) + gravity_potential(model, y) for y in result.y.T])
    drift = np.abs(energy - energy[0]).max()
    bounce = LIGHT * G * DROP
    table("undamped, 50 bounces", ["method", "rtol", "rhs calls", "wall s", "max |drift| J", "drift / m g h"],
          [[method, rtol, calls, wall, drift, drift / bounce]])
    assert np.isfinite(drift)
    if drift_bound is not None:
        assert drift < drift_bound * bounce


# -- 4. resting with friction for 10 s -----------------------------------------------------------------------

CELL = (0.1125, 0.03)  # the middle of a top-face cell: the sphere rests on its four corner nodes


def slip_rate(model, t: float, x: np.ndarray) -> float:
    """Largest slip-element flow over the contact nodes: zero while every node sticks."""
    signals = model.signals(t, x)
    return float(np.abs([signals[f"f_contact_slip_{a}"] for a in range(3)]).max())


@pytest.mark.slow
def test_resting_with_friction_for_10_s_neither_creeps_nor_chatters(coarse):
    """The sphere settles (2 s, contact damping raised to 2e6) in the middle of a top-face cell, on four
    nodes; the block is not symmetric about that spot, so the stick springs carry a lateral load. Then 10 s
    more from there, both with RosenbrockW at rtol 3e-5 (its max error norm holds every state to its
    tolerance, where the RMS norm this test first ran with let the coarse scene's 200 states share it: at
    rtol 1e-6 the max norm took 21321 steps and 126617 rhs calls). Criteria: the contact count stays 4, the
    steps do not collapse (none below 10 us, fewer than 20000), the weight is carried (sum of normal forces =
    m g within 1 %), the CM moves by less than 1e-5 m over the 10 s and by less than 1e-7 m over the last 5 s,
    and slip flows stay below 1e-5 m/s. Measured: 7349 steps (from 0.39 ms), 52204 rhs calls, CM drift
    9.7e-7 m over 0-5 s and 1.2e-8 m over 5-10 s (a decaying tail of the settling towards the nearer long
    edge, where the nodes are softer; not a steady creep), slip flows up to 4.5e-7 m/s. The settling itself
    passes through slip (9.8e-3 m/s) and back to stick."""
    model = coarse.Model(c_n=2e6)
    x0 = place(model, (*CELL, 0.0400))  # 2 mm into the undeformed block: near its rest, at rest
    # atol on the states as they are, as the budgets were measured
    settle, settle_calls, settle_wall = run(model, 2.0, "RosenbrockW", 40000, rtol=3e-5, atol=3e-8, x0=x0,
                                          scale_atol=False)
    assert settle is not None, "settling: over its budget"
    slipped = max(slip_rate(model, tk, settle.y[:, k]) for k, tk in enumerate(settle.t))
    rest, calls, wall = run(model, 10.0, "RosenbrockW", 70000, rtol=3e-5, atol=3e-8, x0=settle.y[:, -1],
                            scale_atol=False)
    assert rest is not None, "rest: over its budget"
    o = rest.outputs
    steps = np.diff(rest.t)
    drift = np.abs(o["cm"] - o["cm"][:, :1]).max()
    half = np.searchsorted(rest.t, 5.0)
    halves = [np.abs(o["cm"][:, half] - o["cm"][:, 0]).max(), np.abs(o["cm"][:, -1] - o["cm"][:, half]).max()]
    slips = max(slip_rate(model, tk, rest.y[:, k]) for k, tk in enumerate(rest.t))
    table("resting with friction", ["phase", "rhs calls", "wall s", "steps", "min step s", "max step s",
                                    "max slip m/s", "CM drift m"],
          [["settle 2 s", settle_calls, settle_wall, len(settle.t) - 1, "", "", slipped, ""],
           ["rest 10 s", calls, wall, len(rest.t) - 1, steps.min(), steps.max(), slips, drift]])
    print(f"CM drift over 0-5 s: {halves[0]:.3g} m, over 5-10 s: {halves[1]:.3g} m")
    assert slipped > 1e-6  # settling passes through slip and back to stick (the zero-slip tangent, integrated)
    assert drift < 1e-5 and halves[1] < 1e-7
    assert np.all(o["contact_count"] == 4)
    assert slips < 1e-5
    lateral = np.abs(o["contact_forces"][-1, :, :2].sum(axis=0)).max()
    assert -o["contact_forces"][-1, :, 2].sum() == pytest.approx(MASS * G, rel=1e-2)
    assert lateral > 0  # friction does carry something (the spot is not a symmetry point of the block)
    assert steps.min() > 1e-5 and len(steps) < 20000  # no collapse


# -- 5. a grazing contact ------------------------------------------------------------------------------------

@pytest.mark.parametrize("offset", [0.0, -1e-6])  # exactly tangent, and 1 um deep at the node
def test_grazing_contact_is_finite_and_small(coarse, offset):
    """No gravity, the sphere sliding along x at 1 m/s with its lowest point at the top face (or 1 um below)
    past the middle node: the gap crosses zero tangentially. Every state stays finite, the normal forces
    stay at the scale of the penetration (k g^1.5 + k_m g < 0.03 N at 1 um), and the sphere's momentum
    changes by less than 1e-3 of itself. RK45 runs with the scenes' max_step (0.2 ms): without it, it
    steps over the 0.4 ms touch and never sees it. The tangential force is bounded by mu N + eta |v| (the slip
    element's viscous regularisation, 1 N at 1 m/s, not Coulomb's mu N: at a grazing slide it dominates)."""
    model = coarse.Model(g_acc=0.0)
    speed = 1.0
    x0 = place(model, (MIDDLE[0] - 0.0125, MIDDLE[1], TOP + RADIUS + offset), velocity=(speed, 0.0, 0.0))
    t = np.linspace(0.0, 0.025, 101)
    rows = []
    for method, calls, max_step in (("RK45", 5000, 2e-4), ("RosenbrockW", 10000, np.inf)):
        result, n, wall = run(model, 0.025, method, calls, rtol=1e-6, atol=1e-9, t_eval=t, x0=x0,
                              max_step=max_step, scale_atol=False)  # atol as the budgets were measured
        assert result is not None, f"{method}: over its budget"
        assert np.all(np.isfinite(result.y))
        forces = result.outputs["contact_forces"]
        assert np.all(np.isfinite(forces))
        normal = np.abs(forces[..., 2]).max()
        tangential = np.linalg.norm(forces[..., :2], axis=-1).max()
        p = result.outputs["p"]
        change = np.abs(p - p[:, :1]).max() / (MASS * speed)
        rows.append([method, n, wall, normal, tangential, change])
        assert normal < 0.03
        assert tangential <= COARSE["mu"] * normal + COARSE["eta"] * speed * 1.01
        assert change < 1e-3
        if offset < 0:
            assert normal > 0  # the 1 um touch is seen (RK45 without the scenes' max_step steps over it)
    table(f"grazing, offset {offset} m", ["method", "rhs calls", "wall s", "max |F_n| N", "max |F_t| N",
                                          "|dp| / p"], rows)


def test_jacobians_are_finite_at_the_exact_tangency(coarse):
    """The sphere's lowest point exactly on the middle node (gap 0 to round-off), moving: rhs, the exact
    Jacobian and RosenbrockW's coloured-difference one are finite there and just either side of it."""
    model = coarse.Model(g_acc=0.0)
    gaps = [i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]
    coloured = model.jacobian_approximation()
    for offset in (0.0, -1e-12, 1e-12):
        x = place(model, (*MIDDLE, TOP + RADIUS + offset), velocity=(1.0, 0.0, 0.0))
        assert abs(x[gaps].max() + offset) < 1e-15
        assert np.all(np.isfinite(model.rhs(0.0, x)))
        assert np.all(np.isfinite(model.jac(0.0, x).data))
        assert np.all(np.isfinite(coloured(0.0, x).data))
        assert np.all(np.isfinite(model.outputs(0.0, x)["contact_forces"]))


# -- 7. a stiff chain ----------------------------------------------------------------------------------------

def test_stiff_chain_implicit_methods_match_the_exact_solution(tmp_path):
    """models/chain.py with k = 1, c = 506, m = 1 (10 cells): the Jacobian's eigenvalues span a ratio of
    1e6 (-2e-3 to -2e3 1/s). Over 10 s, Radau, BDF and RosenbrockW at rtol 1e-8 match the matrix-exponential
    solution to 1e-7 of its size with at most a fifth of RK45's rhs calls, and RK45 pays for stability, not
    accuracy: at least T |lambda_max| calls whatever its tolerance."""
    model = compile_to(MODELS / "chain.py", tmp_path).Model(k=1.0, c=506.0)
    x0 = model.x0
    J = model.jac(0.0, x0)
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J)
    rates = np.abs(np.linalg.eigvals(J).real)
    assert rates.max() / rates.min() >= 1e6
    forcing = model.rhs(0.5, np.zeros_like(x0))  # the step load is on from t = 0
    rest = np.linalg.solve(J, -forcing)
    t_end = 10.0
    t = np.linspace(0.0, t_end, 11)
    exact = np.column_stack([rest + scipy.linalg.expm(J * tk) @ (x0 - rest) for tk in t])
    size = np.abs(exact).max()
    rows, calls = [], {}
    for method, rtol, limit in (("RK45", 1e-8, 100000), ("Radau", 1e-8, 20000), ("BDF", 1e-8, 20000),
                                ("RosenbrockW", 1e-8, 20000), ("RosenbrockW", 1e-6, 20000)):
        result, n, wall = run(model, t_end, method, limit, rtol=rtol, atol=rtol * 1e-2, t_eval=t)
        assert result is not None, f"{method}: over its budget"
        error = np.abs(result.y - exact).max() / size
        rows.append([method, rtol, n, wall, error])
        calls[method, rtol] = n
        if rtol == 1e-8:
            assert error < 1e-7, method
    table("stiff chain, 10 s", ["method", "rtol", "rhs calls", "wall s", "max error / max |x|"], rows)
    assert calls["RK45", 1e-8] >= t_end * rates.max()
    for method in ("Radau", "BDF", "RosenbrockW"):
        assert 5 * calls[method, 1e-8] <= calls["RK45", 1e-8], method
