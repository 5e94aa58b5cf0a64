"""State events of a switched bond graph: find where a guard becomes true inside a step, from the step's dense
output (as solve_ivp does: a root of the guard between t_old and t), apply the event's jump there, and keep
the record (times, names, the energy each jump took out of the stored energy)."""

import numpy
import scipy.optimize

from .errors import SimulationError

_XTOL = 4 * numpy.finfo(float).eps  # the located time is exact to round-off (relative)
_INSIDE = 3  # points inside each step where the guards are also read (dense output)
_ZENO = 1024 * numpy.finfo(float).eps  # an event firing again within this (relative) time: they accumulate


class EventLog:
    """The model's events (``model.events``: (name, element) pairs, ``model.event_guards(t, x)``: each guard
    as a number >= 0 where it holds, ``model.event_jump(k, t, x)``: the state after event k) during one run."""

    def __init__(self, model, t0, x0):
        self.model = model
        self.names = [name for name, _ in model.events]
        self.elements = [element for _, element in model.events]
        self.times, self.fired, self.dissipated = [], [], []
        self.last = self._guards(t0, x0)
        self.together = []  # the guards that rose at the instant of the event just located

    def _guards(self, t, x):
        return numpy.asarray(self.model.event_guards(t, x), dtype=float)

    def locate(self, t_old, t, y, dense):
        """(time, event index) of the first guard that becomes true in the step [t_old, t] (false at its
        start, true at its end or at one of a few points inside, so a guard true only in a window shorter than
        the step is seen too), or None; the step's end becomes the start of the next otherwise. A guard
        already true at the step's start (left so by a jump) fires only once it has been false again."""
        now = self._guards(t, y)
        inside = [t_old + (t - t_old) * j / (_INSIDE + 1) for j in range(1, _INSIDE + 1)]
        times = [t_old] + inside + [t]
        values = [self.last] + [self._guards(s, dense(s)) for s in inside] + [now]
        hits = []
        tol = _XTOL * max(abs(t_old), abs(t))
        for k in range(now.size):
            rise = next((j for j in range(1, len(times)) if values[j - 1][k] < 0 <= values[j][k]), None)
            if rise is None:
                continue
            lo, hi = times[rise - 1], times[rise]

            def guard(s, k=k):
                return self._guards(s, dense(s))[k]
            root = lo if guard(lo) >= 0 else scipy.optimize.brentq(guard, lo, hi, xtol=tol, rtol=_XTOL)
            hits.append((root, int(k)))
        if not hits:
            self.last = now
            return None
        self.together = [k for root, k in hits if root <= min(hits)[0] + 2 * tol]  # all rising at that instant
        return min(hits)

    def jump(self, k, t, x):
        """The state after event k at (t, x), recorded with the stored energy the jump removed."""
        for time, fired in zip(reversed(self.times), reversed(self.fired)):
            if fired == k:
                if t - time <= _ZENO * max(1.0, abs(t)):
                    raise SimulationError(
                        f"event '{self.names[k]}' ({self.elements[k]}) fires again at t = {t:.15g} with no time "
                        f"passed: its events accumulate (a Zeno point; the mode after it is not modelled yet), "
                        f"{len(self.times)} events so far")
                break
        after = numpy.asarray(self.model.event_jump(k, t, x), dtype=float)
        self.times.append(float(t))
        self.fired.append(k)
        self.dissipated.append(self.model.energy(x, t) - self.model.energy(after, t))
        self.last = self._guards(t, after)
        for other in self.together:  # rose at this instant too: it fires next, at once, if it still holds
            if other != k:
                self.last[other] = -numpy.inf
        self.together = []
        return after

    def record(self):
        """{"t": times, "name": event names, "element": their elements, "dissipated": joules removed by each jump}."""
        return {"t": numpy.array(self.times), "name": [self.names[k] for k in self.fired],
                "element": [self.elements[k] for k in self.fired], "dissipated": numpy.array(self.dissipated)}
