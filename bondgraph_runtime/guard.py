"""Model.rhs as the integrators call it inside simulate(): failed evaluations become rejected steps, and a
failure names the state, element and time at fault."""

import inspect

import numpy

from .errors import SimulationError


def describe_state(model, row):
    """'name' (element E, kind K) of state number ``row`` of ``model``, for messages."""
    names = model.state_names
    for element, letter, offset, size in model.state_layout:
        if offset <= row < offset + size:
            kind = model.elements.get(element)
            return f"'{names[row]}' (element '{element}'{', ' + kind if kind else ''})"
    return f"'{names[row]}'"


def rhs_location(exc, code):
    """Which element's lines of rhs raised ``exc``: the generated rhs is grouped by element (a '# element
    (kind)' comment before each group, a '# d<state>/dt (element)' comment after each derivative), so the
    line number of rhs's frame in the traceback names it. Read only when an evaluation failed."""
    tb, lineno = exc.__traceback__, None
    while tb is not None:
        if tb.tb_frame.f_code is code:
            lineno = tb.tb_lineno
        tb = tb.tb_next
    if lineno is None:
        return "rhs"
    try:
        lines, first = inspect.getsourcelines(code)
    except (OSError, TypeError):
        return f"rhs line {lineno}"
    index = lineno - first
    if not 0 <= index < len(lines):
        return f"rhs line {lineno}"
    text = lines[index]
    if text.lstrip().startswith("_dx[") and "  # " in text:
        return "the derivative " + text.rsplit("  # ", 1)[1].strip()
    for k in range(index - 1, 0, -1):
        stripped = lines[k].strip()
        if stripped.startswith("# "):
            return "element " + stripped[2:]
    return f"rhs line {lineno}"


def describe_failure(exc, code, t):
    """'element E (K) raised ValueError (math domain error) at t = ...': one failed evaluation of rhs."""
    return f"{rhs_location(exc, code)} raised {type(exc).__name__} ({exc}) at t = {t:.6g}"


class RhsGuard:
    """A math error in a line of rhs (a domain error, a division by zero, an overflow: rhs returns NaN and
    keeps the error, see CompiledModel._failed_evaluation) or a non-finite derivative is a failed evaluation: after the first (strict) evaluation it returns NaN, which every
    integrator treats as a rejected step; the last failure since the last accepted step is kept for the
    message should the run fail. The hot path costs one sum and one finiteness test per call."""

    def __init__(self, model):
        self.model = model
        self.rhs = model.rhs
        self.code = type(model).rhs.__code__
        self.strict = True
        self.failure = None

    def __call__(self, t, x):
        strict, self.strict = self.strict, False  # the first evaluation (at x0) may not fail
        try:
            dx = self.rhs(t, x)
        except (ArithmeticError, ValueError) as exc:  # a module of runtime 1.1, or a wrapped rhs
            return self._failed(describe_failure(exc, self.code, t), x, strict)
        if numpy.isfinite(dx.sum()):
            return dx
        error = getattr(self.model, "_rhs_error", None)  # the math error rhs turned into NaN (runtime 1.2)
        if error is not None and error[2] is x:  # of this very call, not of a probe before it
            self.model._rhs_error = None
            return self._failed(describe_failure(error[0], self.code, error[1]), x, strict)
        bad = ~numpy.isfinite(dx)
        if not bad.any():  # the sum overflowed, the entries are fine
            return dx
        row = int(numpy.argmax(bad))
        if not numpy.isfinite(x).all():
            return self._failed(f"rhs was evaluated at a non-finite state at t = {t:.6g}", x, strict)
        return self._failed(f"the derivative of state {describe_state(self.model, row)} is {dx[row]} at "
                            f"t = {t:.6g}{self._first_bad_signal(t, x)}", x, strict)

    def _first_bad_signal(self, t, x):
        """The first effort or flow, in the order rhs computes them, that is not finite (the culprit)."""
        try:
            with numpy.errstate(all="ignore"):
                values = self.model.signals(t, x)
        except Exception:
            return ""
        for key, value in values.items():
            try:
                finite = bool(numpy.all(numpy.isfinite(value)))
            except TypeError:
                continue
            if not finite:
                return f" (first non-finite signal: {key})"
        return ""

    def _failed(self, message, x, strict):
        if strict:
            raise SimulationError(message)
        if self.failure is None or numpy.isfinite(x).all():  # a stage after a failed one is no news
            self.failure = message
        return numpy.full(x.shape, numpy.nan)

    def diagnose(self, t, x):
        """The suffix for a failure raised outside rhs (e.g. by the Jacobian): what rhs says at (t, x)."""
        if self.failure is None:
            self.strict = False
            self(t, x)
        return self.suffix()

    def limiting(self, t, x, rtol, atol):
        """For a run whose step size collapsed with every value finite (a solution leaving for infinity in
        finite time, a singularity): the state that limits the step, i.e. the largest |dx/dt| against its
        error scale, with its value."""
        try:
            dx = numpy.abs(self.rhs(t, x))
        except Exception:
            return ""
        with numpy.errstate(all="ignore"):
            rate = dx / (atol + rtol * numpy.abs(x))
        rate[~numpy.isfinite(rate)] = numpy.inf
        if not rate.size:
            return ""
        row = int(numpy.argmax(rate))
        return (f"; the step is limited by state {describe_state(self.model, row)} = {x[row]:.6g}, "
                f"d/dt = {dx[row]:.6g} at t = {t:.6g} (blowing up, or a singularity there)")

    def suffix(self):
        """'; last failed evaluation: ...' when an evaluation failed since the last accepted step."""
        return f"; last failed evaluation: {self.failure}" if self.failure else ""
