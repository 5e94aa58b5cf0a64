"""The compiler's passes, one a file, each handing a named structure to the next. ``derive`` runs them:

========================  ======================================================================
causality.py              BondGraph -> CausalityResult (sequential causality assignment, SCAP)
laws.py                   -> Definitions: every variable's defining expression and its element
ordering.py               -> execution order; strongly connected components are algebraic loops
tearing.py                a linear algebraic loop solved by tearing
aliases.py                -> assignments and state equations without aliases; full substitution
derivative_causality.py   dependent storage eliminated (chain rule, then a linear solve)
power.py                  energy, power and outputs
checks.py                 every symbol left is one the printers can evaluate
system.py                 the named structures: StateBlock, Assignment, Constraint, EquationSystem
jacobian.py               EquationSystem -> its exact Jacobian (symbolic entries, or a forward-mode program)
========================  ======================================================================
"""

from .causality import CausalityResult, assign_causality
from .pipeline import derive
from .system import Assignment, Constraint, Ddt, EquationSystem, StateBlock

__all__ = ["Assignment", "CausalityResult", "Constraint", "Ddt", "EquationSystem", "StateBlock", "assign_causality",
           "derive"]
