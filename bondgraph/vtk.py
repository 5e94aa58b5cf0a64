"""ParaView export of an FEM run: the deformed mesh and the sphere over time, as a ``.pvd`` collection of
``.vtu`` files (one per part and sample) or as XDMF time series (the mesh once, the fields per sample).

The ``.pvd`` series (``run --vtk DIR``):

    DIR/<stem>.pvd                  the collection: every sample's block (part 0) and sphere (part 1)
    DIR/<stem>_block_<k>.vtu        the deformed hexahedra (reference coordinates + displacement), point
                                    data displacement, velocity and contact_force (zero off the contact face)
    DIR/<stem>_sphere_<k>.vtu       a triangulated sphere surface at the CM, turned by the orientation; its
                                    point data body_coordinates (the body-frame position) shows the roll

Each file is written atomically and the collection last, so a ``.pvd`` only ever lists complete files. Each
carries bondgraph's digest line (as an ``.xdmf`` does, below), and an existing one is replaced only when
bondgraph wrote it and it is unchanged since (:func:`check_series_targets`).

The XDMF series (``run --xdmf FILE.xdmf``), written by meshio's XDMF ``TimeSeriesWriter`` with its data in
HDF5 (h5py), gzip-compressed:

    FILE.xdmf, FILE.h5                the block: the reference mesh once; per sample displacement, velocity and
                                      contact_force (warp the mesh by displacement to see it deformed)
    FILE_sphere.xdmf, FILE_sphere.h5  the sphere, when the model has one: its surface at the first sample;
                                      per sample displacement (the rigid motion since) and body_coordinates

Each pair is written in a scratch folder beside FILE and moved into place, the ``.h5`` first. An existing
file is replaced only when bondgraph wrote it (:func:`ownership_problem`): an ``.xdmf`` by the digest in its
second line, an ``.h5`` by the attribute this module puts on its root group.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .language.errors import OutputError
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

    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as scratch:
        target = Path(scratch) / path.name
        meshio.write(str(target), mesh, file_format="vtu")
        atomic_write(path, _sign_xml(target.read_bytes()))


def series_paths(stem: str, n_samples: int, every: int = 1, sphere: bool = True) -> list[Path]:
    """The file names (relative to the folder) that write_series writes for ``n_samples`` samples."""
    digits = max(5, len(str(n_samples)))
    parts = ("block", "sphere") if sphere else ("block",)
    return [Path(f"{stem}.pvd")] + [Path(f"{stem}_{part}_{k:0{digits}d}.vtu")
                                    for k in _kept(n_samples, every) for part in parts]


def _refuse_foreign(paths, instead: str) -> None:
    """Refuse (OutputError) to replace any of ``paths`` that exists and is not bondgraph's."""
    for path in paths:
        if path.exists():
            why = ownership_problem(path)
            if why:
                raise OutputError(f"'{path}' exists and is not bondgraph's to replace: {why}; remove it or "
                                  f"choose {instead}")


def check_series_targets(directory: Path, names: list[Path]) -> None:
    """Refuse (OutputError) to replace any of ``names`` in ``directory`` that exists and is not bondgraph's."""
    _refuse_foreign([Path(directory) / name for name in names], "another --vtk folder")


def write_series(directory: Path, field: FemField, result, stem: str, every: int = 1) -> list[Path]:
    """Write the block (and the sphere, when the model has one) at every ``every``-th sample of ``result``
    and at its last; return the ``.pvd`` path. Files are numbered by sample, so a thinned series keeps its
    times."""
    import meshio

    data = field.point_data(result)
    pose = field.sphere_pose(result)
    check_series_targets(directory, series_paths(stem, len(result.t), every, pose is not None))
    directory.mkdir(parents=True, exist_ok=True)
    unit, triangles = sphere_surface()
    digits = max(5, len(str(len(result.t))))
    entries = []
    for k in _kept(len(result.t), every):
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
    atomic_write(collection, _sign_xml("\n".join(lines).encode()))
    return [collection]


# ------------------------------------------------------------------------------------------------ XDMF
#: The second line of an XML file (.xdmf, .vtu, .pvd) bondgraph wrote: the sha256 of every byte after it.
XDMF_MARK = "<!-- bondgraph sha256:"
#: The root-group attribute of an HDF5 file bondgraph wrote for an XDMF series (its value: the series' name).
H5_MARK = "bondgraph_xdmf_series"


def xdmf_paths(target: Path, sphere: bool = True) -> list[Path]:
    """The files ``write_xdmf(target, ...)`` writes: FILE.xdmf and FILE.h5, and (``sphere``) FILE_sphere.xdmf
    and FILE_sphere.h5."""
    target = Path(target)
    stems = [target.stem] + ([f"{target.stem}_sphere"] if sphere else [])
    return [target.with_name(stem + suffix) for stem in stems for suffix in (target.suffix, ".h5")]


