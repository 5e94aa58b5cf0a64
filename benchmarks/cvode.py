"""SUNDIALS CVODE (through scikit-sundae, the optional ``bench`` extra) on the hand-written rhs of Case 1
(benchmarks/sphere_reference.py): the baseline the issue's speed target is measured against.

CVODE's BDF runs with two linear solvers: GMRES (SPGMR) without a preconditioner, whose Jacobian-vector
products are CVODE's own difference quotients of the rhs, and the sparse direct SuperLU_MT (the only sparse
direct solver scikit-sundae wraps; KLU is not in it), given the coloured forward-difference Jacobian of the
hand-written rhs built here (``ContactJacobian``). The pure helpers (``typical_sizes``, ``column_groups``) need
neither scikit-sundae nor a compiled model.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps

# The typical size of each block of Case 1's states, rounded to a physical figure from the first second of a
# RosenbrockW run at rtol 1e-4 (per state the largest value over time; then across the block the largest, the
# 90th percentile and the median): block nodes move at up to 0.54 m/s, 90 % of them below 0.062 m/s (median
# 0.012); their displacements reach 4.6 mm, 90 % below 0.4 mm (median 0.05 mm); the sphere lands at
# 0.78 m/s and spins at most at 0.026 rad/s; a lane's gap is the distance to the sphere (up to 94 mm, and
# what matters is the last mm before contact); its Maxwell and stick stretches reach 0.38 and 0.53 mm; the
# sphere's centre moves within a 0.1 m scene. rtol times these is each state's atol (benchmarks/cvode.py).
SCALES = {"velocity": 0.1,  # m/s: a block node (its momentum's size: the node's lumped mass times this)
          "displacement": 1e-3,  # m: a block node
          "ball_velocity": 0.5,  # m/s (the sphere's momentum: its mass times this)
          "spin": 0.1,  # rad/s (the sphere's angular momentum: its moment of inertia times this)
          "gap": 1e-3,  # m: a lane's gap
          "maxwell": 1e-4,  # m: a lane's Maxwell stretch
          "stick": 1e-4,  # m: a lane's stick stretch
          "position": 0.02,  # m: the sphere's centre (its radius)
          "orientation": 1.0}  # the unit quaternion

BALL_BLOCKS = ("ball.linear.p", "ball.angular.p", "ball.position.x", "ball.orientation.x")


def unavailable() -> str | None:
    """Why CVODE cannot run here (None when it can): scikit-sundae is the optional extra ``bench``."""
    try:
        import sksundae.cvode  # noqa: F401
    except ImportError as exc:
        return f"scikit-sundae is not installed (pip install -e '.[bench]'): {exc}"
    return None


def typical_sizes(slices: dict[str, slice], node_mass: np.ndarray, ball_mass: float, ball_inertia: float,
                  scales: dict[str, float] = SCALES) -> np.ndarray:
    """Each state's typical size in Case 1's state layout (``slices``: block name -> slice of the state
    vector, as HandWrittenScene.slices): a block node's momentum is its mass times a typical velocity, its
    displacement a typical displacement, and so on (``SCALES``). rtol times this is the state's atol."""
    n = max(s.stop for s in slices.values())
    size = np.full(n, np.nan)
    size[slices["block.inertia.p"]] = np.asarray(node_mass) * scales["velocity"]
    size[slices["block.stiffness.q"]] = scales["displacement"]
    size[slices["ball.linear.p"]] = ball_mass * scales["ball_velocity"]
    size[slices["ball.angular.p"]] = ball_inertia * scales["spin"]
    size[slices["contact.gap.q"]] = scales["gap"]
    size[slices["contact.relaxation_spring.q"]] = scales["maxwell"]
    size[slices["contact.stick.q"]] = scales["stick"]
    size[slices["ball.position.x"]] = scales["position"]
    size[slices["ball.orientation.x"]] = scales["orientation"]
    if np.isnan(size).any():
        raise ValueError("the layout has states outside Case 1's blocks")
    return size


def column_groups(pattern: sps.spmatrix, ignore_rows=()) -> list[np.ndarray]:
    """A greedy colouring of the columns of ``pattern``: no two columns of a group have an entry in the same
    row, rows in ``ignore_rows`` not counted (columns are taken densest first). A forward difference of the
    whole group then gives each of its columns' entries in the other rows at one rhs call."""
    csc = sps.csc_matrix(pattern, dtype=bool)
    csc.sum_duplicates()
    skip = np.zeros(csc.shape[0], dtype=bool)
    skip[np.asarray(ignore_rows, dtype=int)] = True
    columns = [csc.indices[csc.indptr[j]:csc.indptr[j + 1]] for j in range(csc.shape[1])]
    columns = [rows[~skip[rows]] for rows in columns]
    order = sorted(range(csc.shape[1]), key=lambda j: -columns[j].size)
    occupied: list[np.ndarray] = []  # per group: which rows its columns hit
    members: list[list[int]] = []
    for j in order:
        rows = columns[j]
        for k, taken in enumerate(occupied):
            if not taken[rows].any():
                taken[rows] = True
                members[k].append(j)
                break
        else:
            taken = np.zeros(csc.shape[0], dtype=bool)
            taken[rows] = True
            occupied.append(taken)
            members.append([j])
    return [np.array(sorted(m), dtype=int) for m in members]


