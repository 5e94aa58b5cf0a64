"""An animation of an FEM run: the sphere bouncing and rolling on the deformed block, the block's faces
coloured by the contact force on their nodes (matplotlib; GIF through Pillow, MP4 through ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .language.errors import BondGraphError
from .meshdata import FemField
from .vtk import write_atomically

#: Faces of a hex8 cell in VTK node order (local node indices), each listed once.
HEX_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])


class AnimationError(BondGraphError):
    """The animation cannot be written (unknown format, no ffmpeg for MP4)."""


def check_target(path: Path) -> None:
    """Refuse, before a run, a target this machine cannot write."""
    from matplotlib import animation

    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise AnimationError(f"'{path}' must end in .gif or .mp4")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise AnimationError(f"writing '{path}' needs ffmpeg on PATH, which is not there; write a .gif instead")


def boundary_faces(cells: np.ndarray) -> np.ndarray:
    """The quadrilateral faces (n, 4) of a hex mesh that belong to one cell only: its outer surface."""
    faces = cells[:, HEX_FACES].reshape(-1, 4)
    keys = np.sort(faces, axis=1)
    _, index, counts = np.unique(keys, axis=0, return_index=True, return_counts=True)
    return faces[np.sort(index[counts == 1])]


def _frames(n_samples: int, limit: int) -> np.ndarray:
    """At most ``limit`` sample indices, evenly spread, first and last included."""
    if n_samples <= limit:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, limit).round().astype(int))


def _scene(field: FemField, result, frames: np.ndarray):
    """The figure and its ``draw(k)`` for sample k: the block's outer faces, coloured by the contact force on
    their nodes, the sphere translucent (so the contact patch under it shows through), axes in mm, and the
    colour bar in its own axes beside the plot (clear of the z ticks)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, MaxNLocator
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if not len(result.t):
        raise AnimationError("the run has no samples to animate")
    displacement = field.displacement(result)
    force_name = next(iter(field.nodal_outputs), None)
    force = (np.linalg.norm(field.nodal(result, force_name), axis=-1) if force_name in result.outputs
             else np.zeros((len(result.t), field.n_nodes)))
    faces = boundary_faces(field.cells)
    pose = field.sphere_pose(result)
    radius = field.radius or 0.0
    peak = float(force[frames].max())
    vmax = peak if peak > 0 else 1.0  # a readable scale when nothing touches
    cmap = plt.get_cmap("inferno_r")
    norm = matplotlib.colors.Normalize(0.0, vmax)

    fig = plt.figure(figsize=(7.6, 4.2))
    ax = fig.add_axes((0.0, 0.04, 0.84, 0.96), projection="3d", computed_zorder=False)
    bar = fig.add_axes((0.87, 0.2, 0.022, 0.6))
    lo, hi = field.points.min(axis=0), field.points.max(axis=0)
    if pose is not None:
        top = max(hi[2], float(pose[0][:, 2].max()) + radius)
        lo = np.minimum(lo, pose[0].min(axis=0) - radius)
        hi = np.maximum(hi, pose[0].max(axis=0) + radius)
        hi[2] = top
    span = hi - lo
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), cax=bar,
                 label="contact force on node (N)" if peak > 0 else "contact force (none in this run)")
    u, v = np.mgrid[0:2 * np.pi:20j, 0:np.pi:10j]
    unit = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    in_mm = FuncFormatter(lambda value, _: f"{value * 1e3:g}")

    def draw(k: int):
        ax.clear()
        points = field.points + displacement[k]
        face_force = force[k][faces].mean(axis=1)
        colours = np.where(face_force[:, None] > 0, cmap(norm(face_force)), matplotlib.colors.to_rgba("tan"))
        ax.add_collection3d(Poly3DCollection(points[faces], facecolors=colours, edgecolors="saddlebrown",
                                             linewidths=0.3))
        if pose is not None:
            centre, rotation = pose[0][k], pose[1][k]
            if radius > 0:  # translucent, with its meridians: the contact patch under it stays in view
                surface = centre + radius * unit @ rotation.T
                ax.plot_surface(surface[..., 0], surface[..., 1], surface[..., 2], color="lightsteelblue",
                                edgecolor="steelblue", linewidth=0.25, alpha=0.3)
            else:
                ax.scatter(*centre, color="steelblue", s=30)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(span / span.max()), zoom=1.15)
        ax.view_init(elev=32, azim=-65)  # high enough to see the contact patch beside the sphere
        for axis, name, bins in ((ax.xaxis, "x", 4), (ax.yaxis, "y", 2), (ax.zaxis, "z", 3)):
            axis.set_major_locator(MaxNLocator(nbins=bins, steps=[1, 2, 5, 10]))
            axis.set_major_formatter(in_mm)
            axis.set_label_text(f"{name} (mm)", fontsize=7)
        ax.tick_params(labelsize=7, pad=0)
        ax.set_title(f"t = {result.t[k]:.4f} s", fontsize=10, y=0.93)
        return []

    return fig, draw


def snapshot(path: Path, field: FemField, result, when: float) -> Path:
    """One frame of the animation, the sample nearest to time ``when``, as a picture (PNG, SVG, PDF ...)
    written atomically; returns the path."""
    import io

    import matplotlib.pyplot as plt

    from .language.files import atomic_write

    k = int(np.argmin(np.abs(np.asarray(result.t) - when))) if len(result.t) else 0
    fig, draw = _scene(field, result, np.arange(len(result.t)))  # the colour scale of the whole run
    try:
        draw(k)
        buffer = io.BytesIO()
        fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=120)
    finally:
        plt.close(fig)
    atomic_write(path, buffer.getvalue())
    return path


def animate(path: Path, field: FemField, result, *, max_frames: int = 120, fps: int = 20) -> Path:
    """Write the animation to ``path`` (.gif or .mp4) atomically and return it."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    check_target(path)
    if not len(result.t):
        raise AnimationError("the run has no samples to animate")
    frames = _frames(len(result.t), max_frames)
    fig, draw = _scene(field, result, frames)
    movie = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    writer = animation.PillowWriter(fps=fps) if path.suffix.lower() == ".gif" else animation.FFMpegWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        write_atomically(path, lambda name: movie.save(name, writer=writer))
    finally:
        plt.close(fig)
    return path
