"""The simulate loop of every generated module: scipy's steps and samples, one step at a time, so that a run
reports progress and a Ctrl-C or a time limit ends it with what it has computed."""

import inspect
import time

import numpy
import scipy.integrate
import scipy.sparse

from .autorkc import AutoRKC
from .errors import SimulationError
from .events import EventLog
from .guard import RhsGuard, describe_state
from .limits import newton_tolerance
from .progress import ProgressBar
from .rkc import RKC
from .rosenbrock import RosenbrockW
from .settings import SettingsError, check_integration_settings

#: Integrators beyond scipy's, for simulate(method=name): name -> scipy.integrate.OdeSolver subclass, built
#: as cls(rhs, t0, x0, t_end, rtol=, atol=, max_step=[, first_step=]) plus jac=jacobian_approximation()
#: (AutoRKC: jac_factory=, called at its first probe) and, on a compiled rhs, AutoRKC's kernel=.
METHODS = {"AutoRKC": AutoRKC, "RKC": RKC, "RosenbrockW": RosenbrockW}
SCIPY_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


class SimulationResult:
    """Result of Model.simulate: t (n_t,), y (n_states, n_t), outputs {name: array}, stats {name: value}, and
    for a model with events, events {"t", "name", "element", "dissipated"} (an event's time appears twice in t:
    the state before its jump, then after)."""

    def __init__(self, t, y, outputs, stats, state_names, events=None):
        self.t = t
        self.y = y
        self.outputs = outputs
        self.stats = stats
        self.state_names = state_names
        self.events = events

    def state(self, name):
        """Trajectory of one state by name."""
        return self.y[self.state_names.index(name)]


