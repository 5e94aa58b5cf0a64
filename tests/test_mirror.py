"""Half a symmetric scene (``sphere_on_block(mirror=True)``): its states follow the whole scene's on the
coarse block, node by node, through an impact with friction; its outputs are the whole scene's; its power
balances; and what cannot be mirrored is refused with one clear error."""

from __future__ import annotations

import numpy as np
import pytest

from bondgraph.components import add_rigid_body
from bondgraph.language.errors import ModelError
from bondgraph.fem import box_mesh, constrain
from bondgraph.language.graph import BondGraph
from bondgraph.scenes import Push, sphere_on_block

from .conftest import COARSE, compile_graph, power_residual
from .test_scenes import pressed

START = (0.1, 0.02, 0.0505)  # 0.5 mm above the middle top node: the impact starts at about 10 ms
T_END = 0.02


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """(whole, half) coarse scenes and their runs over the first impact, at a tolerance far below the
    differences the test allows."""
    folder = tmp_path_factory.mktemp("mirror")
    whole = compile_graph(sphere_on_block("whole", start=START, **COARSE), folder, exact_jacobian=False)
    half = compile_graph(sphere_on_block("half", start=START, mirror=True, **COARSE), folder, exact_jacobian=False)
    t = np.linspace(0.0, T_END, 41)
    runs = [m.Model().simulate(T_END, method="DOP853", rtol=1e-10, atol=1e-13, max_step=2e-4, t_eval=t)
            for m in (whole, half)]
    return whole.Model(), half.Model(), runs[0], runs[1]


def _field_rows(model, kind):
    """{(x, y, z, direction): state row} of the block's q or p states."""
    dofs = model.table("block.dofs")
    prefix = "block.stiffness.q" if kind == "q" else "block.inertia.p"
    first = model.state_names.index(f"{prefix}[0]")
    return {(round(x, 9), round(y, 9), round(z, 9), int(d)): first + i
            for i, (x, y, z, d) in enumerate(zip(dofs["x"], dofs["y"], dofs["z"], dofs["direction"]))}


def test_half_the_block_follows_the_whole_node_by_node(pair):
    whole, half, full_run, half_run = pair
    assert half.x0.size < 0.6 * whole.x0.size
    assert full_run.outputs["contact_count"].max() >= 1  # the impact happened
    for kind in ("q", "p"):
        rows_whole, rows_half = _field_rows(whole, kind), _field_rows(half, kind)
        assert set(rows_half) <= set(rows_whole)
        # the half's y DOFs on the plane are fixed: the whole's stay zero there by symmetry
        plane = [key for key in rows_whole if key[1] == 0.02 and key[3] == 1]
        assert plane and not set(plane) & set(rows_half)
        assert np.abs(full_run.y[[rows_whole[k] for k in plane]]).max() < 1e-12
        shared = sorted(rows_half)
        a, b = full_run.y[[rows_whole[k] for k in shared]], half_run.y[[rows_half[k] for k in shared]]
        # the half's momenta are those of half-mass plane nodes: compare velocities there
        if kind == "p":
            scale = np.array([0.5 if key[1] == 0.02 else 1.0 for key in shared])[:, None]
            a = a * scale
        assert np.abs(a - b).max() <= 1e-6 * np.abs(a).max()  # two step sequences at rtol 1e-10


def test_the_outputs_are_the_whole_scenes(pair):
    _, _, full_run, half_run = pair
    for name in ("cm", "p", "L", "orientation", "marker", "indentation", "max_deformation"):
        a, b = np.asarray(full_run.outputs[name]), np.asarray(half_run.outputs[name])
        assert np.abs(a - b).max() <= 1e-7 * (np.abs(a).max() + 1e-9), name
    np.testing.assert_array_equal(half_run.outputs["contact_count"], full_run.outputs["contact_count"])
    np.testing.assert_allclose(half_run.outputs["contact_area"], full_run.outputs["contact_area"], rtol=1e-12,
                               atol=1e-15)
    # the force on each of the half's top nodes is the whole scene's force on that node
    nodes_whole = [tuple(np.round(n, 9)) for n in full_run.outputs["contact_nodes"]]
    index = [nodes_whole.index(tuple(np.round(n, 9))) for n in half_run.outputs["contact_nodes"]]
    forces = full_run.outputs["contact_forces"][:, index]
    assert np.abs(half_run.outputs["contact_forces"] - forces).max() <= 1e-6 * np.abs(forces).max()


def test_half_scene_power_balances(pair):
    """At sticking and slipping states. The difference step is 1/100 of the usual: at these states a
    lane's stick force is within the usual step of its Coulomb limit, and differences across that kink
    are off by up to 8e-3 W (measured at one: at 0.3, 0.1, 0.03 and 0.01 of the step the residual falls to 1e-12 W)."""
    _, half, _, _ = pair
    rng = np.random.default_rng(5)
    for depth in (0.0005, 0.002):
        for stretch in (0.0, 1e-6, 1e-4):
            x = pressed(half, depth, rng, stretch=stretch, velocity=1e-3)
            residual, allowed = power_residual(half, x, scale=0.01)
            assert abs(residual) <= allowed
            assert half.power(0.0, x)["dissipated"] >= 0.0


def test_the_held_axes_cost_nothing_in_the_rhs(pair):
    """The held axes' zero flows are folded through the spreads to the lanes: no lane multiplies by them."""
    import inspect

    _, half, _, _ = pair
    source = inspect.getsource(type(half).rhs)
    arm = [line for line in source.splitlines() if "f_contact_arm_contact_point_0 =" in line]
    assert arm and all("spread_w_contact_arm_0" not in line and "spread_w_contact_arm_2" not in line
                       for line in arm), arm


@pytest.mark.parametrize("change, words", [
    (dict(divisions=(8, 3, 2)), "y divisions must be even"),
    (dict(start=(0.1, 0.021, 0.0505)), "must start on the middle plane y = 0.02"),
    (dict(velocity=(0.0, 0.1, 0.0)), "must start on the middle plane"),
    (dict(marker=(0.0, 1.0, 0.0)), "marker must lie in the plane"),
    (dict(push=Push((1.0, 1.0, 0.0), 0.1, 0.1)), "push must lie in the plane"),
    (dict(contact_nodes="boundary"), "top face only"),
])
def test_what_cannot_be_mirrored_is_refused(change, words):
    kwargs = {**COARSE, "start": START, **change}
    with pytest.raises(ModelError, match=words):
        sphere_on_block("bad", mirror=True, **kwargs)


def test_partial_face_constraints_and_held_axes():
    mesh = box_mesh((0.2, 0.02, 0.03), (8, 1, 2))
    plane = constrain(mesh, ("zmin", "ymax:y"))
    assert plane.n_free == constrain(mesh, ("zmin",)).n_free - 9 * 2  # the y DOFs of the plane's free nodes
    for bad in ("ymax:q", "ymax:yy", "top"):
        with pytest.raises(ModelError, match="unknown face|distinct letters"):
            constrain(mesh, (bad,))
    g = BondGraph("held")
    with pytest.raises(ModelError, match="rotations may be all three axes or one"):
        add_rigid_body(g, "body", 1.0, np.eye(3), rotations="xy")
    with pytest.raises(ModelError, match="distinct axes among 'xyz' in order"):
        add_rigid_body(BondGraph("held2"), "body", 1.0, np.eye(3), translations="zx")
    with pytest.raises(ModelError, match="initial velocity must be zero along the held axes"):
        add_rigid_body(BondGraph("held3"), "body", 1.0, np.eye(3), translations="xz", velocity=(0, 1, 0))
