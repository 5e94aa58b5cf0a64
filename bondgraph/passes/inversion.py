"""A nonlinear C or I in derivative causality: its law y = Phi(x) inverted symbolically, x = Phi^-1(y).

sympy.solve gives the branches; the one kept is the branch that gives x back from Phi(x) at sample states of
both signs (with the parameters at their defaults): a monotone law has one, and a law that is not monotone
(two states with one effort) is refused with the element named. A monotone law whose branches sympy cannot
find is solved by Newton in the module, as a nonlinear loop of one torn variable (nonlinear_loop.py)."""

from __future__ import annotations

import numpy as np
import sympy as sp

from ..language.errors import CausalityError

#: Sample states where the branch must give the state back: both signs, six decades.
_SAMPLES = np.array([s * m for m in (1e-3, 1e-2, 0.1, 0.3, 1.0, 3.0, 10.0, 100.0) for s in (1.0, -1.0)] + [0.0])
#: How close Phi^-1(Phi(x)) must come to x: this tells branches apart (they differ by O(x)), and allows the
#: round-off of sympy's form of the inverse (Cardano's formula cancels digits for a large state).
_ROUND_TRIP = 1e-3


def invert_law(el, imposed: sp.Expr, parameters: dict, newton=None) -> sp.Expr:
    """The state of the scalar storage ``el`` as a function of its ``imposed`` co-energy variable (the effort of
    a C, the flow of an I). ``parameters``: symbol -> default value, to evaluate the law at samples.
    ``newton(residual, x)``: the root of a monotone law that sympy cannot invert (residual = 0 in x), found by
    Newton in the module; None refuses such a law."""
    word = "effort" if el.kind == "C" else "flow"
    x, y = sp.Dummy("x", real=True), sp.Dummy("y", real=True)
    law = sp.sympify(el.output(sp.Matrix([x]))[0])
    where = f"{el.kind} '{el.name}' is in derivative causality (its {el.state_letter} depends on other states)"
    try:
        branches = [] if _mixed(law, x) else sp.solve(sp.Eq(law, y), x)
    except (NotImplementedError, ValueError, TypeError):
        branches = []
    values = {sym: float(np.ravel(v)[0]) for sym, v in parameters.items()}
    others = sorted(law.free_symbols - {x} - set(values), key=str)
    if others:
        raise CausalityError(f"{where}, but its law depends on {', '.join(map(str, others))} besides its "
                             f"{el.state_letter}: only a law of the state and parameters is inverted")
    phi = _numeric(law.xreplace(values), x)
    states, outputs = _valid_samples(phi)
    if states.size < 3:
        raise CausalityError(f"{where}, but its law {word} = {law.xreplace({x: sp.Symbol(el.state_letter)})} "
                             f"is not real at the sample states (|{el.state_letter}| from 1e-3 to 100)")
    if not _monotone(states, outputs):
        raise CausalityError(f"{where}, but its law {word} = {law.xreplace({x: sp.Symbol(el.state_letter)})} is "
                             f"not monotone (two states give one {word}): it has no unique inverse")
    kept = [b for b in _candidates(branches) if _gives_back(b.xreplace(values), y, states, outputs)]
    if not kept and newton is not None:
        return newton(law - imposed, x)
    if not kept:
        raise CausalityError(f"{where}, but sympy finds no inverse of its law {word} = "
                             f"{law.xreplace({x: sp.Symbol(el.state_letter)})} valid for every state; make it "
                             f"linear or change the graph")
    return kept[0].xreplace({y: imposed})


def _mixed(law: sp.Expr, x: sp.Symbol) -> bool:
    """Whether x appears inside a function (sin, exp, ...) and also outside it or inside another: such a law
    has no closed inverse, and sympy.solve can take many seconds to find that out."""
    inside = {f for f in law.atoms(sp.Function) if x in f.free_symbols}
    if not inside:
        return False
    return len(inside) > 1 or x in law.xreplace({f: sp.Dummy() for f in inside}).free_symbols


def _candidates(branches: list) -> list:
    """Each branch, and the same branch with odd roots taken real (sympy's cube root of a negative number is
    complex; the real one is what a monotone law's inverse needs), as a Piecewise: its derivative is one too
    (a sign() would leave a DiracDelta in the chain rule)."""
    out = []
    for b in branches:
        out.append(b)
        real = b.replace(lambda e: e.is_Pow and e.exp.is_Rational and e.exp.q % 2 == 1 and e.exp.q > 1,
                         lambda e: sp.Piecewise((e.base ** e.exp, e.base >= 0), (-(-e.base) ** e.exp, True)))
        if real != b:
            out.append(real)
    return out


def _numeric(expr: sp.Expr, var: sp.Symbol):
    """expr as a complex numpy function of var (a non-real value shows as an imaginary part, not an error)."""
    f = sp.lambdify([var], expr, "numpy")

    def call(values):
        with np.errstate(all="ignore"):
            out = np.asarray(f(np.asarray(values, dtype=complex)), dtype=complex)
        return np.broadcast_to(out, np.shape(values))

    return call


def _valid_samples(phi):
    """(states, outputs) at the samples where the law is real and finite, sorted by state."""
    out = phi(_SAMPLES)
    ok = np.isfinite(out) & (np.abs(out.imag) <= 1e-12 * (1 + np.abs(out.real)))
    order = np.argsort(_SAMPLES[ok])
    return _SAMPLES[ok][order], out.real[ok][order]


def _monotone(states, outputs) -> bool:
    steps = np.diff(outputs)
    return bool(np.all(steps > 0) or np.all(steps < 0))


def _gives_back(branch: sp.Expr, y: sp.Symbol, states, outputs) -> bool:
    """Whether ``branch`` gives the state back wherever it evaluates to a number, and does so at most samples.
    A wrong branch contradicts (a finite other value, or a complex one); a non-finite value is only round-off
    of the inverse's form far out (log(y + sqrt(k^2 + y^2)) for a very negative y), no contradiction."""
    if branch.free_symbols - {y}:
        return False
    back = _numeric(branch, y)(outputs)
    finite = np.isfinite(back)
    wrong = finite & (np.abs(back - states) > _ROUND_TRIP * np.maximum(np.abs(states), 1e-3))
    return not wrong.any() and finite.sum() >= max(3, finite.size // 2)
