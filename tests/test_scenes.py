"""The paper's sphere-on-block scene on a coarse block: outputs, power balance while sticking and slipping,
the zero-slip tangent, a symmetric drop, and the static force balance. The full-size cases are the slow
tests at the end."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

from bondgraph.passes import derive
from bondgraph.scenes import Controllers, Push, sphere_on_block, tributary_areas
from bondgraph.language.symbols import effort

from .conftest import COARSE, compile_graph, power_residual

MASS, RADIUS, G = 2.0, 0.02, 9.81


def pressed(model, depth, rng=None, stretch=0.0, velocity=1e-7):
    """A state with the sphere ``depth`` below touching (the block undeformed, every gap state equal to its
    node's geometric gap), random small velocities and a random stick-spring stretch of size ``stretch``."""
    names = model.state_names
    rng = rng or np.random.default_rng(0)
    x = model.x0.copy()
    x[names.index("ball.position.x[2]")] -= depth + 0.0005
    gaps = [i for i, n in enumerate(names) if n.startswith("contact.gap")]
    nodes = model.table("contact_nodes")
    centre = x[[names.index(f"ball.position.x[{a}]") for a in range(3)]]
    d = np.column_stack([nodes["x"], nodes["y"], nodes["z"]]) - centre
    x[gaps] = RADIUS - np.linalg.norm(d, axis=1)
    moving = [i for i, n in enumerate(names) if ".p[" in n]
    x[moving] += rng.normal(size=len(moving)) * velocity
    stick = [i for i, n in enumerate(names) if n.startswith("contact.stick")]
    normal = d / np.linalg.norm(d, axis=1)[:, None]
    s = rng.normal(size=(len(normal), 3)) * stretch
    s -= np.sum(s * normal, axis=1)[:, None] * normal  # a stretch in each node's tangent plane
    x[stick] = s.T.ravel()  # component-major: all x, then all y, then all z
    relaxing = [i for i, n in enumerate(names) if n.startswith("contact.relaxation_spring")]
    x[relaxing] = rng.normal(size=len(relaxing)) * 1e-4  # loaded and slack Maxwell springs
    return x


def test_outputs_have_the_documented_shapes(coarse):
    model = coarse.Model()
    res = model.simulate(0.004, max_step=2e-4, t_eval=np.linspace(0, 0.004, 5))
    o = res.outputs
    n_top = 9 * 3
    for name, shape in [("cm", (3, 5)), ("p", (3, 5)), ("L", (3, 5)), ("orientation", (4, 5)),
                        ("marker", (3, 5)), ("max_deformation", (5,)), ("contact_count", (5,)),
                        ("contact_area", (5,)), ("contact_forces", (5, n_top, 3)), ("contact_nodes", (n_top, 3)),
                        ("indentation", (5,))]:
        assert np.shape(o[name]) == shape, name
    assert np.allclose(o["contact_nodes"][:, 2], 0.03)
    assert o["cm"][2, 0] == pytest.approx(0.0505)
    assert o["marker"][:, 0] == pytest.approx([0.1 + RADIUS, 0.02, 0.0505])
    assert o["orientation"][:, 0] == pytest.approx([1, 0, 0, 0])


def test_tributary_areas_cover_the_face():
    xs, ys = np.meshgrid(np.linspace(0, 0.2, 36), np.linspace(0, 0.04, 5))
    areas = tributary_areas(np.column_stack([xs.ravel(), ys.ravel()]))
    assert areas.sum() == pytest.approx(0.2 * 0.04, rel=1e-12)
    assert areas.max() == pytest.approx(0.2 / 35 * 0.01)


@pytest.mark.parametrize("stretch", [1e-7, 1e-3])  # within the Coulomb limit (stick), far beyond it (slip)
def test_power_balance_in_contact_sticking_and_slipping(coarse, stretch):
    model = coarse.Model()
    rng = np.random.default_rng(3)
    for depth in (0.0005, 0.002):
        x = pressed(model, depth, rng, stretch=stretch, velocity=1e-3)
        residual, allowed = power_residual(model, x)
        assert abs(residual) <= allowed
        assert model.power(0.0, x)["dissipated"] >= 0.0
        signals = model.signals(0.0, x)
        touching = x[[i for i, n in enumerate(model.state_names) if n.startswith("contact.gap")]] > 0
        assert touching.sum() >= 1
        slip = np.array([signals[f"f_contact_slip_{a}"] for a in range(3)])[:, touching]
        if stretch > 1e-5:
            assert np.abs(slip).max(axis=0).min() > 0  # beyond the limit every touching node slips
        else:
            assert np.abs(slip).max() < 1e-12  # within it, it holds (up to the normal part's round-off)


def test_zero_sliding_velocity_is_well_defined(coarse):
    """At rest in contact the relative velocity is exactly zero: no division by zero, no NaN (eq. 7)."""
    model = coarse.Model()
    x = pressed(model, 0.001, velocity=0.0)
    dx = model.rhs(0.0, x)
    assert np.all(np.isfinite(dx))
    jac = model.jac(0.0, x)
    assert np.all(np.isfinite(jac.data))
    assert np.all(np.isfinite(model.outputs(0.0, x)["contact_forces"]))


def test_symmetric_drop_stays_symmetric_and_settles_with_force_balance(coarse):
    model = coarse.Model(c_n=2e6)  # more contact damping than Case 1, to settle within 0.35 s
    res = model.simulate(0.35, method="RK45", rtol=1e-6, atol=1e-10, max_step=2e-4,
                         t_eval=np.linspace(0, 0.35, 351))
    o = res.outputs
    assert np.abs(o["cm"][:2] - o["cm"][:2, :1]).max() < 1e-9  # no lateral drift
    assert np.abs(o["L"]).max() < 1e-12  # no spin
    assert o["indentation"].max() > 0.0005  # it did press in
    assert np.abs(o["p"][:, -10:]).max() / MASS < 1e-4  # at rest (below 0.1 mm/s)
    total = -o["contact_forces"][-1, :, 2].sum()
    assert total == pytest.approx(MASS * G, rel=1e-3)  # contact forces carry the weight
    assert np.abs(o["contact_forces"][-1, :, :2].sum(axis=0)).max() < 1e-6 * MASS * G


def test_case_2_elements_are_only_in_case_2(tmp_path):
    """Model only what a scene needs: Case 1 has no push and no controllers."""
    drop = sphere_on_block("drop_only", **COARSE)
    roll = sphere_on_block("roll", push=Push((5.0, 0, 0), 0.0, 0.05),
                           controllers=Controllers(1.5, 200, 40, 0.128, 0.0128), **COARSE)
    names = {el.name for el in drop.elements}
    assert not names & {"push", "pd.force", "pd.torque"}
    assert {"push", "pd.force", "pd.torque"} <= {el.name for el in roll.elements}
    assert "push_force" in roll.parameters and "push_force" not in drop.parameters


def test_push_and_controllers(tmp_path):
    """The push gives the impulse F T along x; once the PD controllers engage they bring the sphere back to
    where it was at engagement and stop its spin (in the air here, without contact, to isolate them)."""
    graph = sphere_on_block("pd", start=(0.1, 0.02, 0.5), g_acc=0.0, push=Push((5.0, 0, 0), 0.0, 0.04),
                            controllers=Controllers(0.1, 200, 40, 0.128, 0.0128), velocity=(0, 0.01, 0),
                            **COARSE)
    model = compile_graph(graph, tmp_path).Model()
    x0 = model.x0
    x0[model.state_names.index("ball.angular.p[1]")] = 0.4 * MASS * RADIUS ** 2 * 3.0  # spinning at 3 rad/s
    res = model.simulate(2.0, x0=x0, rtol=1e-9, atol=1e-12, max_step=1e-3, t_eval=np.linspace(0, 2.0, 2001))
    p, L, cm = res.outputs["p"], res.outputs["L"], res.outputs["cm"]
    assert p[0, 60] == pytest.approx(5.0 * 0.04, rel=1e-4)  # the impulse (the window's edges cost ~1e-5)
    assert np.abs(p[:, -1]).max() < 1e-6 and np.abs(L[:, -1]).max() < 1e-9
    # the P term pulls the sphere back to where it engaged (a D term alone would leave it 5 mm beyond)
    assert np.abs(cm[:2, -1] - cm[:2, 100]).max() < 1e-5
    angle = np.arctan2(res.outputs["marker"][2] - cm[2], res.outputs["marker"][0] - cm[0])
    assert abs(angle[-1] - angle[100]) < 1e-4  # and turns it back to its orientation at engagement


def test_exact_jacobian_in_contact_matches_finite_differences(coarse):
    """Power-law normal, Maxwell branch and slip: the forward-mode program with its CSE against central
    differences, at a pressed state while sticking and while slipping."""
    from .conftest import fd_jacobian

    model = coarse.Model()
    for stretch in (1e-7, 1e-3):
        x = pressed(model, 0.0015, np.random.default_rng(5), stretch=stretch, velocity=1e-3)
        exact = model.jac(0.0, x).toarray()
        approx = fd_jacobian(model, x, h=1e-9)
        scale = np.abs(exact).max()
        assert np.abs(exact - approx).max() <= 1e-5 * scale


def test_scene_input_errors_name_the_culprit():
    from bondgraph.language.errors import ModelError

    with pytest.raises(ModelError, match="exponent"):
        sphere_on_block("bad", **{**COARSE, "contact_exponent": 0.5})
    with pytest.raises(ModelError, match="push"):
        sphere_on_block("bad", push=Push((0.0, 0, 0), 0.0, 0.1), **COARSE)
    graph = sphere_on_block("ok", **COARSE)
    with pytest.raises(ModelError, match="not a parameter"):
        graph.require(sp.Symbol("k_nn") - 1, ">", "k_nn > 1")
    with pytest.raises(ModelError, match="static output"):
        graph.output("contact_nodes", 1)
    graph.output("force", effort("contact.point->top"))  # a 3-vector bond read without its size
    with pytest.raises(ModelError, match="without a size"):
        derive(graph)


@pytest.mark.slow
@pytest.mark.parametrize("case", [1, 2])
def test_paper_case(case, tmp_path):
    """The paper's numbers (issue 4, item 5), on the full-size scenes; writes the figures into tmp_path."""
    from bondgraph.paper import figures, measure, run_case
    from bondgraph.paper_bounds import check

    model, result = run_case(case)
    numbers = measure(case, model, result)
    figures(case, model, result, tmp_path)
    (tmp_path / "numbers.json").write_text(json.dumps(numbers))
    checks = {c["name"]: (c["value"], c["bound"], c["status"]) for c in check(case, numbers)}
    assert {k: v for k, v in checks.items() if v[2] != "within"} == {}


def test_a_wrong_scene_parameter_is_refused_by_name(coarse):
    with pytest.raises(coarse.ParameterError, match="k_m"):
        coarse.Model(k_m=-1.0)
    with pytest.raises(coarse.ParameterError, match="mu"):
        coarse.Model(mu=-0.1)


@pytest.mark.parametrize("stretch", [1e-7, 1e-3])
def test_generated_rhs_equals_a_hand_written_one(coarse, stretch):
    """The compiler's equations against benchmarks/sphere_reference.py, written on paper from the physics:
    the same numbers to round-off at pressed, moving states, sticking and slipping, Rayleigh damping on."""
    from benchmarks.sphere_reference import HandWrittenScene

    model = coarse.Model(beta=1e-4)
    reference = HandWrittenScene(coarse.STATE_LAYOUT, divisions=COARSE["divisions"], k_n=COARSE["k_n"],
                                 c_n=COARSE["c_n"], k_m=COARSE["k_m"], tau_m=COARSE["tau_m"],
                                 alpha=COARSE["alpha"], beta=1e-4)
    x = pressed(model, 0.0015, np.random.default_rng(8), stretch=stretch, velocity=1e-2)
    ours, theirs = model.rhs(0.0, x), reference.rhs(0.0, x)
    assert np.abs(ours - theirs).max() <= 1e-12 * np.abs(theirs).max()


def test_boundary_candidates_cover_the_block_surface():
    """contact_nodes="boundary": a lane on every surface node, each weighted by its share of the surface."""
    from bondgraph.language.errors import ModelError
    from bondgraph.fem import box_mesh
    from bondgraph.scenes import boundary_nodes, surface_areas

    mesh = box_mesh((0.2, 0.04, 0.03), (8, 2, 2))
    nodes = boundary_nodes(mesh)
    assert len(nodes) == 9 * 3 * 3 - 7 * 1 * 1  # all but the interior ones
    assert surface_areas(mesh, nodes).sum() == pytest.approx(2 * (0.2 * 0.04 + 0.2 * 0.03 + 0.04 * 0.03))
    graph = sphere_on_block("boundary", contact_nodes="boundary", **COARSE)
    assert graph.parameters["contact_Xx"].lanes == len(nodes)
    with pytest.raises(ModelError, match="contact_nodes"):
        sphere_on_block("bad", contact_nodes="sides", **COARSE)


@pytest.fixture(scope="module")
def untrimmed(tmp_path_factory):
    """The coarse scene with what Case 1 does not need: a zero push, zero-gain PD controllers engaged from
    the start, and contact candidates on every boundary node (benchmarks/trimming.py)."""
    from benchmarks.trimming import ZERO_GAINS, extras

    graph = sphere_on_block("coarse_untrimmed", start=(0.1, 0.02, 0.0505), **COARSE,
                            **extras(push=True, controllers=True, boundary=True))
    return compile_graph(graph, tmp_path_factory.mktemp("untrimmed")).Model(**ZERO_GAINS)


@pytest.mark.parametrize("stretch", [1e-7, 1e-3])
def test_unneeded_parts_change_no_rate(coarse, untrimmed, stretch):
    """At a pressed, moving state (sticking and slipping), the untrimmed rhs on the trimmed model's states
    equals the trimmed rhs: zero push and gains act with nothing, and the boundary lanes never touch."""
    from benchmarks.trimming import embedding, lift

    model = coarse.Model()
    x = pressed(model, 0.0015, np.random.default_rng(9), stretch=stretch, velocity=1e-2)
    y = lift(x, model, untrimmed)
    assert len(untrimmed.state_names) == len(model.state_names) + 5 + 5 * (74 - 27)
    ours, theirs = model.rhs(0.0, x), untrimmed.rhs(0.0, y)[embedding(model, untrimmed)]
    assert np.abs(ours - theirs).max() <= 1e-12 * np.abs(ours).max()


def test_untrimmed_scene_gives_the_same_impact(coarse, untrimmed):
    """Over the first 4 ms of an impact at Case 1's speed, both follow the same trajectory (to the solver's
    tolerance: their error norms see different states)."""
    from benchmarks.sphere_states import just_above_contact
    from benchmarks.trimming import embedding, lift

    model = coarse.Model()
    x0 = just_above_contact(model)
    when = np.linspace(0, 0.004, 9)
    options = dict(rtol=1e-9, atol=1e-12, max_step=2e-4, t_eval=when, scale_atol=False)  # as the bound was set
    a = model.simulate(0.004, x0=x0, **options)
    b = untrimmed.simulate(0.004, x0=lift(x0, model, untrimmed), **options)
    assert a.outputs["indentation"].max() > 0.001  # it did hit
    assert np.abs(a.outputs["cm"] - b.outputs["cm"]).max() < 1e-9
    block = [i for i, n in enumerate(model.state_names) if n.startswith("block.stiffness")]
    index = embedding(model, untrimmed)
    assert np.abs(a.y[block] - b.y[index[block]]).max() < 1e-9