def _sign_xml(text: bytes) -> bytes:
    """XML (meshio's, or a .pvd) with the digest line inserted after the XML declaration (or first)."""
    head, body = (text.split(b"\n", 1) if text.startswith(b"<?xml") else (b"", text))
    body = body.lstrip(b"\n")
    mark = f"{XDMF_MARK}{hashlib.sha256(body).hexdigest()} -->".encode()
    return (head + b"\n" if head else b"") + mark + b"\n" + body


def ownership_problem(path: Path) -> str | None:
    """None when ``path`` (an ``.xdmf``, ``.vtu`` or ``.pvd``, or an ``.h5``) is a file this module wrote
    (an XML file unchanged since); otherwise why not, as a phrase."""
    path = Path(path)
    if path.suffix.lower() == ".h5":
        import h5py

        try:
            with h5py.File(path, "r") as handle:
                mark = handle.attrs.get(H5_MARK)
        except OSError:
            return "it is not an HDF5 file that bondgraph wrote"
        return None if mark is not None else "it is an HDF5 file that bondgraph did not write"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"it cannot be read ({exc.strerror or exc})"
    lines = data.split(b"\n", 2)
    for i, line in enumerate(lines[:2]):
        if line.startswith(XDMF_MARK.encode()):
            body = b"\n".join(lines[i + 1:])
            if line == f"{XDMF_MARK}{hashlib.sha256(body).hexdigest()} -->".encode():
                return None
            return "it was edited since bondgraph wrote it (its digest does not match)"
    return "it was not written by bondgraph"


def check_xdmf_targets(target: Path, sphere: bool = True) -> None:
    """Refuse (OutputError) to replace any of the series' files that exists and is not bondgraph's."""
    _refuse_foreign(xdmf_paths(target, sphere), "another --xdmf")


@contextlib.contextmanager
def _working_directory(path: Path):
    """meshio's TimeSeriesWriter puts its .h5 in the working directory, whatever the .xdmf's folder."""
    before = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(before)


def _write_one_series(target: Path, points, cells, times, data) -> list[Path]:
    """One XDMF time series (``data(k)`` the point data of sample ``k``) at ``target``, and its .h5 beside."""
    import h5py
    import meshio

    h5 = target.with_suffix(".h5")
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=f".{target.name}.") as scratch:
        scratch = Path(scratch)
        with _working_directory(scratch):
            with meshio.xdmf.TimeSeriesWriter(target.name) as writer:
                writer.write_points_cells(points, cells)
                for k, t in times:
                    writer.write_data(t, point_data=data(k))
        # meshio stores its datasets uncompressed: copy them, gzip-compressed, under the same names (the
        # .xdmf names the .h5 by its file name and the datasets by theirs), and mark the file as ours
        raw = scratch / f"{target.stem}.h5"
        packed = scratch / f".{target.stem}.packed.h5"
        with h5py.File(raw, "r") as source, h5py.File(packed, "w", track_order=True) as copy:
            for name, dataset in source.items():
                values = dataset[()]
                options = {"compression": "gzip", "shuffle": True} if values.size > 64 else {}
                copy.create_dataset(name, data=values, **options)
            copy.attrs[H5_MARK] = target.name
        os.chmod(packed, 0o666 & ~_umask())
        os.replace(packed, h5)
        atomic_write(target, _sign_xml((scratch / target.name).read_bytes()))
    return [target, h5]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _kept(n: int, every: int) -> list[int]:
    """Every ``every``-th of ``n`` samples, and the last."""
    if every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    return sorted(set(range(0, n, every)) | ({n - 1} if n else set()))


def write_xdmf(target: Path, field: FemField, result, every: int = 1) -> list[Path]:
    """Write the block (and the sphere, when the model has one) as XDMF time series at every ``every``-th
    sample of ``result`` and at its last: FILE.xdmf + FILE.h5, FILE_sphere.xdmf + FILE_sphere.h5 (see
    :func:`xdmf_paths`). The block's mesh is the reference one; its displacement field deforms it. Return the
    paths written. Refuses (OutputError) to replace a file bondgraph did not write."""
    target = Path(target)
    data = field.point_data(result)
    pose = field.sphere_pose(result)
    check_xdmf_targets(target, pose is not None)
    target.parent.mkdir(parents=True, exist_ok=True)
    times = [(k, float(result.t[k])) for k in _kept(len(result.t), every)]
    written = _write_one_series(target, field.points, [("hexahedron", field.cells)], times,
                                lambda k: {key: values[k] for key, values in data.items()})
    if pose is not None:
        centre, rotation = pose
        radius = field.radius or 0.0
        if radius > 0:
            unit, triangles = sphere_surface()
            placed = centre[:, None, :] + radius * np.einsum("mj,kij->kmi", unit, rotation)
            cells, body = [("triangle", triangles)], {"body_coordinates": radius * unit}
        else:
            placed = centre[:, None, :]
            cells, body = [("vertex", np.zeros((1, 1), dtype=np.int64))], {}
        first = times[0][0] if times else 0
        sphere_target = target.with_name(f"{target.stem}_sphere{target.suffix}")
        written += _write_one_series(sphere_target, placed[first], cells, times,
                                     lambda k: {"displacement": placed[k] - placed[first], **body})
    return written