def simulate(model, t_end, method="RK45", rtol=1e-6, atol=1e-9, t_eval=None, x0=None, max_step=numpy.inf,
             first_step=None, progress=None, outputs=None, time_limit=None, scale_atol=True):
    """Integrate ``model`` from t = 0 to t_end (see CompiledModel.simulate for the arguments)."""
    n_states = len(model.state_names)
    try:
        settings = check_integration_settings(t_end=t_end, rtol=rtol, atol=atol, max_step=max_step,
                                              n_states=n_states)
    except SettingsError as exc:
        raise SimulationError(str(exc)) from None
    if time_limit is not None and not (time_limit > 0):
        raise SimulationError(f"time_limit must be positive seconds or None, got {time_limit!r}")
    t_end, rtol, atol = settings["t_end"], settings["rtol"], settings["atol"]
    given_atol = atol
    physical = isinstance(atol, (float, dict))  # in each state's unit; an array is each state's own
    if isinstance(atol, dict):
        atol = element_tolerances(model, atol)
    if scale_atol and physical:
        atol = atol * state_scales(model)
    solver_class, name = solver_class_of(method)
    wanted = wanted_outputs(model, outputs)
    state = model.x0 if x0 is None else numpy.array(x0, dtype=float)
    if state.shape != (n_states,) or not numpy.all(numpy.isfinite(state)):
        raise SimulationError(f"x0 must be {n_states} finite numbers, got shape {state.shape}"
                              + ("" if state.shape != (n_states,) else " with non-finite entries"))
    if x0 is not None and hasattr(model, "consistent"):  # a switched model: x0 meets its mode's constraints
        state = model.consistent(0.0, state)
    guard = RhsGuard(model)
    options = {"rtol": rtol, "atol": atol, "max_step": settings["max_step"]}
    native = getattr(getattr(model, "rhs", None), "native_solver", None)  # a compiled rhs (ckernel.py) has it
    in_c = native(name) if native is not None and isinstance(method, str) else None
    if in_c is not None:
        solver_class = in_c  # the same steps in C (RK45: scipy's; RKC: rkc.py's), no Python per stage
    wants = inspect.signature(solver_class).parameters
    if in_c is not None or (native is not None and "kernel" in wants):
        options["kernel"] = model.rhs  # AutoRKC: its RKC stretches step in C
    if first_step is not None:
        options["first_step"] = first_step
    if "jac" in wants:
        if not model.exact_jacobian:
            why = ("a switched model has none yet: use an explicit method" if hasattr(model, "consistent")
                   else "which this module was compiled without")
            raise SimulationError(f"{name} needs the exact Jacobian, {why}")
        # the project's integrators (METHODS) take the structured approximation, scipy's the exact one
        if "jac_factory" in wants:  # built when first needed (AutoRKC: at its first RosenbrockW probe)
            options["jac_factory"] = model.jacobian_approximation
        else:
            options["jac"] = model.jacobian_approximation() if name in METHODS else model.jac
        if name == "LSODA":  # LSODA takes a dense Jacobian only
            options["jac"] = lambda t, x: dense(model.jac(t, x))
    if t_eval is not None:
        t_eval = checked_t_eval(t_eval, t_end)
    report = ProgressBar() if progress is True else (progress or None)
    if report is not None and not callable(report):
        raise SimulationError(f"progress must be None, True, False or a callable, got {progress!r}")
    # each step appends one (times, states) pair in a single operation, so an interrupt never splits one
    chunks = [] if t_eval is not None else [(numpy.zeros(1), state.copy()[:, None])]
    index = 0  # next sample of t_eval
    reached = 0.0
    steps = 0
    tally = {"steps": 0, "reached": 0.0}  # advance_in_c's steps and time reached
    stopped_by = None
    solver = None
    events = EventLog(model, 0.0, state) if getattr(model, "events", ()) else None
    spent = {}  # work counters of the integrators that events ended

    def start(t0, x):
        given = options if t0 == 0.0 else {k: v for k, v in options.items() if k != "first_step"}  # once only
        try:
            return solver_class(guard, t0, x, t_end, **given)
        except SimulationError:
            raise
        except (ArithmeticError, ValueError) as exc:  # the solver refused its settings or first rhs
            at = "" if t0 == 0.0 else f" at t = {t0:.6g} (after an event)"
            raise SimulationError(f"{name} cannot start{at}: {type(exc).__name__}: {exc}") from None

    loop_rtol = getattr(model, "loop_rtol", None)  # a module with Newton solves: tied to this run's rtol
    if loop_rtol is not None:
        model.loop_rtol = newton_tolerance(rtol)
    started = time.perf_counter()
    try:
        with numpy.errstate(over="ignore", invalid="ignore", divide="ignore"):
            solver = start(0.0, state)
            if events is None and hasattr(solver, "advance"):  # steps in C: many a call
                advance_in_c(solver, model, name, guard, chunks, t_eval, report, started, time_limit, tally,
                             rtol, atol)
                if solver.status == "running":
                    stopped_by = "time_limit"
            while solver.status == "running" and stopped_by is None:
                try:
                    message = solver.step()
                except SimulationError:
                    raise
                except (ArithmeticError, ValueError) as exc:  # e.g. a math error in the Jacobian
                    raise SimulationError(f"{name} failed at t = {solver.t:.6g}: {type(exc).__name__}: "
                                          f"{exc}{guard.diagnose(solver.t, solver.y)}") from None
                if solver.status == "failed":
                    raise failure(name, solver, message, guard, rtol, atol)
                # the step's end first: a solver that accepts a failed evaluation (LSODA) is named at its step
                check_finite(model, numpy.array([solver.t]), solver.y[:, None], guard, solver.t_old)
                dense_step = solver.dense_output() if events is not None else None
                hit = None if events is None else events.locate(solver.t_old, solver.t, solver.y, dense_step)
                end = solver.t if hit is None else hit[0]  # an event ends the step where it fires
                if t_eval is None and hit is None:
                    chunks.append((numpy.array([solver.t]), solver.y.copy()[:, None]))
                elif t_eval is not None:
                    stop = int(numpy.searchsorted(t_eval, end, side="right"))
                    if stop > index:
                        interpolant = dense_step if dense_step is not None else solver.dense_output()
                        chunks.append((t_eval[index:stop], interpolant(t_eval[index:stop])))
                        index = stop
                        check_finite(model, *chunks[-1], guard)
                if hit is not None:  # the jump, then a fresh start of the integrator from the new state
                    before = dense_step(end)
                    after = events.jump(hit[1], end, before)
                    if t_eval is None:
                        chunks.append((numpy.array([end, end]), numpy.column_stack([before, after])))
                    if end < t_end:
                        spent = combined_counts(spent, solver_counts(solver))
                        solver = start(end, after)
                    else:
                        solver.status = "finished"
                guard.failure = None  # a step was accepted: earlier failed evaluations were rejections
                reached = solver.t
                steps += 1
                if report is not None:
                    report(solver.t, t_end)
                if time_limit is not None and solver.status == "running" \
                        and time.perf_counter() - started > time_limit:
                    stopped_by = "time_limit"
                    break
    except KeyboardInterrupt:
        stopped_by = "interrupt"
    finally:
        steps, reached = steps + tally["steps"], max(reached, tally["reached"])
        if isinstance(report, ProgressBar):
            report.close()
        if loop_rtol is not None:
            model.loop_rtol = loop_rtol
    wall = time.perf_counter() - started
    t = numpy.concatenate([c[0] for c in chunks]) if chunks else numpy.zeros(0)
    y = numpy.hstack([c[1] for c in chunks]) if chunks else numpy.zeros((state.size, 0))
    stats = {"method": name, "rtol": rtol, "atol": given_atol if physical else atol.tolist(),
             "atol_scaled": bool(scale_atol and physical), "compiled_rhs": native is not None}
    counts = solver_counts(solver, options.get("jac"))
    stats.update(combined_counts(spent, counts))
    if events is not None:
        log = events.record()
        stats.update({"n_events": len(log["t"]), "event_dissipated": float(log["dissipated"].sum())})
    stats.update({"n_steps": steps, "n_points": int(t.size), "wall_time": wall, "complete": stopped_by is None})
    if stopped_by is not None:
        stats.update({"stopped_at": float(reached), "stopped_by": stopped_by})
    if stopped_by == "interrupt":
        stats["interrupted_at"] = float(reached)
    return SimulationResult(t, y, sampled_outputs(model, t, y, wanted), stats, model.state_names,
                            events.record() if events is not None else None)


