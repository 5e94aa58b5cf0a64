"""The module of a switched bond graph: one set of methods per mode (``_rhs_<k>``, ``_energy_<k>``,
``_signals_<k>``, ``_power_<k>``, ``_outputs_<k>``, ``_guards_<k>``, ``_enter_<k>``), the mode read from the
switch states in x. Each switch is two events (turning on, turning off); the guard of the one that cannot
happen in the current mode is -1. A jump flips the switch, enters the new mode and, while a guard of the new
mode already holds, flips that switch too (each at most once per event). The graph's own events
(``user_events``, ``_user_guards``, ``_user_jump``) follow the switches' and hold in every mode: their jump is
projected onto the current mode's constraints, and may flip switches the same way."""

import numpy

from .guard import describe_failure
from .model import CompiledModel

_NOT_NOW = -1.0  # the margin of a switch event that cannot happen in the current mode


class SwitchedModel(CompiledModel):
    """A CompiledModel whose methods dispatch on the mode of the state they are given."""

    switches = ()  # (junction, offset of its state in x)
    mode_names = ()  # mode k: switch j is on where bit j of k is set
    initial_mode = 0
    user_events = ()  # the graph's own events, (name, element)

    def mode(self, x):
        """The index of the mode that the switch states of x select."""
        return sum(1 << k for k, (_, offset) in enumerate(self.switches) if numpy.real(x[offset]) > 0.5)

    def _in_mode(self, what, mode):
        return getattr(self, f"_{what}_{mode}")

    @property
    def events(self):
        return [(f"{junction} {turn}", junction) for junction, _ in self.switches
                for turn in ("on", "off")] + list(self.user_events)

    @property
    def x0(self):
        """The initial state in the initial mode, its constraints met, and any switch whose guard holds at t = 0
        flipped (each at most once)."""
        return self.consistent(0.0, self._x0.copy(), self.initial_mode)

    def consistent(self, t, x, mode=None):
        """x in ``mode`` (default: the one its switch states select), its constraints met; a switch whose
        guard holds there (a margin >= 0) flips, each at most once. simulate applies it to a given x0."""
        return self._settle(self.mode(x) if mode is None else mode, t, x, set(), lambda m: m >= 0)

    def rhs(self, t, x):
        """dx/dt at time t and state x in its mode (all NaN where a law fails: a rejected step)."""
        return self._in_mode("rhs", self.mode(x))(t, x)

    def energy(self, x, t=0.0):
        """Total stored energy H(x) in joules."""
        return self._in_mode("energy", self.mode(x))(x, t)

    def signals(self, t, x):
        """Every named effort and flow of the mode's causal assignments at (t, x), and the mode's name."""
        mode = self.mode(x)
        return {**self._in_mode("signals", mode)(t, x), "mode": self.mode_names[mode]}

    def power(self, t, x):
        """{"in": power delivered by sources, "dissipated": power into R elements}, in watts."""
        return self._in_mode("power", self.mode(x))(t, x)

    def outputs(self, t, x, names=None):
        """Named outputs of the model at (t, x), in the mode x is in."""
        return self._in_mode("outputs", self.mode(x))(t, x, names)

    def event_guards(self, t, x):
        """Per switch, the margins of turning on and of turning off (the impossible one is -1)."""
        mode = self.mode(x)
        margins = self._in_mode("guards", mode)(t, x)
        out = numpy.full(2 * len(self.switches), _NOT_NOW)
        for k in range(len(self.switches)):
            out[2 * k + (mode >> k & 1)] = margins[k]
        if self.user_events:
            out = numpy.concatenate([out, self._user_guards(t, x)])
        return out

    def event_jump(self, event, t, x):
        """The state after switch event ``event`` at (t, x): the new mode entered (its constraints met), and
        any switch whose guard already holds there flipped as well."""
        if event >= 2 * len(self.switches):  # one of the graph's own events: its jump, kept in the mode
            x = self._user_jump(event - 2 * len(self.switches), t, x)
            return self._settle(self.mode(x), t, x, set(), lambda m: m > 0)
        k = event // 2
        return self._settle(self.mode(x) ^ (1 << k), t, x, {k}, lambda m: m > 0)

    def _settle(self, mode, t, x, flipped, holds):
        """Enter ``mode``; while the guard of a switch not in ``flipped`` holds there, flip it and enter again.
        A guard that rises at this very instant but is not clearly positive yet is left to the event log,
        which fires it next (EventLog.jump)."""
        while True:
            x = self._in_mode("enter", mode)(t, x)
            margins = self._in_mode("guards", mode)(t, x)
            more = [k for k in range(len(self.switches)) if k not in flipped and holds(margins[k])]
            if not more:
                return x
            flipped.add(more[0])
            mode ^= 1 << more[0]

    def evaluation_failure(self):
        """The last failed evaluation of rhs in one line, naming the element, or None."""
        if self._rhs_error is None:
            return None
        (error, t, x), self._rhs_error = self._rhs_error, None
        return describe_failure(error, self._in_mode("rhs", self.mode(x)).__func__.__code__, t)
