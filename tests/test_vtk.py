"""ParaView export and animation of the coarse sphere scene: the tables a generated module carries, the .pvd
series read back with meshio (fields, shapes and values against the states and outputs), the GIF, and the
CLI's checks."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bondgraph.animate import animate, boundary_faces
from bondgraph.meshdata import field_of
from bondgraph.vtk import sphere_surface, write_series, write_xdmf, ownership_problem

from ._coarse import coarse_module, coarse_module_path
from .conftest import GENERATED, run_cli

meshio = pytest.importorskip("meshio")


@pytest.fixture(scope="module")
def run():
    """(module, model, field, result): 20 ms of the drop, the sphere touching the middle node at the end."""
    mod = coarse_module()
    model = mod.Model()
    result = model.simulate(0.02, max_step=2e-4, t_eval=np.linspace(0.0, 0.02, 6))
    return mod, model, field_of(mod, model), result


def test_the_module_carries_the_mesh(run):
    mod, model, field, _ = run
    assert {"block.nodes", "block.cells", "block.dofs", "contact_forces.nodes"} <= set(mod.TABLES)
    assert field.points.shape == (9 * 3 * 3, 3) and field.cells.shape == (8 * 2 * 2, 8)
    assert len(field.q_rows) == len(field.p_rows) == 3 * 9 * 3 * 2  # the bottom layer is fixed
    names = [model.state_names[i] for i in field.q_rows]
    assert names[0] == "block.stiffness.q[0]" and names[-1] == f"block.stiffness.q[{len(names) - 1}]"
    top = field.nodal_outputs["contact_forces"]
    np.testing.assert_array_equal(field.points[top], np.column_stack(list(model.table("contact_nodes").values())))


def test_vtk_series_loads_back_with_the_right_fields(run, tmp_path):
    mod, model, field, result = run
    (pvd,) = write_series(tmp_path, field, result, "drop")
    entries = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    assert len(entries) == 2 * len(result.t)
    blocks = [e for e in entries if e.get("part") == "0"]
    spheres = [e for e in entries if e.get("part") == "1"]
    np.testing.assert_array_equal([float(e.get("timestep")) for e in blocks], result.t)
    touched = False
    for k, (entry, sphere_entry) in enumerate(zip(blocks, spheres)):
        mesh = meshio.read(tmp_path / entry.get("file"))
        assert set(mesh.point_data) == {"displacement", "velocity", "contact_force"}
        assert mesh.cells_dict["hexahedron"].shape == (32, 8)
        u = mesh.point_data["displacement"]
        # displacement is the field's q states; the points are the deformed mesh
        np.testing.assert_array_equal(u[field.dof_node, field.dof_direction], result.y[field.q_rows, k])
        np.testing.assert_allclose(mesh.points, field.points + u, rtol=0, atol=1e-15)
        assert np.all(u[field.points[:, 2] == 0.0] == 0.0)  # the fixed bottom face
        v = mesh.point_data["velocity"]
        np.testing.assert_allclose(v[field.dof_node, field.dof_direction],
                                   model.rhs(result.t[k], result.y[:, k])[field.q_rows], rtol=1e-14)
        f = mesh.point_data["contact_force"]
        top = field.nodal_outputs["contact_forces"]
        np.testing.assert_array_equal(f[top], result.outputs["contact_forces"][k])
        off = np.setdiff1d(np.arange(field.n_nodes), top)
        assert np.all(f[off] == 0.0)
        loaded = np.flatnonzero(np.abs(f).sum(axis=1))
        assert set(loaded) <= set(top)
        touched |= loaded.size > 0
        ball = meshio.read(tmp_path / sphere_entry.get("file"))
        centre = result.outputs["cm"][:, k]
        np.testing.assert_allclose(np.linalg.norm(ball.points - centre, axis=1), model.parameters["radius"],
                                   rtol=1e-12)
        np.testing.assert_allclose(ball.points.mean(axis=0), centre, atol=1e-12)
    assert touched  # the sphere reached the block within the run


def test_xdmf_series_matches_the_pvd_series(run, tmp_path):
    """One XDMF time series per part (the mesh once, the fields per sample) holds what the .pvd series does:
    the block's reference mesh plus its displacement is the .pvd's deformed mesh, the fields are equal, and
    the sphere's surface moved by its displacement is the .pvd's sphere."""
    pytest.importorskip("h5py")
    _, _, field, result = run
    (pvd,) = write_series(tmp_path / "pvd", field, result, "drop")
    target = tmp_path / "xdmf" / "drop.xdmf"
    written = write_xdmf(target, field, result)
    assert [p.name for p in written] == ["drop.xdmf", "drop.h5", "drop_sphere.xdmf", "drop_sphere.h5"]
    assert sorted(p.name for p in target.parent.iterdir()) == sorted(p.name for p in written)  # no scratch left
    entries = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    files = {(e.get("part"), float(e.get("timestep"))): tmp_path / "pvd" / e.get("file") for e in entries}
    with meshio.xdmf.TimeSeriesReader(target) as reader:
        points, cells = reader.read_points_cells()
        assert reader.num_steps == len(result.t)
        np.testing.assert_array_equal(points, field.points)
        assert cells[0].type == "hexahedron"
        np.testing.assert_array_equal(cells[0].data, field.cells)
        steps = [reader.read_data(k) for k in range(reader.num_steps)]
    np.testing.assert_array_equal([t for t, _, _ in steps], result.t)
    for k in (0, len(result.t) - 1):
        t, data, _ = steps[k]
        block = meshio.read(files["0", t])
        assert set(data) == set(block.point_data) == {"displacement", "velocity", "contact_force"}
        for name, values in block.point_data.items():
            np.testing.assert_array_equal(data[name], values)
        np.testing.assert_array_equal(points + data["displacement"], block.points)
    assert np.abs(steps[-1][1]["contact_force"]).sum() > 0  # the sphere touched the block by then
    with meshio.xdmf.TimeSeriesReader(target.with_name("drop_sphere.xdmf")) as reader:
        surface, cells = reader.read_points_cells()
        assert cells[0].type == "triangle" and reader.num_steps == len(result.t)
        t, data, _ = reader.read_data(len(result.t) - 1)
    ball = meshio.read(files["1", t])
    np.testing.assert_allclose(surface + data["displacement"], ball.points, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(data["body_coordinates"], ball.point_data["body_coordinates"])
    # thinned as the .pvd series is: every 2nd sample and the last
    thin = write_xdmf(tmp_path / "thin.xdmf", field, result, every=2)
    with meshio.xdmf.TimeSeriesReader(thin[0]) as reader:
        reader.read_points_cells()  # meshio reads the steps after the mesh
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
    assert times == [float(result.t[k]) for k in (0, 2, 4, 5)]


def test_xdmf_replaces_only_its_own_files(run, tmp_path):
    pytest.importorskip("h5py")
    from bondgraph.language.errors import OutputError

    _, _, field, result = run
    target = tmp_path / "drop.xdmf"
    written = write_xdmf(target, field, result, every=5)
    assert all(ownership_problem(p) is None for p in written)
    write_xdmf(target, field, result, every=5)  # its own files: replaced
    edited = target.read_text().replace("TimeSeries_meshio", "TimeSeries_mine")
    target.write_text(edited)
    assert "edited" in ownership_problem(target)
    with pytest.raises(OutputError, match="drop.xdmf' exists and is not bondgraph's to replace"):
        write_xdmf(target, field, result)
    assert target.read_text() == edited
    target.unlink()
    mine = tmp_path / "drop_sphere.h5"
    mine.write_bytes(b"my data")
    with pytest.raises(OutputError, match="drop_sphere.h5' exists"):
        write_xdmf(target, field, result)
    assert mine.read_bytes() == b"my data" and not target.exists()


def test_vtk_replaces_only_its_own_files(run, tmp_path):
    from bondgraph.language.errors import OutputError

    _, _, field, result = run
    (pvd,) = write_series(tmp_path, field, result, "drop")
    written = sorted(tmp_path.glob("drop*"))
    assert len(written) == 1 + 2 * len(result.t) and all(ownership_problem(p) is None for p in written)
    write_series(tmp_path, field, result, "drop")  # its own files: replaced
    block = tmp_path / "drop_block_00003.vtu"
    edited = block.read_text().replace("displacement", "shift")
    block.write_text(edited)
    assert "edited" in ownership_problem(block)
    with pytest.raises(OutputError, match="drop_block_00003.vtu' exists and is not bondgraph's to replace"):
        write_series(tmp_path, field, result, "drop")
    assert block.read_text() == edited
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "drop.pvd").write_text("<my notes/>")
    with pytest.raises(OutputError, match="drop.pvd' exists and is not bondgraph's"):
        write_series(mine, field, result, "drop")
    assert (mine / "drop.pvd").read_text() == "<my notes/>" and not list(mine.glob("*.vtu"))


def test_cli_xdmf_and_its_errors(tmp_path):
    pytest.importorskip("h5py")
    target = tmp_path / "out" / "drop.xdmf"
    proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", "--xdmf", str(target), "--vtk-every",
                   "4", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in target.parent.iterdir()) == ["drop.h5", "drop.xdmf", "drop_sphere.h5",
                                                               "drop_sphere.xdmf"]
    assert f"wrote {target}\n" in proc.stdout
    with meshio.xdmf.TimeSeriesReader(target) as reader:
        assert reader.num_steps == 6  # samples 0, 4, ..., 20 of 21
    (tmp_path / "theirs.h5").write_bytes(b"not ours")
    for bad, words in ((["--xdmf", str(tmp_path / "x.vtu")], "--xdmf '%s': must end in .xdmf" % (tmp_path / "x.vtu")),
                       (["--xdmf", str(tmp_path / "theirs.xdmf")], "--xdmf: '%s' exists and is not bondgraph's"
                        % (tmp_path / "theirs.h5"))):
        proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", *bad)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
        assert proc.stderr.startswith(f"error: {words}"), proc.stderr
    assert (tmp_path / "theirs.h5").read_bytes() == b"not ours" and not (tmp_path / "theirs.xdmf").exists()
    plain = run_cli("run", str(GENERATED / "mass_spring_damper.py"), "--xdmf", str(tmp_path / "m.xdmf"))
    assert plain.returncode == 2 and plain.stderr.startswith("error: --xdmf: model 'mass_spring_damper' has no FEM")


def test_sphere_surface_is_closed():
    points, triangles = sphere_surface(8, 4)
    edges = np.sort(np.vstack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2) and np.allclose(np.linalg.norm(points, axis=1), 1.0)


def test_boundary_faces_of_the_block(run):
    _, _, field, _ = run
    assert len(boundary_faces(field.cells)) == 2 * (8 * 2 + 8 * 2 + 2 * 2)


def test_animation_gif(run, tmp_path):
    from PIL import Image

    _, _, field, result = run
    target = animate(tmp_path / "drop.gif", field, result, max_frames=3, fps=5)
    with Image.open(target) as image:
        assert image.format == "GIF" and image.n_frames == 3


def test_cli_vtk_and_its_errors(tmp_path):
    out = tmp_path / "vtk"
    proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", "--vtk", str(out), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert (out / "coarse_drop.pvd").exists() and len(list(out.glob("*.vtu"))) == 2 * 21
    plain = run_cli("run", str(GENERATED / "mass_spring_damper.py"), "--vtk", str(tmp_path / "x"))
    assert plain.returncode == 2 and plain.stderr.count("\n") == 1
    assert plain.stderr.startswith("error: --vtk: model 'mass_spring_damper' has no FEM field")
    thin = tmp_path / "thin"
    proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", "--vtk", str(thin), "--vtk-every", "5",
                   "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert len(list(thin.glob("*.vtu"))) == 2 * 5  # samples 0, 5, 10, 15 and the last (20) of 21
    steps = [float(d.get("timestep")) for d in ET.parse(thin / "coarse_drop.pvd").getroot().iter("DataSet")]
    full = [float(d.get("timestep")) for d in ET.parse(out / "coarse_drop.pvd").getroot().iter("DataSet")]
    assert steps == [t for t in full if t in steps] and len(steps) == 10 and steps[-1] == full[-1]
    for bad, words in ((["--vtk", str(thin), "--vtk-every", "0"], "--vtk-every 0: must be a positive integer"),
                       (["--vtk-every", "2"], "--vtk-every goes with --vtk or --xdmf")):
        proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", *bad)
        assert proc.returncode == 2 and proc.stderr.strip() == f"error: {words}", proc.stderr
    (out / "coarse_drop_sphere_00020.vtu").write_text("<mine/>")  # a user's file where the run would write
    proc = run_cli("run", str(coarse_module_path()), "--t-end", "0.004", "--vtk", str(out), "--no-progress")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "simulated" not in proc.stdout
    assert proc.stderr.startswith("error: --vtk: '") and "coarse_drop_sphere_00020.vtu' exists and is not " \
        "bondgraph's to replace" in proc.stderr
    wrong = run_cli("run", str(coarse_module_path()), "--animate", str(tmp_path / "drop.avi"))
    assert wrong.returncode == 2 and "must end in .gif or .mp4" in wrong.stderr and "Traceback" not in wrong.stderr


def test_cli_mp4_without_ffmpeg_is_one_line(tmp_path):
    from matplotlib import animation

    if animation.writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg is installed here")
    proc = run_cli("run", str(coarse_module_path()), "--animate", str(tmp_path / "drop.mp4"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "needs ffmpeg" in proc.stderr
    assert not (tmp_path / "drop.mp4").exists()
