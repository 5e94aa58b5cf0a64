"""What a generated module carries about its FEM field, read back for export and animation.

A soft body ``B`` (``bondgraph.fem.add_soft_body``) leaves these tables in the generated module:

    B.nodes   x, y, z of every mesh node (fixed ones included)
    B.cells   n0 .. n7: hex8 connectivity, VTK node order
    B.dofs    node, x, y, z, direction of each entry of the field states B.stiffness.q (displacement)
              and B.inertia.p (momentum), in state order

and a lane output ``O`` over some of its nodes (the scene's ``contact_forces``) names them in a table
``O.nodes`` with one column ``B``. Nothing here imports the compiler: a generated module alone is enough.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .language.errors import BondGraphError

#: Point-data name of a nodal lane output in exports (others keep their output name).
POINT_DATA_NAMES = {"contact_forces": "contact_force"}


class FieldError(BondGraphError):
    """The module has no FEM field (or no usable one) to export."""


@dataclass
class FemField:
    """An FEM field of a generated module: the mesh, where its states are, and the nodal lane outputs."""

    body: str
    points: np.ndarray  # (n_nodes, 3) reference coordinates
    cells: np.ndarray  # (n_cells, 8) hex8 connectivity
    q_rows: np.ndarray  # state index of each field DOF's displacement
    p_rows: np.ndarray  # state index of each field DOF's momentum
    dof_node: np.ndarray
    dof_direction: np.ndarray
    nodal_outputs: dict[str, np.ndarray] = field(default_factory=dict)  # output name -> mesh node per lane
    radius: float | None = None  # the sphere's, when the model has outputs cm and orientation
    model: object = None  # the generated Model (its rhs gives the nodal velocities)

    @property
    def n_nodes(self) -> int:
        return len(self.points)

    def _scatter(self, values: np.ndarray) -> np.ndarray:
        """(n_t, n_field_dofs) -> (n_t, n_nodes, 3), zero at fixed DOFs."""
        out = np.zeros((values.shape[0], self.n_nodes, 3))
        out[:, self.dof_node, self.dof_direction] = values
        return out

    def displacement(self, result) -> np.ndarray:
        """Nodal displacement (n_t, n_nodes, 3): the field's q states."""
        return self._scatter(result.y[self.q_rows].T)

    def velocity(self, result) -> np.ndarray:
        """Nodal velocity (n_t, n_nodes, 3): dq/dt of the field's C states, which is the field's flow whatever
        the mass matrix (lumped or consistent)."""
        rates = np.zeros((len(result.t), len(self.q_rows)))
        for k, t in enumerate(result.t):
            rates[k] = self.model.rhs(t, result.y[:, k])[self.q_rows]
        return self._scatter(rates)

    def nodal(self, result, name: str) -> np.ndarray:
        """A lane output over some nodes spread onto the mesh (n_t, n_nodes, 3), zero elsewhere."""
        values = np.asarray(result.outputs[name])
        out = np.zeros((values.shape[0], self.n_nodes) + values.shape[2:])
        out[:, self.nodal_outputs[name]] = values
        return out

    def point_data(self, result) -> dict[str, np.ndarray]:
        """Every nodal field over time, by export name: displacement, velocity and the nodal lane outputs."""
        data = {"displacement": self.displacement(result), "velocity": self.velocity(result)}
        for name in self.nodal_outputs:
            if name in result.outputs:
                data[POINT_DATA_NAMES.get(name, name)] = self.nodal(result, name)
        return data

    def sphere_pose(self, result) -> tuple[np.ndarray, np.ndarray] | None:
        """(centre (n_t, 3), rotation body-to-world (n_t, 3, 3)) of the sphere, or None without one."""
        if "cm" not in result.outputs or "orientation" not in result.outputs:
            return None
        centre = np.asarray(result.outputs["cm"]).T
        return centre, rotations(np.asarray(result.outputs["orientation"]).T)


def rotations(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of quaternions (n, 4) = (w, x, y, z), normalised as the model does."""
    w, x, y, z = q.T
    n = np.sum(q * q, axis=1)
    R = np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])
    return np.moveaxis(R, -1, 0) / n[:, None, None]


def field_body(table_names, model_name: str, recompile_hint: bool = True) -> str:
    """The one soft body whose <body>.nodes/.cells/.dofs tables are among ``table_names`` (a generated
    module's TABLES, or a built graph's tables: checked before a compile); FieldError if none or several."""
    tables = set(table_names)
    bodies = sorted(name[: -len(".cells")] for name in tables
                    if name.endswith(".cells") and f"{name[:-len('.cells')]}.nodes" in tables
                    and f"{name[:-len('.cells')]}.dofs" in tables)
    if not bodies:
        hint = "; a module compiled before they existed needs a recompile" if recompile_hint else ""
        raise FieldError(f"model '{model_name}' has no FEM field (no <body>.nodes/.cells/.dofs tables{hint})")
    if len(bodies) > 1:
        raise FieldError(f"several FEM fields ({', '.join(bodies)}); export supports one")
    return bodies[0]


def field_of(module, model, recompile_hint: bool = True) -> FemField:
    """The FEM field of a generated ``module`` (with its bound ``model``); FieldError if it has none
    (``recompile_hint``: say that an old module may need a recompile; not for one just compiled)."""
    tables = getattr(module, "TABLES", {})
    body = field_body(tables, module.__name__.removeprefix("_bondgraph_generated_"), recompile_hint)
    nodes, cells, dofs = (model.table(f"{body}.{part}") for part in ("nodes", "cells", "dofs"))
    layout = {(element, letter): (offset, size) for element, letter, offset, size in module.STATE_LAYOUT}
    rows = {}
    for key in ((f"{body}.stiffness", "q"), (f"{body}.inertia", "p")):
        if key not in layout:
            raise FieldError(f"field '{body}' has no state {key[0]}.{key[1]}")
        offset, size = layout[key]
        if size != len(dofs["node"]):
            raise FieldError(f"state {key[0]}.{key[1]} has {size} entries but '{body}.dofs' has {len(dofs['node'])}")
        rows[key[1]] = np.arange(offset, offset + size)
    nodal = {}
    for name in getattr(module, "LANE_OUTPUTS", []):
        table = f"{name}.nodes"
        if table in tables and body in tables[table]:
            nodal[name] = np.asarray(model.table(table)[body], dtype=np.int64)
    radius = model.parameters.get("radius")
    return FemField(body=body, points=np.column_stack([nodes["x"], nodes["y"], nodes["z"]]).astype(float),
                    cells=np.column_stack([cells[f"n{i}"] for i in range(len(cells))]).astype(np.int64),
                    q_rows=rows["q"], p_rows=rows["p"], dof_node=np.asarray(dofs["node"], dtype=np.int64),
                    dof_direction=np.asarray(dofs["direction"], dtype=np.int64), nodal_outputs=nodal,
                    radius=None if radius is None else float(radius), model=model)
