"""Integration settings checked in one place: the command line (run, sweep) before it compiles anything, and
every generated module's ``Model.simulate`` (numpy only).

Why refuse rather than clamp: a negative or NaN tolerance is a typo, and scipy's answers to one are a silent
clamp (rtol below 100 machine epsilons), an exception from deep inside the solver (a negative atol) or an
endless loop (a NaN rtol, an infinite horizon). A refused setting says which one and why, in one line.
"""

import math

import numpy

#: The smallest relative tolerance the integrators can honour: scipy raises a smaller one to this with a warning.
RTOL_FLOOR = 100 * numpy.finfo(float).eps


class SettingsError(ValueError):
    """An integration setting is out of range; the message names it (as a keyword or as a CLI flag)."""


def _label(name, flags):
    return "--" + name.replace("_", "-") if flags else name


def _real(name, value, flags):
    label = _label(name, flags)
    if isinstance(value, bool) or not isinstance(value, (int, float, numpy.integer, numpy.floating)):
        raise SettingsError(f"{label} {value!r}: must be a number")
    value = float(value)
    if math.isnan(value):
        raise SettingsError(f"{label} nan: must be a number, not NaN")
    return label, value


def check_integration_settings(t_end=None, rtol=None, atol=None, max_step=None, n_states=None, flags=False):
    """Check the settings that are given (None: not checked) and return them as floats (atol: a float, a
    1-D float array of ``n_states`` entries, or {element: float} with '*' for the other states). ``flags``: name them as command-line options (``--rtol``)
    rather than keywords (``rtol``). Raises SettingsError with a one-line message."""
    checked = {}
    if t_end is not None:
        label, value = _real("t_end", t_end, flags)
        if not (math.isfinite(value) and value > 0):
            raise SettingsError(f"{label} {value:g}: the horizon must be a finite number of seconds > 0")
        checked["t_end"] = value
    if rtol is not None:
        label, value = _real("rtol", rtol, flags)
        if not (math.isfinite(value) and value > 0):
            raise SettingsError(f"{label} {value:g}: the relative tolerance must be a finite number > 0")
        if value < RTOL_FLOOR:
            raise SettingsError(f"{label} {value:g}: below {RTOL_FLOOR:.3g} (100 machine epsilons), the smallest "
                                f"relative tolerance the integrators can honour")
        if value >= 1:
            raise SettingsError(f"{label} {value:g}: a relative tolerance of 1 or more allows a 100% error; "
                                f"give a number below 1")
        checked["rtol"] = value
    if atol is not None:
        label = _label("atol", flags)
        if isinstance(atol, dict):
            checked["atol"] = {}
            for key, value in atol.items():
                if not isinstance(key, str):
                    raise SettingsError(f"{label}: keys are element names or '*', got {key!r}")
                _, number = _real(f"atol[{key!r}]", value, False)
                if not (math.isfinite(number) and number >= 0):
                    raise SettingsError(f"{label}[{key!r}] = {number:g}: absolute tolerances must be finite "
                                        f"numbers >= 0")
                checked["atol"][key] = number
            if "*" not in checked["atol"]:
                raise SettingsError(f"{label}: a dict of tolerances needs '*', the tolerance of the other states")
        elif isinstance(atol, (list, tuple, numpy.ndarray)):
            try:
                array = numpy.asarray(atol, dtype=float)
            except (TypeError, ValueError):
                raise SettingsError(f"{label}: must be a number or an array of numbers") from None
            if array.ndim > 1:
                raise SettingsError(f"{label}: must be a number or a 1-D array, got shape {array.shape}")
            if array.ndim == 1 and n_states is not None and array.size != n_states:
                raise SettingsError(f"{label}: {array.size} values given for {n_states} states")
            bad = ~(numpy.isfinite(array) & (array >= 0))
            if bad.any():
                where = int(numpy.argmax(bad.ravel()))
                raise SettingsError(f"{label}[{where}] = {array.ravel()[where]:g}: absolute tolerances must be "
                                    f"finite numbers >= 0")
            checked["atol"] = array if array.ndim == 1 else float(array)
        else:
            label, value = _real("atol", atol, flags)
            if not (math.isfinite(value) and value >= 0):
                raise SettingsError(f"{label} {value:g}: the absolute tolerance must be a finite number >= 0")
            checked["atol"] = value
    if max_step is not None:
        label, value = _real("max_step", max_step, flags)
        if not value > 0:
            raise SettingsError(f"{label} {value:g}: the largest step must be > 0 (inf: no limit)")
        checked["max_step"] = value
    return checked


def describe_atol(atol):
    """atol as a short text for a run's summary: 1e-08, or {'*': 7e-07, 'block.inertia': 0.007}."""
    if isinstance(atol, dict):
        return "{" + ", ".join(f"{key!r}: {value:g}" for key, value in atol.items()) + "}"
    if isinstance(atol, (list, tuple, numpy.ndarray)):
        return f"per state ({numpy.size(atol)} values)"
    return f"{atol:g}"
