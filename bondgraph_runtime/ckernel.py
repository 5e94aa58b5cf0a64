"""A generated module's rhs computed by its C kernel: a shared library built by ``codegen/pykernel.py`` from
the same equations, loaded with ctypes. It computes real states only: a complex state (the complex-step
Jacobian) or a call that collects lane terms goes to the module's own rhs, so both give the same numbers to
round-off and every other method of the model is unchanged."""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile

import numpy

ABI = 2  # 2: the solvers' _advance (many steps a call)


class KernelError(Exception):
    """The library does not fit the model (another model's, another interface version)."""


def _load(library) -> ctypes.CDLL:
    """Load ``library`` (a path, or the bytes of one) from a private copy: what runs is the very bytes read
    here (a file swapped after a check is not loaded), and a library rebuilt at the same path is loaded
    afresh (the dynamic loader hands out a library it has loaded once by its path)."""
    data = library if isinstance(library, (bytes, bytearray)) else open(library, "rb").read()
    fd, private = tempfile.mkstemp(prefix="bondgraph-kernel-", suffix=".dll" if sys.platform == "win32" else ".so")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        return ctypes.CDLL(private)
    finally:
        if sys.platform != "win32":  # Windows keeps a loaded library's file; elsewhere it can go at once
            os.unlink(private)


class CompiledRhs:
    """``rhs(t, x)`` of ``model`` by the library at ``path``; the model's own rhs for what it does not do."""

    def __init__(self, library, model):
        path = library if isinstance(library, (str, os.PathLike)) else "the compiled rhs"
        lib = _load(library)
        try:
            if lib.bondgraph_kernel_abi() != ABI:
                raise KernelError(f"'{path}' is a compiled rhs of another interface version")
        except AttributeError:
            raise KernelError(f"'{path}' is not a compiled rhs of bondgraph") from None
        sizes = (ctypes.c_long * 3)()
        lib.bondgraph_kernel_sizes(sizes)
        n, n_scalar, n_lane = sizes
        values = list(model._p)
        scalars = [float(v) for v in values if numpy.ndim(v) == 0]
        self._lanes = [numpy.ascontiguousarray(v, dtype=float) for v in values if numpy.ndim(v) > 0]
        if (n, n_scalar, n_lane) != (len(model.x0), len(scalars), len(self._lanes)):
            raise KernelError(f"'{path}' is the compiled rhs of another model ({n} states, {n_scalar} + {n_lane} "
                              f"parameters; this one has {len(model.x0)}, {len(scalars)} + {len(self._lanes)})")
        lib.bondgraph_kernel_new.restype = ctypes.c_void_p
        lib.bondgraph_kernel_free.argtypes = [ctypes.c_void_p]
        lib.bondgraph_kernel_bind.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.bondgraph_kernel_rhs.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
        lib.bondgraph_kernel_rhs.restype = None
        handle = lib.bondgraph_kernel_new()
        if not handle:
            raise MemoryError("the compiled rhs could not allocate its model")
        self._lib, self._handle, self._n = lib, handle, n
        self._scalars = numpy.array(scalars if scalars else [0.0], dtype=float)
        self._pointers = (ctypes.c_void_p * max(n_lane, 1))(*[a.ctypes.data for a in self._lanes])
        lib.bondgraph_kernel_bind(handle, self._scalars.ctypes.data, ctypes.addressof(self._pointers))
        self._call = lib.bondgraph_kernel_rhs
        self.python_rhs = model.rhs
        try:  # a library without it (built before it existed) samples outputs in Python
            lib.bondgraph_kernel_n_outputs.restype = ctypes.c_long
            self._n_outputs = int(lib.bondgraph_kernel_n_outputs())
            lib.bondgraph_kernel_outputs.argtypes = [ctypes.c_void_p, ctypes.c_long] + [ctypes.c_void_p] * 3
            lib.bondgraph_kernel_outputs.restype = None
        except AttributeError:
            self._n_outputs = -1

    def native_solver(self, method):
        """The OdeSolver that takes ``method``'s steps in this library ("RK45": scipy's, "RKC": rkc.py's), or
        None when it has none for that method (simulate then steps in Python)."""
        from .native import NativeRK45, NativeRKC

        return {"RK45": NativeRK45, "RKC": NativeRKC}.get(method)

    def sampled_outputs(self, model, t, y, names, chunk=256):
        """The outputs ``names`` of ``model`` at the samples (t[k], y[:, k]), computed by the kernel, laid out
        as simulate's sampled_outputs lays out the module's own (fields time-first, the rest time-last); None
        when the kernel cannot (then the module's outputs do it). The module's outputs at the first sample give
        each output's shape and type; the kernel computes every sample, ``chunk`` samples per call."""
        if self._n_outputs <= 0 or not names or not t.size or numpy.iscomplexobj(y):
            return None
        first = model.outputs(t[0], y[:, 0], None)
        layout, offset = {}, 0
        for key in model.output_names:
            shape = numpy.shape(first[key])
            layout[key] = (offset, shape, numpy.asarray(first[key]).dtype)
            offset += int(numpy.prod(shape, dtype=int))
        if offset != self._n_outputs:
            return None
        m = t.size
        times = numpy.ascontiguousarray(t, dtype=float)
        values = numpy.empty((m, offset))
        for start in range(0, m, chunk):
            stop = min(start + chunk, m)
            states = numpy.ascontiguousarray(y[:, start:stop].T, dtype=float)
            self._lib.bondgraph_kernel_outputs(self._handle, stop - start, times[start:].ctypes.data,
                                               states.ctypes.data, values[start:].ctypes.data)
        outputs = {}
        for key in names:
            start, shape, dtype = layout[key]
            size = int(numpy.prod(shape, dtype=int))
            stacked = values[:, start:start + size].reshape((m,) + shape).astype(dtype, copy=False)
            outputs[key] = stacked if key in model.lane_outputs else stacked.T
        return outputs

    def __call__(self, t, x, *args, **kwargs):
        if args or kwargs or numpy.iscomplexobj(x):
            return self.python_rhs(t, x, *args, **kwargs)
        x = numpy.ascontiguousarray(x, dtype=float)
        dx = numpy.empty(self._n)
        self._call(self._handle, float(t), x.ctypes.data, dx.ctypes.data)
        return dx

    def __del__(self):
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.bondgraph_kernel_free(handle)


def use_compiled_rhs(model, library) -> CompiledRhs:
    """Make ``model.rhs`` the C kernel's in ``library`` (its path, or its bytes): ``simulate`` and every
    integrator then call it; returns it. ``model.rhs = model.rhs.python_rhs`` goes back."""
    compiled = CompiledRhs(library, model)
    model.rhs = compiled
    return compiled
