"""What a run puts out: its output paths, checked before any work starts, and the units its numbers are
shown in.

Paths: a long run must not end in a traceback because its ``--out`` is a folder, read-only or has a suffix
nothing can write. :func:`check_file` and :func:`check_folder` only look (they create nothing); the final
write still goes through ``codegen.atomic_write``, whose failure (a race, a full disk) is an
:class:`OutputError` naming the path, and :func:`writing` adds the flag to it.

Units: a generated module computes in SI units but does not say which. :func:`units_of` finds them for the
printed summary and the plots: from the model's ``SCENE["units"]`` if it declares them, else from the table
of the paper's sphere-on-block scenes (:data:`SPHERE_ON_BLOCK`), which applies to a module with the outputs
``bondgraph.scenes.sphere_on_block`` declares. Anything else is shown without a unit.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from .language.errors import OutputError
from .language.names import one_line

#: Picture formats every matplotlib install writes (the Agg, PDF, PS and SVG backends).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


def _name(flag: str, path: Path) -> str:
    return f"{flag} '{path}'" if flag else f"'{path}'"


def _writable_parent(flag: str, path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a folder we may create entries in (atomic writes
    put a temporary file beside the target, and missing folders are created)."""
    parent = path.parent
    while not parent.exists():
        if parent.is_symlink():  # a dangling link: mkdir would fail on it
            raise OutputError(f"{_name(flag, path)}: '{parent}' is a broken symbolic link")
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{_name(flag, path)}: '{parent}' is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{_name(flag, path)}: directory '{parent}' is not writable")


def _read_only(path: Path) -> bool:
    """A file marked read-only (no write bit for anyone) is refused even where the user could replace it
    (its folder is writable, or the user is root): marking a file read-only means "keep it"."""
    mode = path.stat().st_mode
    return not os.access(path, os.W_OK) or not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def check_file(path: str | Path, flag: str, suffixes: Iterable[str] | None = None) -> Path:
    """Refuse, with one line naming ``flag`` and ``path``, a file output that cannot be written: a suffix
    outside ``suffixes`` (compared case-insensitively; None allows any), a folder or other non-file in the
    way, a read-only file, or a parent that is not a writable folder. Returns the path."""
    path = Path(path)
    if suffixes is not None:
        allowed = tuple(s.lower() for s in suffixes)
        if path.suffix.lower() not in allowed:
            got = f"'{path.suffix}'" if path.suffix else "no suffix"
            raise OutputError(f"{_name(flag, path)}: must end in {', '.join(allowed)} (got {got})")
    if path.is_dir():
        raise OutputError(f"{_name(flag, path)} is a directory")
    if path.exists():
        if not path.is_file():
            raise OutputError(f"{_name(flag, path)} exists and is not a regular file")
        if _read_only(path):
            raise OutputError(f"{_name(flag, path)} is read-only")
    elif path.is_symlink():
        raise OutputError(f"{_name(flag, path)} is a broken symbolic link")
    _writable_parent(flag, path)
    return path


def check_folder(path: str | Path, flag: str) -> Path:
    """Refuse a folder output (``--vtk DIR``) that cannot be written: a file in the way, a folder that is not
    writable, or a parent that is not a writable folder. Returns the path."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{_name(flag, path)} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"{_name(flag, path)}: directory is not writable")
        return path
    if path.is_symlink():
        raise OutputError(f"{_name(flag, path)} is a broken symbolic link")
    _writable_parent(flag, path)
    return path


def distinct(outputs: Iterable[tuple[str, str | Path | None]],
             inputs: Iterable[tuple[str, str | Path]] = ()) -> None:
    """Refuse an output that is one of the command's inputs (``run m.py --out m.npz`` would replace the
    module's sidecar) or the output of another flag (they would overwrite each other)."""
    taken = {Path(os.path.abspath(path)): f"is {label}" for label, path in inputs}
    for flag, path in outputs:
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in taken:
            raise OutputError(f"{flag} '{path}' {taken[key]}; choose another path")
        taken[key] = f"is also the output of {flag}"


@contextlib.contextmanager
def writing(flag: str, path: str | Path) -> Iterator[None]:
    """Turn a failed final write into one line naming the flag and the path."""
    try:
        yield
    except OutputError as exc:
        text = str(exc)
        raise OutputError(text if text.startswith(f"{flag} ") else f"{flag}: {text}") from None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        culprit = f" ('{exc.filename}')" if exc.filename and str(exc.filename) != str(path) else ""
        raise OutputError(f"{_name(flag, Path(path))}: cannot write: {reason}{culprit}") from None