class ContactJacobian:
    """The forward-difference Jacobian of Case 1's hand-written rhs over a known sparsity, in the column-major
    (CSC) order scikit-sundae's sparse solver fills.

    The sphere's rows are dense over the contact lanes' states, which a plain colouring would pay for with one
    rhs call per lane state (about 2000). But a lane whose gap is negative exerts no force: its states enter
    the sphere's rows with exact zeros. So the columns are coloured with the sphere's rows left out, and at
    each call the states of the lanes in contact (gap > 0, or crossing 0 under its increment) are placed one
    per group, so each group's change in the sphere's rows belongs to one column; the sphere's own 13 columns
    are differenced alone. Increments: sqrt(eps) times the larger of the state's size and its typical size."""

    def __init__(self, rhs, pattern: sps.spmatrix, slices: dict[str, slice], dofs: np.ndarray,
                 typical: np.ndarray):
        n = pattern.shape[0]
        csc = sps.csc_matrix(pattern, dtype=float)
        csc = (csc + sps.identity(n, format="csc")).tocsc()  # the diagonal, for I - gamma J
        csc.sum_duplicates()
        csc.sort_indices()
        self.sparsity = sps.csc_matrix((np.ones(csc.nnz), csc.indices, csc.indptr), shape=(n, n))
        self.rhs, self.typical, self.n = rhs, np.asarray(typical, float), n
        self.indptr, self.indices = csc.indptr, csc.indices
        ball = np.concatenate([np.arange(n)[slices[b]] for b in BALL_BLOCKS])
        self.is_ball_row = np.zeros(n, dtype=bool)
        self.is_ball_row[ball] = True
        self.ball_columns = ball
        # each lane's own states: its node's displacements and momenta, its gap, Maxwell and stick stretches
        lanes = dofs.shape[0]
        lane_of = np.full(n, -1)
        p0, q0 = slices["block.inertia.p"].start, slices["block.stiffness.q"].start
        for lane in range(lanes):
            lane_of[p0 + dofs[lane]] = lane
            lane_of[q0 + dofs[lane]] = lane
            lane_of[slices["contact.gap.q"].start + lane] = lane
            lane_of[slices["contact.relaxation_spring.q"].start + lane] = lane
            lane_of[slices["contact.stick.q"].start + lane + lanes * np.arange(3)] = lane
        self.lane_of, self.gap = lane_of, slices["contact.gap.q"]
        # the sphere's rows may depend on the sphere's and the lanes' states only
        ball_rows_cols = sps.csr_matrix(csc)[ball].indices
        stray = np.setdiff1d(ball_rows_cols[lane_of[ball_rows_cols] < 0], ball)
        if stray.size:
            raise ValueError(f"the sphere's rows depend on states of no lane: {stray[:5]}")
        others = np.setdiff1d(np.arange(n), ball)
        groups = column_groups(csc[:, others], ignore_rows=ball)
        self.groups = [others[g] for g in groups]
        self.occupied = np.zeros((len(self.groups), n), dtype=bool)  # rows each group hits, sphere rows aside
        for k, g in enumerate(self.groups):
            for j in g:
                rows = self.column_rows(j)
                self.occupied[k, rows[~self.is_ball_row[rows]]] = True
        # the CSC positions of each group's entries, and which of them lie in the sphere's rows
        self.positions = [np.concatenate([np.arange(self.indptr[j], self.indptr[j + 1]) for j in g])
                          for g in self.groups]
        self.position_columns = [np.repeat(g, np.diff(self.indptr)[g]) for g in self.groups]
        self.calls = 0  # rhs calls made by the Jacobian
        self.evaluations = 0

    def column_rows(self, j: int) -> np.ndarray:
        return self.indices[self.indptr[j]:self.indptr[j + 1]]

    def __call__(self, t, y, f0, data) -> None:
        """Fill ``data`` (the CSC values) with the Jacobian at (t, y); f0 = rhs(t, y)."""
        self.evaluations += 1
        y = np.array(y, dtype=float)
        f0 = np.asarray(f0)
        inc = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(y), self.typical)
        inc = (y + inc) - y  # the increment as represented
        gaps = y[self.gap]
        active = np.flatnonzero(gaps + inc[self.gap] > 0)
        moving = np.flatnonzero(np.isin(self.lane_of, active))  # the lanes in contact: their own states
        # place each column of a lane in contact in a group whose other columns share no row with it (the
        # sphere's rows aside) and that holds no other such column
        occupied = self.occupied.copy()
        holder = np.full(len(self.groups), -1)
        extra: list[tuple[int, np.ndarray]] = []  # (column, rows hit) of groups beyond the colouring
        placed = []
        for j in moving:
            rows = self.column_rows(j)
            rows = rows[~self.is_ball_row[rows]]
            free = np.flatnonzero((holder < 0) & ~occupied[:, rows].any(axis=1))
            if free.size:
                k = int(free[0])
                holder[k] = j
                occupied[k, rows] = True
                placed.append((j, k))
            else:
                extra.append((j, len(self.groups) + len(extra)))
        moved = np.zeros(self.n, dtype=bool)
        moved[moving] = True
        column_group = dict(placed + [(j, k) for j, k in extra])
        differences = {}
        for k, g in enumerate(self.groups):
            stay = g[~moved[g]]
            members = stay if holder[k] < 0 else np.append(stay, holder[k])
            differences[k] = self._difference(t, y, f0, members, inc)
            pos, cols = self.positions[k], self.position_columns[k]
            rows = self.indices[pos]
            values = differences[k][rows] / inc[cols]
            values[self.is_ball_row[rows]] = 0.0  # a lane out of contact: exact zeros in the sphere's rows
            data[pos] = values
        for j, k in extra:
            differences[k] = self._difference(t, y, f0, np.array([j]), inc)
        for j in np.concatenate([moving, self.ball_columns]):
            if j in column_group:
                diff = differences[column_group[j]]
            else:  # the sphere's own columns: alone
                diff = self._difference(t, y, f0, np.array([j]), inc)
            span = slice(self.indptr[j], self.indptr[j + 1])
            data[span] = diff[self.indices[span]] / inc[j]

    def _difference(self, t, y, f0, columns, inc) -> np.ndarray:
        shifted = y.copy()
        shifted[columns] += inc[columns]
        self.calls += 1
        return self.rhs(t, shifted) - f0


