"""bondgraph: a symbolic multibond-graph compiler that emits standalone numpy/scipy simulators.

Declare a model as a :class:`BondGraph` of elements joined by (vector) bonds, then compile it::

    g = BondGraph("msd")
    m, k = g.parameters_from(m=1.0, k=100.0)
    g.add(I("mass", mass=m)); g.add(C("spring", stiffness=k)); g.add(One("v"))
    g.connect("v", "mass"); g.connect("v", "spring")
"""

from .language.elements import C, GY, I, MGY, MTF, One, R, Se, Sf, TF, Zero  # noqa: E402
from .language.errors import BondGraphError, CausalityError, ModelError, ParameterError  # noqa: E402
from .language.graph import Bond, BondGraph  # noqa: E402
from .language.symbols import effort, flow, state, step, t  # noqa: E402
from .language.version import VERSION as __version__  # noqa: E402
from . import latex as _latex  # noqa: E402,F401  (registers how Jupyter shows graphs and equations)

__all__ = [
    "BondGraph", "Bond", "Se", "Sf", "C", "I", "R", "TF", "MTF", "GY", "MGY", "Zero", "One",
    "state", "effort", "flow", "step", "t", "BondGraphError", "ModelError", "ParameterError", "CausalityError", "__version__",
]
