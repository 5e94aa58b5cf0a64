"""The hex8 FEM layer, verified as an FEM code would be: patch test, rigid modes, symmetry and definiteness,
mass, convergence of a cantilever and of natural frequencies, and an independent assembler."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse.linalg as sla

from bondgraph.language.errors import ModelError, ParameterError
from bondgraph.fem import box_mesh, constrain, element_strains, mass, stiffness
from bondgraph.fem.assembly import elasticity_matrix


def distorted_mesh():
    """A 3x3x3 box whose interior nodes are moved, so the patch test is not trivially passed by symmetry."""
    mesh = box_mesh((1.0, 1.2, 0.9), (3, 3, 3))
    rng = np.random.default_rng(0)
    interior = np.all((mesh.nodes > 1e-9) & (mesh.nodes < np.array([1.0, 1.2, 0.9]) - 1e-9), axis=1)
    mesh.nodes[interior] += rng.uniform(-0.08, 0.08, size=(interior.sum(), 3))
    return mesh


def test_patch_test_linear_field_gives_uniform_strain_and_stress():
    mesh = distorted_mesh()
    A = np.array([[1e-3, 2e-4, -3e-4], [5e-4, -2e-3, 1e-4], [-1e-4, 3e-4, 7e-4]])
    u = (mesh.nodes @ A.T + np.array([0.01, -0.02, 0.005])).ravel()
    strains = element_strains(mesh, u)
    sym = (A + A.T) / 2
    expected = np.array([A[0, 0], A[1, 1], A[2, 2], 2 * sym[1, 2], 2 * sym[0, 2], 2 * sym[0, 1]])
    assert np.allclose(strains, expected[None, None, :], rtol=0, atol=1e-14)
    stress = strains @ elasticity_matrix(2e6, 0.3).T
    assert np.allclose(stress, stress[0, 0], rtol=1e-10)
    # a linear field is in equilibrium: interior nodes carry no force
    forces = (stiffness(mesh, 2e6, 0.3) @ u).reshape(-1, 3)
    interior = np.all((mesh.nodes > 1e-9) & (mesh.nodes < np.array([1.0, 1.2, 0.9]) - 1e-9), axis=1)
    assert np.abs(forces[interior]).max() < 1e-9 * np.abs(forces).max()


def test_free_mesh_has_exactly_six_zero_energy_modes():
    mesh = distorted_mesh()
    K = stiffness(mesh, 1.0, 0.3).toarray()
    w = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(w) < 1e-10 * w.max()) == 6
    assert w[6] > 1e-6 * w.max()


@pytest.mark.parametrize("lumped", [False, True])
def test_symmetry_definiteness_and_total_mass(lumped):
    mesh = box_mesh((0.2, 0.04, 0.03), (7, 2, 2))
    K = stiffness(mesh, 1.75971e6, 0.45)
    M = mass(mesh, 1148.0, lumped=lumped)
    for A in (K, M):
        assert abs(A - A.T).max() <= 1e-12 * abs(A).max()
    dm = constrain(mesh, ("zmin",))
    scipy.linalg.cholesky(dm.reduce(K).toarray())  # raises unless positive definite
    scipy.linalg.cholesky(M.toarray())
    ux = np.zeros(mesh.n_dofs)
    ux[0::3] = 1.0
    assert ux @ M @ ux == pytest.approx(1148.0 * 0.2 * 0.04 * 0.03, rel=1e-12)
    if lumped:
        assert abs(M - M.T).nnz == 0 and M.nnz == mesh.n_dofs


def cantilever_tip_deflection(divisions, E=1.0e6, L=1.0, b=0.1, h=0.1, P=1.0):
    mesh = box_mesh((L, b, h), divisions)
    dm = constrain(mesh, ("xmin",))
    tip = mesh.faces["xmax"]
    y, z = mesh.nodes[tip, 1], mesh.nodes[tip, 2]
    weights = (np.where(np.isclose(y, 0) | np.isclose(y, b), 0.5, 1.0)
               * np.where(np.isclose(z, 0) | np.isclose(z, h), 0.5, 1.0))  # tributary areas
    f = np.zeros(mesh.n_dofs)
    f[3 * tip + 2] = -P * weights / weights.sum()
    u = dm.expand(sla.spsolve(dm.reduce(stiffness(mesh, E, 0.0)).tocsc(), f[dm.free]))
    return -np.mean(u[3 * tip + 2])


def test_cantilever_converges_to_beam_theory_at_second_order():
    E, L, b, h, P = 1.0e6, 1.0, 0.1, 0.1, 1.0
    inertia, G = b * h ** 3 / 12, E / 2  # nu = 0: no Poisson coupling at the clamp
    timoshenko = P * L ** 3 / (3 * E * inertia) + P * L / (5 / 6 * G * b * h)
    errors = [abs(timoshenko - cantilever_tip_deflection((10 * k, k, k))) / timoshenko for k in (1, 2, 4, 8)]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert all(e1 > e2 for e1, e2 in zip(errors, errors[1:]))
    assert rates[-1] > 1.8  # observed: 1.58, 1.87, 1.97
    assert errors[-1] < 0.01


def lowest_frequencies(divisions, lumped, k=3):
    mesh = box_mesh((0.2, 0.04, 0.03), divisions)
    dm = constrain(mesh, ("zmin",))
    K = dm.reduce(stiffness(mesh, 1.75971e6, 0.45))
    M = dm.reduce(mass(mesh, 1148.0, lumped=lumped))
    w = sla.eigsh(K, k=k, M=M, sigma=0, which="LM")[0]
    return np.sqrt(np.sort(w)) / (2 * np.pi)


def test_natural_frequencies_converge_and_mass_forms_bracket():
    meshes = [(10, 2, 2), (20, 4, 3), (40, 8, 6)]
    consistent = np.array([lowest_frequencies(d, False) for d in meshes])
    lumped = np.array([lowest_frequencies(d, True) for d in meshes])
    gap = np.abs(consistent - lumped)[:, 0] / consistent[:, 0]
    assert np.all(consistent[:, 0] > lumped[:, 0])  # consistent mass is stiffer in frequency than lumped
    assert gap[0] > gap[1] > gap[2] and gap[-1] < 0.01  # observed gaps 8.3 %, 2.8 %, 0.8 %
    steps = np.abs(np.diff(consistent[:, 0]))
    assert steps[1] < steps[0]  # successive refinements change the frequency less


def test_unknown_face_and_bad_material_are_reported():
    mesh = box_mesh((1, 1, 1), (1, 1, 1))
    with pytest.raises(ModelError, match="top"):
        constrain(mesh, ("top",))
    with pytest.raises(ParameterError, match="Poisson"):
        stiffness(mesh, 1.0, 0.5)
    with pytest.raises(ParameterError, match="density"):
        mass(mesh, -1.0)


def test_agrees_with_scikit_fem():
    skfem = pytest.importorskip("skfem")
    from skfem.helpers import dot
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    mesh = box_mesh((0.2, 0.04, 0.03), (5, 2, 3))
    axes = [np.unique(np.round(mesh.nodes[:, a], 12)) for a in range(3)]
    ref = skfem.MeshHex.init_tensor(*axes)
    # node map: ours -> theirs, by coordinates
    key = lambda pts: np.lexsort(np.round(pts, 10).T[::-1])  # noqa: E731
    ours, theirs = key(mesh.nodes), key(ref.p.T)
    perm = np.empty(mesh.n_nodes, dtype=int)
    perm[ours] = theirs
    basis = skfem.Basis(ref, skfem.ElementVector(skfem.ElementHex1()), intorder=4)
    dofs = (3 * perm[:, None] + np.arange(3)).ravel()
    K_ref = skfem.asm(linear_elasticity(*lame_parameters(1.75971e6, 0.45)), basis)[dofs][:, dofs]

    @skfem.BilinearForm
    def mass_form(u, v, w):
        return 1148.0 * dot(u, v)

    M_ref = skfem.asm(mass_form, basis)[dofs][:, dofs]
    K = stiffness(mesh, 1.75971e6, 0.45)
    M = mass(mesh, 1148.0)
    assert abs(K - K_ref).max() <= 1e-10 * abs(K_ref).max()
    assert abs(M - M_ref).max() <= 1e-10 * abs(M_ref).max()
