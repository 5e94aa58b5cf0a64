"""Integrators run in C on a module's compiled rhs (bondgraph_runtime/ckernel.py), without a Python call per
stage. ``NativeRK45`` is scipy's RK45 step for step (codegen/templates/bg_rk45.c): the same initial step, error
norm, step control and dense output, so the same steps and numbers to round-off. ``NativeRKC`` is rkc.py's RKC
step for step (bg_rkc.c). simulate takes them for "RK45" and "RKC" whenever the model's rhs is compiled."""

from __future__ import annotations

import ctypes

import numpy
from scipy.integrate import DenseOutput, OdeSolver

from .rkc import RKC_NO_RADIUS, rkc_settings

_TOO_SMALL = "Required step size is less than spacing between numbers."
_POINTER, _DOUBLE = ctypes.c_void_p, ctypes.c_double
_NEW_ARGUMENTS = [_POINTER, _DOUBLE, _POINTER, _DOUBLE, _DOUBLE, _POINTER, _DOUBLE, _DOUBLE]


class _NativeSolver(OdeSolver):
    """An OdeSolver (as simulate drives scipy's) whose steps are taken in C by ``kernel`` (a CompiledRhs)
    through its functions bondgraph_<prefix>_new, _step, _get, _dense, _advance and _free."""

    prefix = ""
    extra_arguments: list = []  # bondgraph_<prefix>_new's arguments after the common ones
    n_info = 6  # t, t_old, rhs calls, steps, rejected steps, next step size; then the solver's own

    def __init__(self, fun, t0, y0, t_bound, *, kernel, rtol=1e-3, atol=1e-6, max_step=numpy.inf, first_step=None,
                 extra=(), **extraneous):
        fun(t0, numpy.asarray(y0, dtype=float))  # simulate's guard: its strict first call names a failing x0
        self._guard = fun
        super().__init__(fun, t0, y0, t_bound, vectorized=False, support_complex=False)
        if self.direction < 0:
            raise ValueError(f"{type(self).__name__} integrates forward in time only")
        lib = kernel._lib
        self._functions = {}
        for name, restype, argtypes in (
                ("new", _POINTER, _NEW_ARGUMENTS + self.extra_arguments),
                ("step", ctypes.c_int, [_POINTER]),
                ("get", None, [_POINTER, _POINTER, _POINTER]),
                ("dense", ctypes.c_int, [_POINTER, ctypes.c_int, _POINTER, _POINTER]),
                ("advance", ctypes.c_int, [_POINTER, ctypes.c_long, ctypes.c_long, _POINTER, _POINTER, _POINTER,
                                           _POINTER]),
                ("free", None, [_POINTER])):
            function = getattr(lib, f"bondgraph_{self.prefix}_{name}")
            function.restype, function.argtypes = restype, argtypes
            self._functions[name] = function
        self._kernel = kernel
        self._atol = numpy.ascontiguousarray(numpy.broadcast_to(numpy.asarray(atol, dtype=float), (self.n,)))
        y0 = numpy.ascontiguousarray(self.y, dtype=float)
        self._solver = self._functions["new"](kernel._handle, float(t0), y0.ctypes.data, float(t_bound),
                                              float(rtol), self._atol.ctypes.data, float(max_step),
                                              0.0 if first_step is None else float(first_step), *extra)
        if not self._solver:
            raise MemoryError(f"{type(self).__name__} could not allocate its arrays")
        self._free = self._functions["free"]
        self._info = numpy.zeros(self.n_info)
        self.y = numpy.empty(self.n)
        self.n_rejected = 0
        self._pull()

    def _pull(self):
        self._functions["get"](self._solver, self._info.ctypes.data, self.y.ctypes.data)
        self.t = float(self._info[0])
        self.nfev = int(self._info[2])
        self.n_rejected = int(self._info[4])
        self._steps = int(self._info[3])

    def _failure(self, code):
        """What a non-zero return of bondgraph_<prefix>_step means."""
        return _TOO_SMALL if code == 1 else f"failed (code {code})"

    def _step_impl(self):
        code = self._functions["step"](self._solver)
        if code != 0:
            self._steps = -1  # the C solver's scratch overwrote the last step: its dense output is gone
            self._guard(self.t, self.y)  # the guard keeps what fails there, for simulate's message
            return False, self._failure(code)
        self.y = numpy.empty(self.n)  # a fresh array: simulate keeps each step's state
        self._pull()
        return True, None

    def advance(self, max_steps, t_eval=None, record=True):
        """Up to ``max_steps`` steps in one call into C, ended early at t_bound: with ``t_eval`` (samples still
        to come, sorted; the call ends with the step that passes the last), those samples and their states
        (n, k); without, each step's end and its state, as step() one at a time gives them (nothing when not
        ``record``). Returns (times, states, steps taken, message): message is None or why the solver failed
        (then its status is "failed"). The last step's dense output stays valid."""
        if self.status != "running":
            raise RuntimeError(f"{type(self).__name__} is {self.status}: it cannot advance")
        times = None if t_eval is None else numpy.ascontiguousarray(t_eval, dtype=float)
        rows = times.size if times is not None else (int(max_steps) if record else 0)
        t_out = numpy.empty(rows) if times is None and record else None
        out = numpy.empty((rows, self.n)) if times is not None or record else None
        counts = (ctypes.c_long * 2)()
        code = self._functions["advance"](self._solver, int(max_steps), rows,
                                          None if times is None else times.ctypes.data,
                                          None if t_out is None else t_out.ctypes.data,
                                          None if out is None else out.ctypes.data, counts)
        steps, written = counts[0], counts[1]
        self.y = numpy.empty(self.n)  # a fresh array, as _step_impl's
        self._pull()
        self.t_old = float(self._info[1])
        message = None
        if code != 0:
            self._steps = -1
            self._guard(self.t, self.y)
            self.status, message = "failed", self._failure(code)
        elif self.t >= self.t_bound:
            self.status = "finished"
        if out is None:
            return numpy.zeros(0), numpy.zeros((self.n, 0)), steps, message
        states = out[:written].T if written == rows else numpy.array(out[:written].T)  # unused rows: freed
        return (times if times is not None else t_out)[:written], states, steps, message

    def _dense_output_impl(self):
        return _LastStep(self, float(self._info[1]), self.t)

    def __del__(self):
        solver, self._solver = getattr(self, "_solver", None), None
        if solver:
            self._free(solver)