# ----------------------------------------------------------------------------------------------- units
@dataclass(frozen=True)
class Unit:
    """A quantity computed in the SI unit ``si`` ("" for a pure number) and shown in ``shown``: the shown
    value is ``scale`` times the computed one (a length in m shown in mm: scale 1e3)."""

    si: str
    shown: str = ""
    scale: float = 1.0

    @property
    def label(self) -> str:
        """The unit the values are shown in ("" for a pure number)."""
        return self.shown or self.si

    def show(self, values):
        """The values in the shown unit."""
        return np.asarray(values, dtype=float) * self.scale

    def axis(self, name: str) -> str:
        """An axis label: ``name (unit)``, or the name alone for a pure number."""
        return f"{name} ({self.label})" if self.label else name


#: The shown units a SCENE may ask for, by the SI unit they show: the factor from SI to them.
CONVERSIONS = {("m", "mm"): 1e3, ("m^2", "mm^2"): 1e6, ("m/s", "mm/s"): 1e3, ("s", "ms"): 1e3}

SECOND = Unit("s")
NUMBER = Unit("")
MM = Unit("m", "mm", 1e3)
MOMENTUM = Unit("kg m/s")
ANGULAR_MOMENTUM = Unit("kg m^2/s")

#: Units of the sphere-on-block scenes (bondgraph/scenes.py; models/sphere_*.py): their outputs, states and
#: parameters (both the run-time ones and the build() arguments). Lengths are shown in mm, the scale of the
#: paper's block and of its numbers. ``k_n`` and ``c_n`` depend on the contact exponent: :func:`units_of`.
SPHERE_ON_BLOCK = {
    # outputs
    "cm": MM, "p": MOMENTUM, "L": ANGULAR_MOMENTUM, "orientation": NUMBER, "marker": MM, "indentation": MM,
    "max_deformation": MM, "contact_count": NUMBER, "contact_area": Unit("m^2", "mm^2", 1e6),
    "contact_forces": Unit("N"),
    # states
    "ball.position.x": MM, "ball.linear.p": MOMENTUM, "ball.angular.p": ANGULAR_MOMENTUM,
    "ball.orientation.x": NUMBER, "block.stiffness.q": MM, "block.inertia.p": MOMENTUM, "contact.gap.q": MM,
    "contact.relaxation_spring.q": MM, "contact.stick.q": MM, "pd.translation.x": MM,
    "pd.rotation.x": Unit("rad"),
    # parameters
    "E": Unit("Pa"), "rho": Unit("kg/m^3"), "nu": NUMBER, "alpha": Unit("1/s"), "beta": SECOND,
    "g_acc": Unit("m/s^2"), "radius": MM, "mass": Unit("kg"), "height": MM, "x0": MM, "k_m": Unit("N/m"),
    "tau_m": SECOND, "mu": NUMBER, "k_t": Unit("N/m"), "c_t": Unit("N s/m"), "eta": Unit("N s/m"),
    "push_force": Unit("N"), "push_start": SECOND, "push_duration": SECOND, "pd_start": SECOND,
    "pd_kp": Unit("N/m"), "pd_kd": Unit("N s/m"), "pd_kp_rot": Unit("N m/rad"),
    "pd_kd_rot": Unit("N m s/rad"), "contact_exponent": NUMBER,
}
#: The outputs that mark a module as a sphere-on-block scene.
SPHERE_ON_BLOCK_OUTPUTS = ("cm", "p", "L", "orientation", "marker", "indentation", "max_deformation",
                           "contact_count", "contact_area", "contact_forces")


class Units:
    """The units of one module's outputs, states and parameters (a state's index is ignored:
    ``ball.position.x[2]`` is in the unit of ``ball.position.x``). Unknown names have none (None)."""

    def __init__(self, table: Mapping[str, Unit] | None = None):
        self.table = dict(table or {})

    def __getitem__(self, name: str) -> Unit | None:
        return self.table.get(name, self.table.get(re.sub(r"\[[0-9, ]*\]$", "", name)))

    def get(self, name: str, default: Unit | None = None) -> Unit | None:
        found = self[name]
        return default if found is None else found

    def axis(self, name: str) -> str:
        """``name (unit)`` for a name with a unit, else the name."""
        unit = self[name]
        return unit.axis(name) if unit else name

    def show(self, name: str, values):
        """The values of ``name`` in its shown unit (as they are if it has none)."""
        unit = self[name]
        return unit.show(values) if unit else np.asarray(values, dtype=float)


def parse_unit(name: str, spec: Any, where: str = "SCENE['units']") -> Unit:
    """A SCENE's unit of ``name``: the SI unit (``"m"``), or the SI unit and the one to show it in
    (``["m", "mm"]``, one of :data:`CONVERSIONS`)."""
    if isinstance(spec, str):
        return Unit(spec)
    if isinstance(spec, (list, tuple)) and len(spec) == 2 and all(isinstance(s, str) for s in spec):
        si, shown = spec
        if si == shown:
            return Unit(si)
        if (si, shown) not in CONVERSIONS:
            known = ", ".join(f"[{a!r}, {b!r}]" for a, b in CONVERSIONS)
            raise OutputError(f"{where} of {name!r}: cannot show {si!r} in {shown!r} (known: {known})")
        return Unit(si, shown, CONVERSIONS[si, shown])
    raise OutputError(f"{where} of {name!r}: expected a unit such as 'm' or ['m', 'mm'], got {spec!r}")


