"""CompiledModel: what every generated ``Model`` shares. A generated module subclasses it with its own
parameters, layout, rhs, jac, energy, signals, power and outputs; binding, the sidecar, the structured
Jacobian and simulate live here."""

import inspect
import math
import os

import numpy
import scipy.sparse
import scipy.sparse.linalg

from .colored import ColoredJacobian, LaneTerms
from .errors import ParameterError, SidecarError, SimulationError
from .guard import describe_failure
from .limits import DENSE_INVERSE_MAX_SIZE
from .sidecar import load_sidecar
from .simulation import simulate

_LANE_TERM_KEYS = ("term_sizes", "term_index", "term_lane", "term_col", "recipe_row", "recipe_term",
                   "recipe_weight", "rest_cols")


def layout_state_names(layout):
    """'<element>.<letter>[i]' for each entry of each state block (large models name their states so)."""
    return [f"{element}.{letter}[{i}]" for element, letter, offset, size in layout for i in range(size)]


class CompiledModel:
    """The compiled model: bind parameters once, then call rhs/jac/energy/power or simulate.

    A subclass sets the class attributes below (the generated module's constants) and calls
    :meth:`_bind` first in its ``__init__``."""

    parameter_defaults = {}  # run-time parameters and their defaults
    lane_parameters = {}  # per-lane parameter -> its sidecar key
    structural_parameters = {}  # build keywords that change the graph: recompile to change them
    elements = {}  # element -> kind
    state_layout = []  # (element, state letter, offset, size)
    fixed_state_names = None  # the state names, when the compiler spelled them out
    table_keys = {}  # table -> {column: sidecar key}
    matrix_names = ()  # the numeric matrices in self._m, in order
    output_names = []  # time-varying outputs in the order outputs() computes them
    lane_outputs = []  # outputs sampled as (n_t, n_lanes[, 3])
    static_outputs = []  # tables returned as outputs, (n_rows, n_columns)
    exact_jacobian = True  # whether jac() exists
    events = ()  # (name, element) of each event; a module with events also has event_guards and event_jump
    _rhs_error = None  # (error, t, x) of the last evaluation of rhs that failed, until read

    def _bind(self, overrides, module_file=None, digest=None):
        """Check ``overrides`` against the parameters and merge them into the defaults; with a sidecar (the
        .npz beside ``module_file`` that must carry ``digest``) read it, its lane parameters included.
        Returns (parameter values, sidecar arrays)."""
        values = dict(self.parameter_defaults)
        known = self.parameter_defaults
        for key, value in overrides.items():
            if key in self.structural_parameters:
                raise ParameterError(f"parameter '{key}' changes the graph; recompile with --set {key}=...")
            if key not in known and key not in self.lane_parameters:
                raise ParameterError(f"unknown parameter '{key}' (known: "
                                     f"{', '.join(sorted(known) + list(self.lane_parameters))})")
            if key in known:
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ParameterError(f"parameter '{key}' = {value!r} is not a number") from None
                if not math.isfinite(value):
                    raise ParameterError(f"parameter '{key}' = {value!r} is not finite")
            values[key] = value
        data = {}
        if module_file is not None:
            data = load_sidecar(os.path.splitext(os.path.abspath(module_file))[0] + ".npz", digest, SidecarError)
            for key, sidecar_key in self.lane_parameters.items():
                default = data[sidecar_key]
                value = numpy.asarray(values.get(key, default), dtype=float)
                if value.shape != default.shape:
                    raise ParameterError(f"parameter '{key}' needs shape {default.shape}, got {value.shape}")
                values[key] = value
        self.parameters = values
        self.state_names = list(self.fixed_state_names or layout_state_names(self.state_layout))
        # a scalar atol times this is each state's absolute tolerance; the module sets each momentum's to its mass
        self.atol_scale = numpy.ones(len(self.state_names))
        self._tables = {name: {col: data[key] for col, key in keys.items()} for name, keys in self.table_keys.items()}
        self._jac_const = None
        self._structure = None
        self._lane_terms = None
        self._inverses = {}  # name -> dense inverse, built by _inverse on first use
        if "jacobian.rows" in data:
            self._structure = (data["jacobian.rows"], data["jacobian.cols"], data["jacobian.varying"])
            if "jacobian.term_sizes" in data:
                self._lane_terms = LaneTerms(*(data[f"jacobian.{key}"] for key in _LANE_TERM_KEYS))
        return values, data

    def _failed_evaluation(self, error, t, x):
        """What rhs returns when one of its lines raised a math error (a law evaluated outside its domain, such
        as the sqrt of a negative level): NaN in every entry, which the integrators reject (the step shrinks),
        where a traceback would end the run. The error is kept for the message: evaluation_failure()."""
        self._rhs_error = (error, t, x)
        return numpy.full(numpy.shape(x), numpy.nan)

    def evaluation_failure(self):
        """The last failed evaluation of rhs in one line ('element E (K) raised ValueError (math domain error)
        at t = ...'), or None if there was none since the last call."""
        if self._rhs_error is None:
            return None
        (error, t, _), self._rhs_error = self._rhs_error, None
        return describe_failure(error, type(self).rhs.__code__, t)

    def table(self, name):
        """A named table as {column: array}; e.g. table("block.dofs") maps field states to mesh nodes."""
        if name not in self._tables:
            raise KeyError(f"no table '{name}' (known: {', '.join(sorted(self._tables)) or 'none'})")
        return dict(self._tables[name])

    @property
    def x0(self):
        """Initial state (a fresh copy on each access)."""
        return self._x0.copy()

    def jacobian_approximation(self):
        """The Jacobian the project's integrators use: where the compiler recorded the Jacobian's structure,
        its constant entries once and its varying ones by coloured differences (ColoredJacobian: a few
        rhs calls instead of the exact program's hundreds); otherwise the exact ``jac``."""
        if self._structure is None:
            return self.jac
        rows, cols, varying = self._structure
        lane_terms = self._lane_terms if hands_out_terms(self.rhs) else None  # a wrapped rhs may not
        return ColoredJacobian(self.rhs, self.jac, rows, cols, varying, 0.0, self.x0, lane_terms=lane_terms)

    def simulate(self, t_end, method="RK45", rtol=1e-6, atol=1e-9, t_eval=None, x0=None, max_step=numpy.inf,
                 first_step=None, progress=None, outputs=None, time_limit=None, scale_atol=True):
        """Integrate from t = 0 to t_end one step at a time: the steps and samples of scipy's solve_ivp, but a
        run can report its progress, and a Ctrl-C or the time limit ends it with what it has computed
        (stats["complete"] False, stats["stopped_at"] the time reached).

        method: a scipy.integrate solver name, a name in METHODS (the project's RKC and RosenbrockW), or an OdeSolver
        subclass; a solver whose constructor takes `jac` gets the exact Jacobian, or jacobian_approximation()
        for those in METHODS. With a compiled rhs, RK45 and RKC step in C (the same steps). progress: None or False (silent), True (a bar on stderr), or a callable
        progress(t, t_end) called after each step. outputs: None (all), or a list of output names (only those
        are computed; [] computes none). time_limit: None, or wall seconds after which the run stops at the
        end of its current step (stats["stopped_by"] "time_limit"; a Ctrl-C gives "interrupt").

        atol: a number is each state's tolerance in its physical unit: scale_atol (the default) multiplies it
        by ``atol_scale``, the mass of each momentum (so a momentum's error is bounded as a velocity's, a
        displacement's as a length); scale_atol=False applies it to the states as they are. A dict
        {element: number, '*': number} gives an element's states their own (e.g. looser block velocities),
        scaled the same way. An array gives every state's own absolute tolerance and is used as it is."""
        return simulate(self, t_end, method=method, rtol=rtol, atol=atol, t_eval=t_eval, x0=x0,
                        max_step=max_step, first_step=first_step, progress=progress, outputs=outputs,
                        time_limit=time_limit, scale_atol=scale_atol)

    def _inverse(self, name, limit=DENSE_INVERSE_MAX_SIZE):
        """Dense inverse of a numeric matrix (an exact Jacobian through a consistent mass), built once."""
        inverses = self._inverses
        if name not in inverses:
            matrix = dict(zip(self.matrix_names, self._m))[name]
            n = matrix.shape[0]
            if n > limit:
                raise SimulationError(f"the exact Jacobian needs the dense inverse of '{name}' ({n} x {n}); "
                                      f"use a lumped mass or an explicit method")
            inverse = scipy.sparse.linalg.splu(matrix.tocsc()).solve(numpy.eye(n))
            inverses[name] = scipy.sparse.csr_matrix(inverse)
        return inverses[name]


def assemble_blocks(constant, blocks, sizes):
    """The sparse Jacobian from its blocks {(i, j): block}: ``blocks`` over the ``constant`` ones; an
    all-empty block row or column gets an explicit zero diagonal block so that bmat knows its size."""
    merged = dict(constant or {})
    merged.update(blocks)
    n = len(sizes)
    grid = [[merged.get((i, j)) for j in range(n)] for i in range(n)]
    for i in range(n):
        if all(block is None for block in grid[i]) or all(grid[k][i] is None for k in range(n)):
            if grid[i][i] is None:
                grid[i][i] = scipy.sparse.csr_matrix((sizes[i], sizes[i]))
    return scipy.sparse.bmat(grid, format="csc")


def hands_out_terms(fun):
    """Whether ``fun`` takes rhs's ``terms`` list (a caller may have wrapped rhs in a function of (t, x))."""
    try:
        parameters = inspect.signature(fun).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "terms" or p.kind == p.VAR_POSITIONAL for p in parameters)