class NativeRK45(_NativeSolver):
    """scipy's RK45 in C (bg_rk45.c)."""

    prefix = "rk45"


class NativeRKC(_NativeSolver):
    """rkc.py's RKC in C (bg_rkc.c), with its counters n_spectral, nfev_spectral, most_stages and
    spectral_radius."""

    prefix = "rkc"
    extra_arguments = [ctypes.c_int]
    n_info = 10

    def __init__(self, fun, t0, y0, t_bound, *, norm="max", rtol=1e-3, atol=1e-6, max_step=numpy.inf,
                 first_step=None, **options):
        rtol, atol, max_step, first_step = rkc_settings(rtol, atol, numpy.size(y0), max_step, first_step, t0,
                                                        t_bound, norm)
        super().__init__(fun, t0, y0, t_bound, extra=(int(norm == "max"),), rtol=rtol, atol=atol,
                         max_step=max_step, first_step=first_step, **options)
        if not numpy.isfinite(self.spectral_radius):
            raise ValueError(RKC_NO_RADIUS.format(t=t0))

    def _failure(self, code):
        return RKC_NO_RADIUS.format(t=self.t) if code == 2 else super()._failure(code)

    def _pull(self):
        super()._pull()
        self.n_spectral, self.nfev_spectral, self.most_stages = (int(v) for v in self._info[6:9])
        self.spectral_radius = float(self._info[9])


class _LastStep(DenseOutput):
    """The interpolant of the step just taken (valid until the solver steps again)."""

    def __init__(self, solver: _NativeSolver, t_old: float, t: float):
        super().__init__(t_old, t)
        self._solver, self._step = solver, solver._steps

    def _call_impl(self, t):
        solver = self._solver
        if solver._steps != self._step:
            raise RuntimeError(f"{type(solver).__name__}'s dense output is the last step's only")
        times = numpy.ascontiguousarray(numpy.atleast_1d(t), dtype=float)
        out = numpy.empty((solver.n, times.size))
        if solver._functions["dense"](solver._solver, times.size, times.ctypes.data, out.ctypes.data):
            raise MemoryError(f"{type(solver).__name__}'s dense output could not allocate")
        return out[:, 0] if numpy.ndim(t) == 0 else out