@dataclass
class Variant:
    label: str
    linsolver: str  # "gmres" or "sparse"
    max_order: int
    rtol: float
    atol: str  # "per state" or "scalar"


def run(variant: Variant, rhs, x0, t_eval, *, typical: np.ndarray, scalar_atol: float, budget: float,
        jacobian: ContactJacobian | None = None) -> dict:
    """One CVODE run of ``rhs`` over ``t_eval``, costed in CPU seconds of this process and stopped when it
    exceeds ``budget`` of them. Counts every rhs call (CVODE's own, its Krylov difference quotients and the
    Jacobian's)."""
    from sksundae.cvode import CVODE

    from .work_precision import _OverBudget

    started = time.process_time()
    calls, latest = [0], [0.0]

    def f(t, y, yp):
        calls[0] += 1
        latest[0] = t
        if time.process_time() - started > budget:
            raise _OverBudget
        yp[:] = rhs(t, y)
    options = {"method": "BDF", "max_order": variant.max_order, "rtol": variant.rtol,
               "atol": variant.rtol * typical if variant.atol == "per state" else scalar_atol,
               "max_num_steps": 10 ** 7}
    if variant.linsolver == "gmres":
        options.update(linsolver="gmres", krylov_dim=30)
    else:
        before = jacobian.calls

        def jac(t, y, yp, data):
            if time.process_time() - started > budget:
                raise _OverBudget
            jacobian(t, y, yp, data)
        options.update(linsolver="sparse", sparsity=jacobian.sparsity, jacfn=jac)
    row = {"side": "hand-written rhs, CVODE", "method": variant.label, "rtol": variant.rtol,
           "atol": variant.atol, "nfev": 0, "njev": 0}
    try:
        with warnings.catch_warnings():  # that a given jacfn replaces scikit-sundae's own difference Jacobian
            warnings.filterwarnings("ignore", "Custom sparse Jacobian", UserWarning)
            solver = CVODE(f, **options)
        sol = solver.solve(t_eval, x0)
    except _OverBudget:
        row.update(status=f"over budget ({budget:.0f} s) at t = {latest[0]:.3g} s", y=None)
    else:
        ok = sol.success and sol.t.size == t_eval.size
        row.update(status="ok" if ok else f"failed at t = {sol.t[-1]:.3g} s: {sol.message}",
                   y=sol.y.T if ok else None, njev=int(sol.njev))
    row["cpu"] = time.process_time() - started
    row["nfev"] = calls[0] + (jacobian.calls - before if variant.linsolver == "sparse" else 0)
    return row
