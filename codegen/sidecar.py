"""The sidecar's arrays, filed by key as the generator writes the module: numeric matrices (and their band
and gather arrays), per-lane parameters, tables, the initial state of a block-level model and the Jacobian's
structure. Keys are identifiers and numbers, never a user's text."""

from __future__ import annotations

import numpy as np

from bondgraph.language.names import literal
from bondgraph.passes import EquationSystem

from .optimize import band_arrays, gather_arrays, matvec_code
from .structure import lane_sum_recipes, lane_term_patterns


class SidecarArrays:
    """The arrays of one module's sidecar, by key (``arrays``; empty: the module has no sidecar)."""

    def __init__(self, system: EquationSystem):
        self.s = system
        self.arrays: dict[str, np.ndarray] = {}

    def matvec_methods(self) -> list[tuple[str, list[str], list[int], list[str]]]:
        """Each matrix's product code, specialised to its structure, with the bands and gathers it files."""
        out = []
        for m in self.s.matrices.values():
            name = m.symbol.name
            lines = matvec_code(name, m.value.tocsr(), self.arrays)
            out.append((name, lines, band_arrays(name, self.arrays), gather_arrays(name, self.arrays)))
        return out

    def matrices(self) -> list[str]:
        """File each numeric matrix as CSR arrays; their identifiers, in order."""
        names = []
        for m in self.s.matrices.values():
            key = m.symbol.name
            mat = m.value.tocsr()
            self.arrays[f"{key}.data"] = mat.data
            self.arrays[f"{key}.indices"] = mat.indices  # scipy's own index dtype: no copy
            self.arrays[f"{key}.indptr"] = mat.indptr
            self.arrays[f"{key}.shape"] = np.asarray(mat.shape, dtype=np.int64)
            names.append(key)
        return names

    def lane_parameters(self) -> dict[str, str]:
        """{parameter name: its sidecar key}; keys are built from identifiers, never from a user's text."""
        keys = {}
        for p in self.s.parameters.values():
            if p.lanes > 1:
                keys[p.name] = f"param.{p.symbol.name}"
                self.arrays[keys[p.name]] = np.asarray(p.value, dtype=float)
        return keys

    def tables(self) -> dict[str, dict[str, str]]:
        """{table name: {column: sidecar key}}; keys are numbered (a table's name is a user's text)."""
        out = {}
        for i, (name, columns) in enumerate(sorted(self.s.tables.items())):
            out[name] = {}
            for j, (col, values) in enumerate(columns.items()):
                out[name][col] = f"table.{i}.{j}"
                self.arrays[out[name][col]] = np.asarray(values)
        return out

    def initial_state(self) -> str | None:
        """x0 as a literal for the module, or None when it is filed (a block-level model's)."""
        x0 = np.concatenate([b.initial for b in self.s.states]) if self.s.states else np.zeros(0)
        if self.s.is_block_level:
            self.arrays["x0"] = x0
            return None
        return literal([float(v) for v in x0])

    def jacobian_structure(self, rows, cols, varying) -> None:
        """Which entries of the Jacobian can be non-zero, and which of them vary."""
        self.arrays["jacobian.rows"], self.arrays["jacobian.cols"] = rows, cols
        self.arrays["jacobian.varying"] = varying

    def lane_terms(self, jac, every: dict) -> list[str]:
        """Record in the sidecar how the structured Jacobian recovers dense scalar rows from lane terms
        (structure.lane_sum_recipes); returns the names of the lane variables rhs hands out for it."""
        terms, recipes, rest_cols = lane_sum_recipes(self.s)
        if not recipes:
            return []
        patterns = lane_term_patterns(self.s, jac, every, terms)
        self.arrays["jacobian.term_sizes"] = np.array([self.s.lanes[t] for t in terms], dtype=np.int64)
        self.arrays["jacobian.term_index"] = np.concatenate(
            [np.full(lane.size, k, dtype=np.int64) for k, (lane, _) in enumerate(patterns)])
        self.arrays["jacobian.term_lane"] = np.concatenate([lane for lane, _ in patterns])
        self.arrays["jacobian.term_col"] = np.concatenate([col for _, col in patterns])
        self.arrays["jacobian.recipe_row"] = np.array([r for r, row in recipes for _ in row], dtype=np.int64)
        self.arrays["jacobian.recipe_term"] = np.array([k for _, row in recipes for k, _ in row], dtype=np.int64)
        self.arrays["jacobian.recipe_weight"] = np.array([w for _, row in recipes for _, w in row], dtype=float)
        self.arrays["jacobian.rest_cols"] = np.array(rest_cols, dtype=np.int64)
        return [t.name for t in terms]