def units_of(module) -> Units:
    """The units of a generated module's names: the sphere-on-block table when the module has those scenes'
    outputs, then its SCENE's own ``"units"`` (``{name: "m" | ["m", "mm"]}``) over it."""
    table: dict[str, Unit] = {}
    outputs = set(getattr(module, "OUTPUT_NAMES", ()))
    if outputs.issuperset(SPHERE_ON_BLOCK_OUTPUTS):
        table.update(SPHERE_ON_BLOCK)
        e = getattr(module, "STRUCTURAL_PARAMETERS", {}).get("contact_exponent")
        if isinstance(e, (int, float)) and not isinstance(e, bool):  # the law k g^e + c g^e dg/dt
            table["k_n"] = Unit("N/m" if e == 1 else f"N/m^{e:g}")
            table["c_n"] = Unit("N s/m" if e == 1 else f"N s/m^{e + 1:g}")
    table.update(scene_units(getattr(module, "SCENE", {})))
    return Units(table)


def scene_units(scene: Mapping[str, Any] | None) -> dict[str, Unit]:
    """The units a SCENE declares (``"units": {name: "m" | ["m", "mm"]}``); a malformed entry is an
    OutputError naming it (``run`` checks them before it compiles)."""
    declared = dict(scene or {}).get("units", {})
    if not isinstance(declared, dict):
        raise OutputError(f"SCENE['units'] must be a dict of name: unit, got {type(declared).__name__}")
    return {str(k): parse_unit(str(k), v) for k, v in declared.items()}


def _number(value: float) -> str:
    """Four significant digits, an integer as one, and never "-0"."""
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    text = f"{value:.4g}"
    return "0" if re.fullmatch(r"-0(\.0*)?", text) else text


def _quantity(name: str, values: np.ndarray, unit: Unit | None) -> str:
    values = unit.show(values) if unit else np.asarray(values, dtype=float)
    # round-off next to the largest component is shown as 0 (a CM at x = 100 mm, y = 20 mm, z = 1e-17 mm)
    biggest = float(np.abs(values).max()) if values.size else 0.0
    values = np.where(np.abs(values) <= 1e-12 * biggest, 0.0, values)
    text = _number(values[0]) if values.size == 1 else "(" + ", ".join(map(_number, values)) + ")"
    return f"{name} = {text}{' ' + unit.label if unit and unit.label else ''}"


def describe_final(result, module, units: Units | None = None, width: int = 100, max_states: int = 8) -> str:
    """A few lines on the end of a run: the model's outputs at the last sample, with units where known (a
    per-lane output of forces as its sum over the lanes; other per-lane outputs are named only: they are in
    ``--out``), or, for a model without outputs, its first ``max_states`` states."""
    units = units if units is not None else units_of(module)
    names = [n for n in getattr(module, "OUTPUT_NAMES", ()) if n in result.outputs]
    lanes = set(getattr(module, "LANE_OUTPUTS", ()))
    t = f"t = {_number(result.t[-1])} s" if len(result.t) else "the end"
    if not names:
        shown = list(zip(result.state_names, result.y[:, -1]))[:max_states]
        items = [_quantity(one_line(n), np.array([v]), units[n]) for n, v in shown]
        more = f" (and {len(result.state_names) - max_states} more)" if len(result.state_names) > max_states else ""
        head = f"final state at {t}{more}: "
    else:
        items, per_lane = [], []
        for name in names:
            value = np.asarray(result.outputs[name], dtype=float)
            unit = units[name]
            if name in lanes:
                last = value[-1]
                if unit is not None and unit.si == "N" and last.ndim <= 2:
                    items.append(_quantity(f"{name} (sum of {last.shape[0]} lanes)", last.sum(axis=0).ravel(), unit))
                else:
                    per_lane.append(name)
            else:
                items.append(_quantity(name, value[..., -1].ravel(), unit))
        if per_lane:
            items.append(f"per lane, in --out: {', '.join(per_lane)}")
        head = f"outputs at {t}: "
    lines, line = [], head
    for k, item in enumerate(items):
        piece = item + (";" if k < len(items) - 1 else "")
        if line.strip() and line != head and len(line) + 1 + len(piece) > width:
            lines.append(line)
            line = "  " + piece
        else:
            line = f"{line}{'' if line == head else ' '}{piece}"
    return "\n".join(lines + [line])
