"""scipy's RK45, step for step, run in C on a module's compiled rhs (bondgraph_runtime/ckernel.py): the same
initial step, error norm, step control and dense output as scipy.integrate.RK45, so the same steps and the same
numbers to round-off, without a Python call per stage. simulate(method="RK45") takes it whenever the model's
rhs is compiled."""

from __future__ import annotations

import ctypes

import numpy
from scipy.integrate import DenseOutput, OdeSolver

_INFO = 6
_TOO_SMALL = "Required step size is less than spacing between numbers."


class NativeRK45(OdeSolver):
    """An OdeSolver (as simulate drives scipy's) whose steps are taken in C by ``kernel`` (a CompiledRhs)."""

    def __init__(self, fun, t0, y0, t_bound, *, kernel, rtol=1e-3, atol=1e-6, max_step=numpy.inf, first_step=None,
                 **extraneous):
        fun(t0, numpy.asarray(y0, dtype=float))  # simulate's guard: its strict first call names a failing x0
        self._guard = fun
        super().__init__(fun, t0, y0, t_bound, vectorized=False, support_complex=False)
        if self.direction < 0:
            raise ValueError("NativeRK45 integrates forward in time only")
        lib = kernel._lib
        for name, restype, argtypes in (
                ("bondgraph_rk45_new", ctypes.c_void_p, [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p,
                                                         ctypes.c_double, ctypes.c_double, ctypes.c_void_p,
                                                         ctypes.c_double, ctypes.c_double]),
                ("bondgraph_rk45_step", ctypes.c_int, [ctypes.c_void_p]),
                ("bondgraph_rk45_get", None, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]),
                ("bondgraph_rk45_dense", ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                                        ctypes.c_void_p]),
                ("bondgraph_rk45_free", None, [ctypes.c_void_p])):
            function = getattr(lib, name)
            function.restype, function.argtypes = restype, argtypes
        self._lib, self._kernel = lib, kernel
        self._atol = numpy.ascontiguousarray(numpy.broadcast_to(numpy.asarray(atol, dtype=float), (self.n,)))
        y0 = numpy.ascontiguousarray(self.y, dtype=float)
        self._solver = lib.bondgraph_rk45_new(kernel._handle, float(t0), y0.ctypes.data, float(t_bound), float(rtol),
                                              self._atol.ctypes.data, float(max_step),
                                              0.0 if first_step is None else float(first_step))
        if not self._solver:
            raise MemoryError("NativeRK45 could not allocate its arrays")
        self._info = numpy.zeros(_INFO)
        self.y = numpy.empty(self.n)
        self.n_rejected = 0
        self._pull()

    def _pull(self):
        self._lib.bondgraph_rk45_get(self._solver, self._info.ctypes.data, self.y.ctypes.data)
        self.t = float(self._info[0])
        self.nfev = int(self._info[2])
        self.n_rejected = int(self._info[4])
        self._steps = int(self._info[3])

    def _step_impl(self):
        if self._lib.bondgraph_rk45_step(self._solver) != 0:
            self._guard(self.t, self.y)  # the guard keeps what fails there, for simulate's message
            return False, _TOO_SMALL
        self.y = numpy.empty(self.n)  # a fresh array: simulate keeps each step's state
        self._pull()
        return True, None

    def _dense_output_impl(self):
        return _LastStep(self, float(self._info[1]), self.t)

    def __del__(self):
        solver, self._solver = getattr(self, "_solver", None), None
        if solver:
            self._lib.bondgraph_rk45_free(solver)


class _LastStep(DenseOutput):
    """The quartic interpolant of the step just taken (valid until the solver steps again)."""

    def __init__(self, solver: NativeRK45, t_old: float, t: float):
        super().__init__(t_old, t)
        self._solver, self._step = solver, solver._steps

    def _call_impl(self, t):
        solver = self._solver
        if solver._steps != self._step:
            raise RuntimeError("NativeRK45's dense output is the last step's only")
        times = numpy.ascontiguousarray(numpy.atleast_1d(t), dtype=float)
        out = numpy.empty((solver.n, times.size))
        if solver._lib.bondgraph_rk45_dense(solver._solver, times.size, times.ctypes.data, out.ctypes.data):
            raise MemoryError("NativeRK45's dense output could not allocate")
        return out[:, 0] if numpy.ndim(t) == 0 else out
