"""A nonlinear algebraic loop, solved by Newton in the generated module: the torn variables T are the unknowns of
the residual r(T, u) = T - (their definitions through the loop), whose Jacobian dr/dT is derived here.

Each torn variable becomes ``LoopRoot<k>(u...)``, a sympy function of the loop's inputs u (the states, signals
and time the loop reads; parameters are bound in the module): the ordering pass then sees no cycle, the code
printers print a call of the module's Newton solve, and its derivative is the implicit function theorem's,
dT/du = -(dr/dT)^-1 dr/du at the root, so that the exact Jacobian of rhs goes through the loop."""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass(eq=False)
class NonlinearLoop:
    """One loop: its number (in the order the loops are found), elements, torn variables, inputs, residual
    r (one entry per torn variable) and dr/dT."""

    index: int
    elements: list[str]
    tears: list[sp.Symbol]
    inputs: list[sp.Symbol]
    residual: list[sp.Expr]
    jacobian: sp.Matrix
    title: str | None = None  # what it is, if not a loop (a storage law inverted by Newton)
    roots: list[type] = field(default_factory=list)  # the LoopRoot subclass of each torn variable
    #: one loop per lane of this many lanes (None: a scalar loop). With several torn variables, dT/du is
    #: solved numerically by the module at the root (LoopSensitivity): a symbolic k x k inverse swells past use
    lanes: int | None = None
    sensitivities: dict = field(default_factory=dict)  # (tear, input) -> its LoopSensitivity subclass
    _sensitivity: sp.Matrix | None = None

    @property
    def method(self) -> str:
        """The generated module's method that solves it."""
        return f"_loop{self.index}"

    def solution(self, i: int) -> sp.Expr:
        """The torn variable ``i`` as a function of the inputs."""
        return self.roots[i](*self.inputs)

    def sensitivity(self) -> sp.Matrix:
        """dT/du (tears x inputs) in tears and inputs: -(dr/dT)^-1 dr/du."""
        if self._sensitivity is None:
            r = sp.Matrix(self.residual)
            du = r.jacobian(self.inputs)
            j = self.jacobian
            self._sensitivity = -(du / j[0, 0] if j.shape == (1, 1) else j.LUsolve(du))
        return self._sensitivity

    @property
    def numeric_sensitivity(self) -> bool:
        """Whether the module computes dT/du numerically (a loop over lanes with several torn variables)."""
        return self.lanes is not None and len(self.tears) > 1

    def describe(self) -> str:
        return self.title or "nonlinear algebraic loop through " + ", ".join(self.elements)


class LoopRoot(sp.Function):
    """A torn variable of a nonlinear loop as a function of the loop's inputs (one subclass per torn variable,
    made by :func:`nonlinear_loop`, which knows its loop and position)."""

    loop: NonlinearLoop
    position: int

    def _eval_is_real(self):
        return True

    def fdiff(self, argindex=1):
        loop = self.loop
        if loop.numeric_sensitivity:
            return loop.sensitivities[self.position, argindex - 1](*self.args)
        at = dict(zip(loop.inputs, self.args))
        at.update({tear: root(*self.args) for tear, root in zip(loop.tears, loop.roots)})
        return loop.sensitivity()[self.position, argindex - 1].xreplace(at)

    def _pythoncode(self, printer):  # sympy dispatches a renamed subclass of a function by this name only
        return printer._print_LoopRoot(self)

    _numpycode = _pythoncode

    def _ccode(self, printer):
        return printer._print_LoopRoot(self)

    def _sympystr(self, printer):
        tear = self.loop.tears[self.position]
        return f"newton[{tear}]({', '.join(printer._print(a) for a in self.args)})"

    def _latex(self, printer):
        tear = printer._print(self.loop.tears[self.position])
        return rf"\operatorname{{root}}_{{{tear}}}\left({', '.join(printer._print(a) for a in self.args)}\right)"


class LoopSensitivity(sp.Function):
    """dT_i/du_j of a loop over lanes with several torn variables at its root, as a function of the loop's
    inputs: the module solves -(dr/dT)^-1 dr/du per lane (codegen/loops.py). Only jac() reads it."""

    loop: NonlinearLoop
    position: int  # i, the torn variable
    input: int  # j, the input

    def _eval_is_real(self):
        return True

    def _pythoncode(self, printer):
        return printer._print_LoopSensitivity(self)

    _numpycode = _pythoncode

    def _ccode(self, printer):
        return printer._print_LoopRoot(self)

    def _sympystr(self, printer):
        tear, wrt = self.loop.tears[self.position], self.loop.inputs[self.input]
        return f"d newton[{tear}]/d{wrt}({', '.join(printer._print(a) for a in self.args)})"


def nonlinear_loop(index: int, elements: list[str], tears: list[sp.Symbol], residual: list[sp.Expr],
                   parameters: set, title: str | None = None, lanes: int | None = None) -> NonlinearLoop:
    """The loop of ``residual`` (r = 0 in ``tears``): its inputs are every other symbol it reads but the
    parameters, in name order (a deterministic signature). ``lanes``: the loop is one per lane of that many."""
    free = set().union(*(sp.sympify(r).free_symbols for r in residual))
    inputs = sorted(free - set(tears) - set(parameters), key=lambda s: s.name)
    jac = sp.Matrix(residual).jacobian(tears)
    loop = NonlinearLoop(index, elements, list(tears), inputs, [sp.sympify(r) for r in residual], jac, title,
                         lanes=lanes)
    for i, tear in enumerate(tears):
        loop.roots.append(type(f"LoopRoot{index}_{i}", (LoopRoot,), {"loop": loop, "position": i}))
    if loop.numeric_sensitivity:
        for i in range(len(tears)):
            for j in range(len(inputs)):
                loop.sensitivities[i, j] = type(f"LoopSensitivity{index}_{i}_{j}", (LoopSensitivity,),
                                                {"loop": loop, "position": i, "input": j})
    return loop
