"""The pure helpers of benchmarks/cvode.py (the CVODE baseline of the speed target): the per-state typical
sizes, the column colouring and the contact-aware difference Jacobian. None of them needs scikit-sundae."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from benchmarks import cvode
from benchmarks.sphere_reference import HandWrittenScene
from bondgraph.fem import box_mesh, constrain

DIVISIONS = (3, 2, 2)


def small_scene() -> HandWrittenScene:
    """The hand-written Case 1 on a 3 x 2 x 2 block, its states laid out as the generated module's."""
    mesh = box_mesh((0.2, 0.04, 0.03), DIVISIONS)
    free = constrain(mesh, ("zmin",)).free.size
    lanes = len(mesh.faces["zmax"])
    sizes = [("block.inertia", "p", free), ("block.stiffness", "q", free), ("ball.linear", "p", 3),
             ("ball.angular", "p", 3), ("contact.gap", "q", lanes), ("contact.relaxation_spring", "q", lanes),
             ("contact.stick", "q", 3 * lanes), ("ball.position", "x", 3), ("ball.orientation", "x", 4)]
    layout, offset = [], 0
    for element, letter, n in sizes:
        layout.append((element, letter, offset, n))
        offset += n
    return HandWrittenScene(layout, divisions=DIVISIONS)


def a_state(scene: HandWrittenScene, touching: np.ndarray, rng) -> np.ndarray:
    """A moving state with the sphere pressed on the block; the lanes in ``touching`` in contact."""
    sl = scene.slices
    n = max(s.stop for s in sl.values())
    x = np.zeros(n)
    x[sl["block.inertia.p"]] = scene.m * rng.normal(0.0, 0.05, scene.m.size)
    x[sl["block.stiffness.q"]] = rng.normal(0.0, 1e-4, scene.m.size)
    x[sl["ball.linear.p"]] = [0.01, -0.02, -0.5]
    x[sl["ball.angular.p"]] = scene.J * np.array([0.1, -0.2, 0.05])
    gap = -np.abs(rng.normal(0.01, 0.003, len(scene.X)))
    gap[touching] = rng.uniform(1e-4, 2e-3, touching.size)
    x[sl["contact.gap.q"]] = gap
    x[sl["contact.relaxation_spring.q"]] = np.where(gap > 0, 1e-4, 0.0)
    stick = np.zeros((3, len(scene.X)))
    stick[:, touching] = rng.normal(0.0, 1e-5, (3, touching.size))
    x[sl["contact.stick.q"]] = stick.ravel()
    x[sl["ball.position.x"]] = [0.1, 0.02, 0.049]
    quaternion = np.array([1.0, 0.01, -0.02, 0.005])
    x[sl["ball.orientation.x"]] = quaternion / np.linalg.norm(quaternion)
    return x


def dense_differences(rhs, x, inc) -> np.ndarray:
    f0 = rhs(0.0, x)
    columns = []
    for j in range(x.size):
        shifted = x.copy()
        shifted[j] += inc[j]
        columns.append((rhs(0.0, shifted) - f0) / inc[j])
    return np.array(columns).T


def test_typical_sizes_scale_each_block():
    scene = small_scene()
    size = cvode.typical_sizes(scene.slices, scene.m, scene.M, scene.J)
    sl, s = scene.slices, cvode.SCALES
    assert np.all(size > 0)
    assert np.allclose(size[sl["block.inertia.p"]], scene.m * s["velocity"])
    assert np.all(size[sl["block.stiffness.q"]] == s["displacement"])
    assert np.allclose(size[sl["ball.linear.p"]], scene.M * s["ball_velocity"])
    assert np.allclose(size[sl["ball.angular.p"]], scene.J * s["spin"])
    assert np.all(size[sl["contact.stick.q"]] == s["stick"])
    assert np.all(size[sl["ball.orientation.x"]] == 1.0)
    broken = dict(sl)
    broken["extra.q"] = slice(size.size, size.size + 2)
    with pytest.raises(ValueError, match="outside"):
        cvode.typical_sizes(broken, scene.m, scene.M, scene.J)


def test_column_groups_share_no_row():
    rng = np.random.default_rng(3)
    pattern = (sps.random(60, 60, density=0.08, random_state=rng) + sps.identity(60)).tolil()
    pattern[5, :] = 1.0  # a dense row, left out below
    pattern = pattern.tocsc()
    for ignore in ((), (5,)):
        groups = cvode.column_groups(pattern, ignore_rows=ignore)
        assert sorted(np.concatenate(groups)) == list(range(60))
        counted = np.ones(60, dtype=bool)
        counted[list(ignore)] = False
        dense = pattern.toarray() != 0
        for group in groups:
            assert dense[counted][:, group].sum(axis=1).max() <= 1
    assert len(cvode.column_groups(pattern)) == 60  # the dense row puts every column in a group of its own


def test_contact_jacobian_equals_dense_differences():
    """At states with some lanes in contact the coloured Jacobian equals forward differences column by
    column (the same increments, the sum of shifts aside); lanes out of contact give exact zeros in the
    sphere's rows."""
    scene = small_scene()
    rng = np.random.default_rng(11)
    lanes = len(scene.X)
    typical = cvode.typical_sizes(scene.slices, scene.m, scene.M, scene.J)
    n = typical.size
    # the structure: every entry that differences see with every lane in contact, at a few states
    pattern = np.zeros((n, n), dtype=bool)
    for seed in range(3):
        x = a_state(scene, np.arange(lanes), np.random.default_rng(seed))
        pattern |= dense_differences(scene.rhs, x, 1e-7 * np.maximum(np.abs(x), typical)) != 0
    jacobian = cvode.ContactJacobian(scene.rhs, sps.csc_matrix(pattern.astype(float)), scene.slices,
                                     scene.dofs, typical)
    for touching in (np.array([], dtype=int), np.array([4]), rng.choice(lanes, 5, replace=False)):
        x = a_state(scene, touching, rng)
        data = np.zeros(jacobian.sparsity.nnz)
        before = jacobian.calls
        jacobian(0.0, x, scene.rhs(0.0, x), data)
        ours = sps.csc_matrix((data, jacobian.indices, jacobian.indptr), shape=(n, n)).toarray()
        inc = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(x), typical)
        expected = dense_differences(scene.rhs, x, (x + inc) - x)
        scale = np.abs(expected).max(axis=1, keepdims=True) + 1e-300
        # a shared shift changes the round-off, not the differences: far below their own error (sqrt(eps))
        assert (np.abs(ours - expected) / scale).max() <= 1e-6
        out = ~np.isin(jacobian.lane_of, touching) & (jacobian.lane_of >= 0)
        assert np.all(ours[jacobian.is_ball_row][:, out] == 0.0)
        assert jacobian.calls - before < n  # fewer rhs calls than a column at a time
