"""ParaView export of an FEM run: the deformed mesh and the sphere over time, one ``.pvd`` to open.

    DIR/<stem>.pvd                  the collection: every sample's block (part 0) and sphere (part 1)
    DIR/<stem>_block_<k>.vtu        the deformed hexahedra (reference coordinates + displacement), point
                                    data displacement, velocity and contact_force (zero off the contact face)
    DIR/<stem>_sphere_<k>.vtu       a triangulated sphere surface at the CM, turned by the orientation; its
                                    point data body_coordinates (the body-frame position) shows the roll

Each file is written atomically and the collection last, so a ``.pvd`` only ever lists complete files.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .language.files import atomic_write
from .meshdata import FemField


def sphere_surface(n_lon: int = 24, n_lat: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere points (n, 3) and triangles (m, 3): a latitude-longitude grid with single poles."""
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
    ring = np.column_stack([np.outer(np.sin(lat), np.cos(lon)).ravel(), np.outer(np.sin(lat), np.sin(lon)).ravel(),
                            np.repeat(np.cos(lat), n_lon)])
    points = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    south = len(points) - 1

    def at(i, j):
        return 1 + i * n_lon + j % n_lon

    triangles = [(0, at(0, j), at(0, j + 1)) for j in range(n_lon)]
    for i in range(n_lat - 2):
        for j in range(n_lon):
            triangles += [(at(i, j), at(i + 1, j), at(i + 1, j + 1)), (at(i, j), at(i + 1, j + 1), at(i, j + 1))]
    triangles += [(at(n_lat - 2, j), south, at(n_lat - 2, j + 1)) for j in range(n_lon)]
    return points, np.array(triangles, dtype=np.int64)


def write_atomically(path: Path, write) -> None:
    """Call ``write(filename)`` on a scratch file (for writers that need a name, such as meshio's and
    matplotlib's), then put its bytes in place atomically."""
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as scratch:
        target = Path(scratch) / path.name
        write(str(target))
        atomic_write(path, target.read_bytes())


def _write_vtu(path: Path, mesh) -> None:
    import meshio

    write_atomically(path, lambda name: meshio.write(name, mesh, file_format="vtu"))


def write_series(directory: Path, field: FemField, result, stem: str, every: int = 1) -> list[Path]:
    """Write the block (and the sphere, when the model has one) at every ``every``-th sample of ``result``
    and at its last; return the ``.pvd`` path. Files are numbered by sample, so a thinned series keeps its
    times."""
    import meshio

    directory.mkdir(parents=True, exist_ok=True)
    data = field.point_data(result)
    pose = field.sphere_pose(result)
    unit, triangles = sphere_surface()
    digits = max(5, len(str(len(result.t))))
    entries = []
    if every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    kept = sorted(set(range(0, len(result.t), every)) | ({len(result.t) - 1} if len(result.t) else set()))
    for k in kept:
        t = result.t[k]
        name = f"{stem}_block_{k:0{digits}d}.vtu"
        block = meshio.Mesh(field.points + data["displacement"][k], [("hexahedron", field.cells)],
                            point_data={key: values[k] for key, values in data.items()})
        _write_vtu(directory / name, block)
        entries.append((float(t), 0, "block", name))
        if pose is not None:
            centre, rotation = pose
            radius = field.radius or 0.0
            if radius > 0:
                sphere = meshio.Mesh(centre[k] + radius * unit @ rotation[k].T, [("triangle", triangles)],
                                     point_data={"body_coordinates": radius * unit})
            else:
                sphere = meshio.Mesh(centre[k][None, :], [("vertex", np.zeros((1, 1), dtype=np.int64))])
            name = f"{stem}_sphere_{k:0{digits}d}.vtu"
            _write_vtu(directory / name, sphere)
            entries.append((float(t), 1, "sphere", name))
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
    lines += [f'    <DataSet timestep="{t!r}" group="" part="{part}" name="{label}" file={quoteattr(name)}/>'
              for t, part, label, name in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    collection = directory / f"{stem}.pvd"
    atomic_write(collection, "\n".join(lines).encode())
    return [collection]