#: wall seconds one call into a C solver aims at: progress, time_limit and Ctrl-C are seen between calls
BATCH_SECONDS = 0.05
_ROWS_BYTES = 1 << 24  # the most one call's samples may take


def failure(name, solver, message, guard, rtol, atol):
    """The error of a solver that failed: where, why, and what the guard saw (or what limited the steps)."""
    return SimulationError(f"{name} failed at t = {solver.t:.6g}: {message}"
                           f"{guard.suffix() or guard.limiting(solver.t, solver.y, rtol, atol)}")


def advance_in_c(solver, model, name, guard, chunks, t_eval, report, started, time_limit, tally, rtol, atol):
    """simulate's loop for a solver that steps in C (native.py's ``advance``): the same steps and samples as
    one step() at a time, with a Python call every BATCH_SECONDS instead of every step. Appends the samples to
    ``chunks`` and counts the steps and the time reached in ``tally``; the solver is still running after it
    only when time_limit stopped it."""
    index = 0
    batch = 8
    cap = max(1, _ROWS_BYTES // (8 * solver.n))
    while solver.status == "running":
        began = time.perf_counter()
        if t_eval is None:
            times, states, taken, message = solver.advance(min(batch, cap))
        else:
            rest = t_eval[index:index + cap]
            times, states, taken, message = solver.advance(batch, rest if rest.size else None, record=False)
        tally["steps"] += taken
        if message is not None:
            raise failure(name, solver, message, guard, rtol, atol)
        check_finite(model, numpy.array([solver.t]), solver.y[:, None], guard, solver.t_old)
        if times.size:
            chunks.append((times, states))
            check_finite(model, times, states, guard)
        if t_eval is not None:
            index += times.size
            stop = int(numpy.searchsorted(t_eval, solver.t, side="right"))
            if stop > index:  # samples of the last step past this call's rows
                chunks.append((t_eval[index:stop], solver.dense_output()(t_eval[index:stop])))
                check_finite(model, *chunks[-1], guard)
                index = stop
        guard.failure = None
        tally["reached"] = solver.t
        if report is not None:
            report(solver.t, solver.t_bound)
        now = time.perf_counter()
        if time_limit is not None and solver.status == "running" and now - started > time_limit:
            break
        if taken:  # the steps one call of BATCH_SECONDS takes at this call's pace, at most 4x the last
            batch = max(1, min(4 * batch, 1 << 20, int(taken * BATCH_SECONDS / max(now - began, 1e-6))))


def element_tolerances(model, atol):
    """{element: atol, '*': atol} as one tolerance per state: each element's states take its entry, every
    other state the '*' one."""
    vector = numpy.full(len(model.state_names), atol["*"])
    blocks = {}
    for element, _, offset, size in model.state_layout:
        blocks.setdefault(element, []).append((offset, size))
    for element, value in atol.items():
        if element == "*":
            continue
        if element not in blocks:
            raise SimulationError(f"atol names '{element}', which has no states (elements with states: "
                                  f"{', '.join(blocks) or 'none'})")
        for offset, size in blocks[element]:
            vector[offset:offset + size] = value
    return vector


def state_scales(model):
    """The model's ``atol_scale`` (ones for a model without one), checked: finite and positive in every state."""
    scale = numpy.asarray(getattr(model, "atol_scale", 1.0), dtype=float)
    scale = numpy.broadcast_to(scale, (len(model.state_names),))
    bad = ~(numpy.isfinite(scale) & (scale > 0))
    if bad.any():
        row = int(numpy.argmax(bad))
        raise SimulationError(f"state {describe_state(model, row)} has the tolerance scale {scale[row]:g} (its "
                              f"mass); give atol as an array or scale_atol=False")
    return scale


def check_finite(model, times, values, guard=None, step_from=None):
    """Stop at the first non-finite sample or step (``step_from``: where the step began) instead of
    integrating garbage to the end."""
    if numpy.isfinite(values.sum()):
        return
    bad = ~numpy.isfinite(values)
    if bad.any():
        row, col = numpy.argwhere(bad)[0]
        where = (f"in the step from t = {step_from:.6g} to {times[col]:.6g}" if step_from is not None
                 else f"at t = {times[col]:.6g}")
        raise SimulationError(f"state {describe_state(model, row)} became non-finite ({values[row, col]}) "
                              f"{where} (the simulation blew up; try a smaller rtol or an implicit method)"
                              + (guard.suffix() if guard is not None else ""))


def sampled_outputs(model, t, y, wanted):
    """The wanted outputs at every sample; lane fields time-first, scalars and vectors time-last like y."""
    outputs = {}
    names = [key for key in model.output_names if wanted is None or key in wanted]
    compiled = getattr(getattr(model, "rhs", None), "sampled_outputs", None)  # a compiled rhs (ckernel.py)
    if names and t.size and compiled is not None:
        fast = compiled(model, t, y, names)
        if fast is not None:
            outputs.update(fast)
            names = []
    if names and t.size:
        samples = [model.outputs(tk, y[:, k], names) for k, tk in enumerate(t)]
        for key in names:
            stacked = numpy.array([sample[key] for sample in samples])
            outputs[key] = stacked if key in model.lane_outputs else stacked.T
    for key in model.static_outputs:
        if wanted is None or key in wanted:
            outputs[key] = numpy.column_stack(list(model.table(key).values()))
    return outputs


def solver_class_of(method):
    """(OdeSolver class, its name) for a scipy.integrate solver name, a name in METHODS or an OdeSolver subclass."""
    if isinstance(method, type) and issubclass(method, scipy.integrate.OdeSolver):
        return method, method.__name__
    if isinstance(method, str) and method in METHODS:
        return METHODS[method], method
    if isinstance(method, str) and method in SCIPY_METHODS:
        return getattr(scipy.integrate, method), method
    known = ", ".join(list(SCIPY_METHODS) + sorted(METHODS))
    raise SimulationError(f"unknown method {method!r} (known: {known}, or an OdeSolver subclass)")


def dense(matrix):
    return matrix.toarray() if scipy.sparse.issparse(matrix) else matrix


def combined_counts(spent, counts):
    """The counters of two solvers in turn (an event restarts the integrator): sums, but the most stages."""
    keys = dict.fromkeys([*spent, *counts])
    return {key: (max if key == "most_stages" else sum)((spent.get(key, 0), counts.get(key, 0))) for key in keys}


def solver_counts(solver, jac=None):
    """Work counters of a solver (zero if it was never built), with the rejected steps of the project's
    integrators and the rhs calls a coloured-difference Jacobian made (not in nfev)."""
    counts = {key: int(getattr(solver, key, 0)) for key in ("nfev", "njev", "nlu")}
    if hasattr(solver, "n_rejected"):
        counts["n_rejected"] = int(solver.n_rejected)
    for key in ("n_spectral", "nfev_spectral", "most_stages", "n_switches", "n_probes"):  # RKC's; AutoRKC's
        if hasattr(solver, key):
            counts[key] = int(getattr(solver, key))
    if hasattr(solver, "t_implicit"):  # AutoRKC: the simulated time its RosenbrockW stretches took
        counts["t_implicit"] = float(solver.t_implicit)
    jac = jac if jac is not None else getattr(solver, "jacobian", None)
    if hasattr(jac, "evaluations"):
        counts["nfev_jacobian"] = int(jac.evaluations)
    return counts


def wanted_outputs(model, outputs):
    """None (every output) or the set of requested names, each checked."""
    if outputs is None:
        return None
    known = list(model.output_names) + list(model.static_outputs)
    for key in outputs:
        if key not in known:
            raise SimulationError(f"unknown output '{key}' (known: {', '.join(known) or 'none'})")
    return set(outputs)


def checked_t_eval(t_eval, t_end):
    """t_eval as a sorted 1-D float array inside [0, t_end]."""
    t_eval = numpy.asarray(t_eval, dtype=float)
    if t_eval.ndim != 1:
        raise SimulationError(f"t_eval must be 1-D, got shape {t_eval.shape}")
    if t_eval.size and (t_eval.min() < 0.0 or t_eval.max() > t_end):
        raise SimulationError(f"t_eval must lie in [0, t_end = {t_end:g}]")
    if numpy.any(numpy.diff(t_eval) <= 0):
        raise SimulationError("t_eval must be strictly increasing")
    return t_eval
