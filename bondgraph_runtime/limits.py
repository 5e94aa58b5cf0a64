"""The runtime's size thresholds, in one place (the compiler's are in bondgraph/language/limits.py)."""

import math

#: Below this many states, the integrators factorise I - h g A as a dense matrix.
DENSE_LU_MAX_STATES = 250

#: The largest numeric matrix whose dense inverse an exact Jacobian may build (a consistent mass).
DENSE_INVERSE_MAX_SIZE = 4000


def newton_tolerance(rtol):
    """The relative tolerance of a module's Newton solves during a run at ``rtol``: a thousandth of it (Newton's
    last step is then far below what the step control sees), kept between round-off and 1e-6."""
    return min(1e-6, max(1e-14, 1e-3 * float(rtol)))


def dense_row_threshold(n_states):
    """Rows (and columns) of a structured Jacobian with more varying entries than this count as dense."""
    return max(64, int(4 * math.sqrt(n_states)))
