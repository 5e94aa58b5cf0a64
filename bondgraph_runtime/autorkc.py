"""AutoRKC: RKC, handing over to RosenbrockW where implicit steps cost less (numpy and scipy only).

Why: an FEM block's elastic modes are damped oscillations (eigenvalues near -4.6e3 +- 1.3e4 i 1/s on the
35x4x3 block), outside RKC's narrow stability strip along the real axis for steps above about 0.2 ms.
Through impacts and bounces such steps are what accuracy needs anyway, and RKC's few rhs calls a step beat
an implicit method's solves and factorizations; at rest they are not needed, and RKC keeps paying five rhs
calls every 0.2 ms for a state that hardly moves, where RosenbrockW takes steps of a tenth of a second.

The switch follows Petzold's LSODA ("Automatic selection of methods for solving stiff and nonstiff systems
of ordinary differential equations", SIAM J. Sci. Stat. Comput. 4, 1983): run the cheap explicit method
and compare what each method pays per unit of simulated time, switching with a margin. Here RosenbrockW's
side is tried, not predicted: a probe is one RosenbrockW step of the size at which it would pay (a fresh
factorization included), and a rejected probe step ends the probe. Every decision is made from work counts
(rhs calls; a solve, a factorization and a Jacobian priced in rhs calls) at fixed numbers of steps, so a
run's steps do not depend on the machine's speed. The first check probes. After a failed probe RKC spends
PROBE_BACKOFF times the probe's cost before the next one, after a hand-back PROBE_BACKOFF times a Jacobian and
a factorization, so probes cost a bounded share of a run.

``max_step`` bounds RKC's steps only: it is the explicit method's guard against the oscillatory modes'
stability limit, and stepping past that limit is what the RosenbrockW stretches are for. RosenbrockW holds
IMPLICIT_TOLERANCE times RKC's rtol and atol (its long steps, unbounded by max_step, may run from a free
flight into an impact), the same norm. With a compiled rhs RKC steps in C (native.py), many steps a call.
"""

import collections

import numpy
from scipy.integrate import OdeSolver

from .rkc import RKC
from .rosenbrock import RosenbrockW

#: The work of a RosenbrockW step in rhs calls of a compiled contact scene (measured on the sphere scenes'
#: C kernels: docs/benchmarks/choices.md): a solve with a factorization, a factorization, a Jacobian.
SOLVE_COST, LU_COST, JACOBIAN_COST = 5.0, 250.0, 350.0
# an attempt of ROS34PW2: three rhs calls (stage one is the last slope) and four solves; an accepted one also
# takes the next step's first slope, which the probe's price leaves out
_ATTEMPT = 3 + 4 * SOLVE_COST
CHECK_EVERY = 100  # accepted RKC steps between decisions
PROBE_GAIN = 1.5  # a probe's step pays, fresh factorization included, at RKC's pace / PROBE_GAIN
PROBE_BACKOFF = 10.0  # after a failed probe, RKC spends this many times its cost before the next one
WINDOW = 8  # RosenbrockW steps over which its pace is judged; it hands back when that exceeds RKC's
#: RosenbrockW's rtol and atol as a share of RKC's: a long implicit step from a free flight into an impact
#: costs more accuracy than RKC's bounded ones at the same tolerance (docs/benchmarks/choices.md)
IMPLICIT_TOLERANCE = 0.3
_COUNTERS = ("nfev", "njev", "nlu", "n_rejected", "n_spectral", "nfev_spectral")  # summed over the solvers


