"""Matplotlib figures of a sphere-on-block run (the paper's Figs. 4-7 and a contact-force map)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .language.files import atomic_write

MM = 1e3  # the figures show lengths in mm, the scale of the paper's block and of its numbers


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, tight: bool = True) -> Path:
    """Write the figure atomically (a figure interrupted half-way never replaces the previous one)."""
    import io

    if tight:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format=Path(path).suffix.lstrip(".") or "png", dpi=120)
    _pyplot().close(fig)
    atomic_write(Path(path), buffer.getvalue())
    return path


def run_states(path: Path, result, names: list[str], units, title: str) -> Path:
    """``run --plot``: the chosen states against time, one panel each, each in its unit where known
    (``units``: bondgraph.outputs.Units); written atomically."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 1.8 + 1.6 * len(names)), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(result.t, units.show(name, result.state(name)), lw=1.2)
        ax.set_ylabel(units.axis(name))
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(title)
    return _save(fig, path)


def cm_height(result, path: Path, rest_line: float) -> Path:
    """Fig. 4: CM height against time, with the CM height resting on the undeformed block."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(result.t, result.outputs["cm"][2] * MM, lw=1.0, label="CM z")
    ax.axhline(rest_line * MM, color="red", lw=0.8, label="resting on the undeformed block")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("CM height z (mm)")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def cm_xyz(result, path: Path) -> Path:
    """Fig. 6: CM x, y and z against time."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for ax, row, label in zip(axes, result.outputs["cm"], "xyz"):
        ax.plot(result.t, row * MM, lw=1.0)
        ax.set_ylabel(f"CM {label} (mm)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    return _save(fig, path)


def momenta(result, path: Path) -> Path:
    """Fig. 7: x linear momentum and y angular momentum (about the CM) against time."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.8), sharex=True)
    axes[0].plot(result.t, result.outputs["p"][0], lw=1.0)
    axes[0].set_ylabel("p_x (kg m/s)")
    axes[1].plot(result.t, result.outputs["L"][1], lw=1.0)
    axes[1].set_ylabel("L_y (kg m^2/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def contact_force_map(result, path: Path, instants: int = 4) -> Path:
    """Normal force on each top-face node at a few instants of the first impact (the spatiotemporal map)."""
    plt = _pyplot()
    o = result.outputs
    force = -o["contact_forces"][:, :, 2]
    total = force.sum(axis=1)
    touching = np.nonzero(total > 1e-9)[0]
    fig, axes = plt.subplots(1, instants, figsize=(2.9 * instants + 1.2, 2.4), sharey=True,
                             constrained_layout=True)
    if not touching.size:
        for ax in axes:
            ax.set_title("no contact")
        return _save(fig, path)
    gaps = np.nonzero(np.diff(touching) > 1)[0]
    end = touching[gaps[0]] if gaps.size else touching[-1]
    picks = np.linspace(touching[0], end, instants + 2)[1:-1].astype(int)
    nodes = o["contact_nodes"]
    vmax = force[picks].max()
    centre = o["cm"][:, picks[len(picks) // 2]]
    for ax, k in zip(axes, picks):
        image = ax.scatter(nodes[:, 0] * MM, nodes[:, 1] * MM, c=force[k], s=30, cmap="viridis", vmin=0,
                           vmax=vmax)
        ax.set_xlim((centre[0] - 0.035) * MM, (centre[0] + 0.035) * MM)
        ax.set_title(f"t = {result.t[k] * 1e3:.1f} ms, {total[k]:.0f} N")
        ax.set_xlabel("x (mm)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (mm)")
    fig.colorbar(image, ax=list(axes), label="normal force on node (N)")
    return _save(fig, path, tight=False)


def sphere_on_mesh(result, dofs: dict, path: Path, times=(0.0, 1.312), radius: float = 0.02) -> Path:
    """Fig. 5: the sphere on the deformed block at two instants, the marker showing the roll. The axes span
    the block and the whole sphere at both instants (the sphere starts at x = 20 mm, its radius from the
    block's end), in mm, with ticks every 50 mm along the block and every 20 mm across it and up."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    plt = _pyplot()
    rows = [i for i, n in enumerate(result.state_names) if n.startswith("block.stiffness.q")]
    picks = [int(np.argmin(np.abs(result.t - when))) for when in times]
    centres = result.outputs["cm"][:, picks]
    margin = 0.004
    lo = np.minimum([dofs["x"].min(), dofs["y"].min(), 0.0], (centres - radius).min(axis=1)) - margin
    hi = np.maximum([dofs["x"].max(), dofs["y"].max(), dofs["z"].max()], (centres + radius).max(axis=1)) + margin
    lo[2] = 0.0  # the block's fixed bottom face
    span = hi - lo
    in_mm = FuncFormatter(lambda value, _: f"{value * MM:.0f}")
    fig = plt.figure(figsize=(6.0 * len(times), 3.3))
    for panel, k in enumerate(picks):
        ax = fig.add_subplot(1, len(times), panel + 1, projection="3d", computed_zorder=False)
        _draw_top_face(ax, dofs, result.y[rows, k])
        c = result.outputs["cm"][:, k]
        u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
        ax.plot_surface(c[0] + radius * np.cos(u) * np.sin(v), c[1] + radius * np.sin(u) * np.sin(v),
                        c[2] + radius * np.cos(v), color="lightsteelblue", alpha=0.9, linewidth=0, zorder=5)
        marker = result.outputs["marker"][:, k]
        ax.scatter(*marker, color="red", s=40, depthshade=False, zorder=6)
        ax.set_title(f"t = {result.t[k]:.3f} s", y=0.95)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(span), zoom=1.3)  # more would clip the sphere at the axes
        ax.view_init(elev=22, azim=-62)
        for axis, step in ((ax.xaxis, 0.05), (ax.yaxis, 0.02), (ax.zaxis, 0.02)):
            axis.set_major_locator(MultipleLocator(step))
            axis.set_major_formatter(in_mm)
        ax.set_xlabel("x (mm)", labelpad=2)
        ax.set_ylabel("y (mm)", labelpad=-4)
        ax.set_zlabel("z (mm)", labelpad=-2)
        ax.tick_params(labelsize=7, pad=0)
        ax.tick_params(axis="y", pad=-3)
    fig.subplots_adjust(left=0, right=0.98, bottom=0.02, top=0.98, wspace=0.05)
    return _save(fig, path, tight=False)


def _draw_top_face(ax, dofs, q) -> None:
    """Wireframe of the block's deformed top face plus its undeformed outline."""
    x, y, z = dofs["x"], dofs["y"], dofs["z"]
    top = z == z.max()
    keys = np.unique(np.round(np.column_stack([x[top], y[top]]), 9), axis=0)
    xs, ys = np.unique(keys[:, 0]), np.unique(keys[:, 1])
    grid = np.zeros((len(ys), len(xs), 3))
    for axis in range(3):
        sel = top & (dofs["direction"] == axis)
        i = np.searchsorted(xs, np.round(x[sel], 9))
        j = np.searchsorted(ys, np.round(y[sel], 9))
        base = (x, y, z)[axis][sel]
        grid[j, i, axis] = base + q[sel]
    ax.plot_surface(grid[..., 0], grid[..., 1], grid[..., 2], color="burlywood", edgecolor="saddlebrown",
                    linewidth=0.3, alpha=0.9, shade=True)
    front = grid[0]  # the y = min edge of the top face: the block's front side hangs from it
    ax.plot_surface(np.vstack([front[:, 0], front[:, 0]]), np.vstack([front[:, 1], front[:, 1]]),
                    np.vstack([np.zeros(len(front)), front[:, 2]]), color="tan", alpha=0.8, linewidth=0)
    end = grid[:, -1]  # the x = max end
    ax.plot_surface(np.vstack([end[:, 0], end[:, 0]]), np.vstack([end[:, 1], end[:, 1]]),
                    np.vstack([np.zeros(len(end)), end[:, 2]]), color="peru", alpha=0.8, linewidth=0)