class AutoRKC(OdeSolver):
    """RKC with automatic switching to RosenbrockW; an ``OdeSolver`` for ``scipy.integrate.solve_ivp``.

    ``jac``: RosenbrockW's Jacobian; or ``jac_factory``, a function of no arguments that returns it, called at
    the first probe (a run that never probes never builds it). ``kernel``: a compiled rhs
    (ckernel.CompiledRhs), whose native RKC then takes the explicit steps. ``max_step`` bounds RKC's steps.
    Counters: RKC's and RosenbrockW's summed (``nfev``, ``njev``, ``nlu``, ``n_rejected``, ``n_spectral``,
    ``nfev_spectral``, ``most_stages``); ``n_switches``, ``n_probes`` (failed ones included) and
    ``t_implicit``, the simulated time RosenbrockW stepped.
    """

    def __init__(self, fun, t0, y0, t_bound, max_step=numpy.inf, rtol=1e-3, atol=1e-6, jac=None,
                 jac_factory=None, first_step=None, vectorized=False, norm="max", kernel=None, **extraneous):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        if self.direction < 0:
            raise ValueError("AutoRKC integrates forward in time only")
        if jac is None and jac_factory is None:
            raise ValueError("AutoRKC needs the Jacobian (jac= or jac_factory=) for its RosenbrockW stretches")
        self._raw_fun = fun
        self.jacobian, self._jac_factory = jac, jac_factory
        self._options = {"rtol": rtol, "atol": atol, "norm": norm}
        self._max_step = max_step
        native = kernel.native_solver("RKC") if kernel is not None else None
        self._explicit = (native, {"kernel": kernel}) if native is not None else (RKC, {})
        self._retired = collections.Counter()
        self.n_switches = self.n_probes = 0
        self.t_implicit = 0.0
        self._last_implicit = None  # the last RosenbrockW, whose linear system's structure the next reuses
        self._pace = None  # RKC's rhs calls per unit time over its last CHECK_EVERY steps
        self._allowance = 0.0  # RKC's rhs calls still to spend before the next probe
        self._pending = None  # "implicit" or "explicit": a switch decided after a step, made before the next
        self._paused = None  # RKC during a probe
        self._explicit_step = first_step  # where RKC starts (again)
        self._start_explicit()
        self._sync()

    # ------------------------------------------------------------------ the two methods
    def _start_explicit(self):
        cls, extra = self._explicit
        first_step = None if self._explicit_step is None else min(self._explicit_step, self.t_bound - self.t)
        self._current = cls(self._raw_fun, self.t, self.y, self.t_bound, first_step=first_step,
                            max_step=self._max_step, **self._options, **extra)
        self._mode = "explicit"
        self._until_check = CHECK_EVERY
        self._window_start = (self.t, self._current.nfev)

    def _start_implicit(self):
        if self.jacobian is None:
            self.jacobian = self._jac_factory()
        paying = PROBE_GAIN * (_ATTEMPT + LU_COST) / self._pace  # the step at which one step pays
        tighter = {"rtol": IMPLICIT_TOLERANCE * self._options["rtol"],
                   "atol": IMPLICIT_TOLERANCE * numpy.asarray(self._options["atol"])}
        solver = RosenbrockW(self._raw_fun, self.t, self.y, self.t_bound, jac=self.jacobian,
                             first_step=min(paying, self.t_bound - self.t), like=self._last_implicit,
                             **{**self._options, **tighter})
        solver.give_up = 1  # the probe: that one step, or back to RKC
        self.n_probes += 1
        self._current, self._mode, self._last_implicit = solver, "implicit", solver
        self._costs = collections.deque(maxlen=WINDOW)  # (h, work) of the last accepted steps
        self._work_before = self._work(solver)

    @staticmethod
    def _work(solver):
        """A RosenbrockW's work so far in rhs calls (its Jacobians' own calls are in JACOBIAN_COST)."""
        attempts = solver.n_accepted + solver.n_rejected
        return solver.nfev + 4 * SOLVE_COST * attempts + LU_COST * solver.nlu + JACOBIAN_COST * solver.njev

    def _switch(self):
        """Make the switch decided after the last step, from the current state. RKC waits out a probe: a failed
        one hands back to it as it was."""
        target, self._pending = self._pending, None
        if target == "explicit" and self._paused is not None:  # the probe failed
            self._retire(self._current)
            self._current, self._mode, self._paused = self._paused, "explicit", None
            return
        if target == "implicit":
            self._paused = self._current
            self._start_implicit()
            return
        self._retire(self._current)
        self.n_switches += 1
        self._start_explicit()

    def _retire(self, solver):
        """Add a solver's counters to the retired ones."""
        for key in _COUNTERS:
            self._retired[key] += int(getattr(solver, key, 0))
        self._retired["most_stages"] = max(self._retired["most_stages"], int(getattr(solver, "most_stages", 0)))

    def _sync(self):
        """Take the current solver's state and counters."""
        solver = self._current
        self.t, self.y = solver.t, solver.y
        if getattr(solver, "t_old", None) is not None:  # a solver just started keeps the last step's start
            self.t_old = solver.t_old
        if solver.status == "finished":
            self.status = "finished"
        live = [solver] if self._paused is None else [solver, self._paused]
        for key in _COUNTERS:
            setattr(self, key, self._retired[key] + sum(int(getattr(s, key, 0)) for s in live))
        self.most_stages = max([self._retired["most_stages"]] + [int(getattr(s, "most_stages", 0)) for s in live])

    # ------------------------------------------------------------------ decisions
    def _explicit_steps(self, taken):
        """After ``taken`` accepted RKC steps; every CHECK_EVERY steps, RKC's pace, and whether to probe."""
        self._explicit_step = self.t - self.t_old
        self._until_check -= taken
        if self._until_check > 0:
            return
        t0, calls0 = self._window_start
        calls = self._current.nfev
        self._pace = (calls - calls0) / (self.t - t0)
        self._allowance -= calls - calls0
        self._until_check = CHECK_EVERY
        self._window_start = (self.t, calls)
        if self._allowance <= 0.0 and self.status == "running":
            self._pending = "implicit"

    def _implicit_step(self):
        """After an accepted RosenbrockW step: back to RKC once RosenbrockW's pace over its last WINDOW steps
        (at least three) exceeds RKC's."""
        solver = self._current
        if self._paused is not None:  # the probe passed: RosenbrockW takes over
            solver.give_up = None
            self._retire(self._paused)
            self._paused = None
            self.n_switches += 1
        work = self._work(solver)
        self._costs.append((self.t - self.t_old, work - self._work_before))
        self._work_before = work
        self.t_implicit += self.t - self.t_old
        if self.status == "running" and len(self._costs) >= 3:
            pace = sum(w for _, w in self._costs) / sum(h for h, _ in self._costs)
            if pace > self._pace:
                self._allowance = PROBE_BACKOFF * (JACOBIAN_COST + LU_COST)
                self._pending = "explicit"

    def _one_step(self):
        """One step of the current solver: (accepted, message). A probe that fails (its step rejected, or any
        other failure) is not a failure of the run: the state stays, and the paused RKC goes on at once."""
        message = self._current.step()
        if self._current.status == "failed" and self._paused is not None:
            self._allowance = PROBE_BACKOFF * self._work(self._current)
            self._pending = "explicit"
            self._switch()
            self._sync()
            return False, None
        self._sync()
        if self._current.status == "failed":
            self.status = "failed"
            return False, message
        if self._mode == "explicit":
            self._explicit_steps(1)
        else:
            self._implicit_step()
        return True, None

    # ------------------------------------------------------------------ OdeSolver
    def _step_impl(self):
        while True:
            if self._pending is not None:
                self._switch()
            accepted, message = self._one_step()
            if accepted or message is not None:
                return accepted, message

    def advance(self, max_steps, t_eval=None, record=True):
        """As native.py's ``advance``: up to ``max_steps`` steps, ended early at t_bound, at a switch, and
        (with ``t_eval``) at the step that passes its last sample. RKC's stretches go to its own ``advance``
        in C, each call ending at the next decision."""
        if self.status != "running":
            raise RuntimeError(f"AutoRKC is {self.status}: it cannot advance")
        if self._pending is not None:
            self._switch()
            self._sync()
        if self._mode == "explicit" and hasattr(self._current, "advance"):
            times, states, taken, message = self._current.advance(min(max_steps, self._until_check), t_eval,
                                                                   record)
            self._sync()
            if message is not None:
                self.status = "failed"
            elif taken:
                self._explicit_steps(taken)
            return times, states, taken, message
        times, states, taken, index = [], [], 0, 0
        message = None
        # steps in Python: at most CHECK_EVERY a call, so that simulate's progress and time_limit see them
        # (its batches are sized by the pace of the C stretches)
        while taken < min(max_steps, CHECK_EVERY) and self._pending is None and self.status == "running":
            accepted, message = self._one_step()
            if not accepted:
                break
            taken += 1
            if t_eval is not None:
                stop = int(numpy.searchsorted(t_eval, self.t, side="right"))
                if stop > index:
                    times.append(t_eval[index:stop])
                    states.append(self._current.dense_output()(t_eval[index:stop]))
                    index = stop
                if index >= t_eval.size:
                    break
            elif record:
                times.append(numpy.array([self.t]))
                states.append(self.y.copy()[:, None])
        if not times:
            return numpy.zeros(0), numpy.zeros((self.n, 0)), taken, message
        return numpy.concatenate(times), numpy.hstack(states), taken, message

    def _dense_output_impl(self):
        return self._current.dense_output()
