"""Bond-graph elements: what each one is, and its constitutive law in every causality it accepts.

Sign conventions and causality follow Karnopp, Margolis & Rosenberg: a C stores displacement q (e = Phi(q)),
an I stores momentum p (f = Phi(p)), a TF with modulus M maps ``f2 = M f1`` and ``e1 = M^T e2``, a GY with
modulus G maps ``e2 = G f1`` and ``e1 = G^T f2``. Laws act on column matrices of a bond's components; each
component is a scalar or, on a lane, a whole numpy array (see :mod:`bondgraph.language.symbols`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np
import scipy.sparse as sps
import sympy as sp

from .errors import CausalityError, ModelError
from .symbols import Broadcast, LaneSum, MatVec, Solve

Law = Callable[[Any], Any]


def is_numeric_matrix(value: Any) -> bool:
    """True for a numpy 2-D array or a scipy sparse matrix: a numeric field kept at block level."""
    return sps.issparse(value) or (isinstance(value, np.ndarray) and value.ndim == 2)


def _as_column(value: Any, size: int | None, what: str) -> sp.Matrix:
    if isinstance(value, (list, tuple)) or isinstance(value, sp.MatrixBase):
        col = sp.Matrix(value).reshape(len(value) if not isinstance(value, sp.MatrixBase) else value.rows * value.cols, 1)
    else:
        col = sp.Matrix([sp.sympify(value)] * (size or 1))
    if size is not None and col.rows != size:
        raise ModelError(f"{what}: has {col.rows} components but its bond has size {size}")
    return col


class Modulus:
    """A TF/GY modulus or a linear C/I/R law: one of the five kinds below. The attributes that are not a
    kind's own read as absent (None, (), 0), so that a reader can ask ``m.scalar is not None``.

    A numeric matrix is referred to by the Symbol naming it and never enters sympy as numbers."""

    scalar: sp.Expr | None = None
    matrix: sp.Matrix | None = None
    terms: tuple = ()  # ((scale, op, op_T), ...)
    shape: tuple[int, int] | None = None  # numeric (rows, cols)
    select: tuple = ()  # (NumericModulus, ...) per output component
    broadcast: int = 0  # > 0: spread a scalar bond over that many lanes (its transpose sums them)
    is_numeric = False  # block level: numeric matrices, or lanes

    @staticmethod
    def spread(lanes: int) -> "SpreadModulus":
        """The modulus of a TF from a scalar bond to ``lanes`` instances: f2 = f1 in every lane, e1 = sum e2."""
        return SpreadModulus(int(lanes))

    @staticmethod
    def selection(parts: list["NumericModulus"]) -> "SelectionModulus":
        rows = {p.shape for p in parts}
        if len(rows) != 1:
            raise ValueError("selection parts must share a shape")
        return SelectionModulus(tuple(parts), parts[0].shape)

    def __mul__(self, factor):
        raise TypeError("only a numeric-matrix modulus can be scaled this way")

    __rmul__ = __mul__

    def __add__(self, other):
        raise TypeError("only numeric-matrix moduli of one shape can be added")

    def apply(self, x: sp.Matrix, transpose: bool = False) -> sp.Matrix:
        """M x (or M^T x)."""
        raise NotImplementedError

    def solve(self, x: sp.Matrix, transpose: bool = False) -> sp.Matrix:
        """Apply the inverse (for the other causality, or an I-field with a mass matrix)."""
        raise ValueError("only a single scaled numeric matrix can be inverted")

    def quadratic(self, x: sp.Matrix) -> sp.Expr:
        """x . (M x): twice the energy of a linear storage law."""
        return LaneSum(x[0] * self.apply(x)[0])

    def inverse_quadratic(self, x: sp.Matrix) -> sp.Expr:
        """x . (M^{-1} x)."""
        return LaneSum(x[0] * self.solve(x)[0])

    def free_symbols(self) -> set:
        return set()

    def port_sizes(self, lanes: int):
        """((size1, lanes1), (size2, lanes2)) of a two-port this modulus fixes, else None (both ports alike)."""
        return None

    @property
    def invertible(self) -> bool:
        return False  # numeric matrices are used in their forward direction only


@dataclass(frozen=True)
class ScalarModulus(Modulus):
    """A sympy expression, element-wise (it may depend on parameters, states and time)."""

    scalar: sp.Expr

    def apply(self, x, transpose=False):
        return x * self.scalar

    def solve(self, x, transpose=False):
        return x / self.scalar

    def quadratic(self, x):
        return _lane_total([xi ** 2 * self.scalar for xi in x])

    def inverse_quadratic(self, x):
        return _lane_total([xi ** 2 / self.scalar for xi in x])

    def free_symbols(self):
        return set(self.scalar.free_symbols)

    @property
    def invertible(self):
        return not (self.scalar.is_number and self.scalar == 0)


@dataclass(frozen=True)
class MatrixModulus(Modulus):
    """A small sympy Matrix (its components expanded)."""

    matrix: sp.Matrix

    def apply(self, x, transpose=False):
        return (self.matrix.T if transpose else self.matrix) * x

    def solve(self, x, transpose=False):
        m = self.matrix.T if transpose else self.matrix
        if m.rows != m.cols:
            raise ValueError("not square")
        return m.LUsolve(x) if m.rows > 1 else x / m[0, 0]

    def quadratic(self, x):
        return sp.expand((x.T * self.matrix * x)[0, 0])

    def inverse_quadratic(self, x):
        return sp.expand((x.T * self.solve(x))[0, 0])

    def free_symbols(self):
        return set(self.matrix.free_symbols)

    def port_sizes(self, lanes):
        return (self.matrix.cols, lanes), (self.matrix.rows, lanes)

    @property
    def invertible(self):
        return self.matrix.rows == self.matrix.cols


@dataclass(frozen=True)
class NumericModulus(Modulus):
    """sum_k scale_k * A_k of named numeric matrices (block level), so that ``E * K1`` or ``alpha * M +
    beta * K`` keep E, alpha and beta run-time parameters."""

    terms: tuple
    shape: tuple[int, int]
    is_numeric = True

    def __mul__(self, factor):
        factor = sp.sympify(factor)
        return NumericModulus(tuple((factor * s, a, at) for s, a, at in self.terms), self.shape)

    __rmul__ = __mul__

    def __add__(self, other):
        if not (isinstance(other, NumericModulus) and self.shape == other.shape):
            raise TypeError("only numeric-matrix moduli of one shape can be added")
        return NumericModulus(self.terms + other.terms, self.shape)

    def combine(self, x, transpose=False):
        """sum_k scale_k * A_k x (or with the transposes), one lane expression."""
        return sp.Add(*[s * MatVec(at if transpose else a, x) for s, a, at in self.terms])

    def apply(self, x, transpose=False):
        return sp.Matrix([self.combine(x[0], transpose)])

    def solve(self, x, transpose=False):
        if len(self.terms) != 1:
            raise ValueError("only a single scaled numeric matrix can be inverted")
        scale, a, at = self.terms[0]
        return sp.Matrix([Solve(at if transpose else a, x[0]) / scale])

    def free_symbols(self):
        return set().union(*(sp.sympify(s).free_symbols for s, _, _ in self.terms))

    def port_sizes(self, lanes):
        return (1, self.shape[1]), (1, self.shape[0])


@dataclass(frozen=True)
class SelectionModulus(Modulus):
    """One numeric modulus per output component: a one-component lane mapped to several components (a node
    selection picking x, y and z out of a field's vector bond)."""

    select: tuple
    shape: tuple[int, int]
    is_numeric = True

    def apply(self, x, transpose=False):
        if transpose:
            return sp.Matrix([sp.Add(*[m.combine(x[k], True) for k, m in enumerate(self.select)])])
        return sp.Matrix([m.combine(x[0]) for m in self.select])

    def free_symbols(self):
        return set().union(*(m.free_symbols() for m in self.select))

    def port_sizes(self, lanes):
        return (1, self.shape[1]), (len(self.select), self.shape[0])


@dataclass(frozen=True)
class SpreadModulus(Modulus):
    """A scalar bond spread over ``broadcast`` lanes (f2 = f1 in every lane); its transpose sums them."""

    broadcast: int
    is_numeric = True

    def apply(self, x, transpose=False):
        return x.applyfunc(LaneSum) if transpose else x.applyfunc(lambda v: Broadcast(v, self.broadcast))

    def port_sizes(self, lanes):
        return (None, 1), (None, self.broadcast)


def _lane_total(terms: list) -> sp.Expr:
    """Sum of per-component scalar terms; each term is wrapped in LaneSum so a lane sums its entries."""
    return sp.Add(*[LaneSum(term) for term in terms])


def dot(a: sp.Matrix, b: sp.Matrix) -> sp.Expr:
    """Power-like inner product e . f of two bond vectors, summed over lanes."""
    return _lane_total([ai * bi for ai, bi in zip(a, b)])


_NON_FINITE = (sp.oo, sp.S.NegativeInfinity, sp.zoo, sp.nan)


def check_finite_law(kind: str, name: str, word: str, value: Any) -> None:
    """Refuse a law coefficient that is (or contains) inf or NaN: ``C('spring', stiffness=inf)`` would compile
    into a simulator of garbage. Symbolic coefficients (parameters, states, time) are checked where they are
    bound; a numeric matrix is checked when it is registered (BondGraph.matrix)."""
    if value is None or isinstance(value, Modulus) or is_numeric_matrix(value) or callable(value) \
            and not isinstance(value, sp.Basic):
        return
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        entries = list(value.ravel())
    elif isinstance(value, (list, tuple, sp.MatrixBase, np.ndarray)):
        entries = list(np.asarray(value, dtype=object).ravel()) if not isinstance(value, sp.MatrixBase) \
            else list(value)
    else:
        entries = [value]
    for entry in entries:
        if isinstance(entry, (bool, np.bool_)):
            continue
        if isinstance(entry, (int, float, np.integer, np.floating)):
            bad = not np.isfinite(float(entry))
        else:
            try:
                expr = sp.sympify(entry)
            except (sp.SympifyError, TypeError):
                continue  # not a number: the law's own checks report it
            bad = bool(expr.has(*_NON_FINITE)) if isinstance(expr, sp.Basic) else False
        if bad:
            raise ModelError(f"{kind} '{name}': {word} = {entry} is not finite (give a finite number)")


def is_positive_int(value: Any) -> bool:
    """An int (not a bool) of at least 1: a size or a lane count."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer)) and value >= 1


def _check_size(kind: str, name: Any, size: Any, lanes: Any) -> None:
    if size is not None and not is_positive_int(size):
        raise ModelError(f"{kind} '{name}': size must be a positive integer (components per bond), got {size!r}")
    if not is_positive_int(lanes):
        raise ModelError(f"{kind} '{name}': lanes must be a positive integer, got {lanes!r}")


class Element:
    """Base of every element. ``size`` is the number of components per lane of its bonds (None: inferred);
    ``lanes`` is the number of instances for an array of components (1 for a single element)."""

    kind: ClassVar[str] = "?"
    #: How many bonds the element takes: (min, max); None for unbounded.
    ports: ClassVar[tuple[int, int | None]] = (1, 1)
    description: ClassVar[str] = ""

    def __init__(self, name: str, size: int | None = None, lanes: int = 1):
        if not isinstance(name, str):
            raise ModelError(f"an element name must be a string, got {type(name).__name__} {name!r} "
                             f"({type(self).kind} element)")
        _check_size(type(self).kind, name, size, lanes)
        self.name, self.size, self.lanes = name, size, lanes

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

    def symbols_used(self) -> set:
        return set()

    def prepare(self, register_matrix: Callable[[str, Any], Modulus]) -> None:
        """Turn numeric matrices into named block-level operators (called once by the graph)."""


# ----------------------------------------------------------------------------------------------- sources
def _source_size(value: Any, size: int | None, name: str) -> int | None:
    if isinstance(value, (list, tuple, sp.MatrixBase)):
        n = len(value)
        if size is not None and size != n:
            raise ModelError(f"source '{name}': {n} components given but size={size}")
        return n
    return size


class Se(Element):
    """Effort source: a constant, a function of time, or modulated by states and parameters."""

    kind: ClassVar[str] = "Se"
    description: ClassVar[str] = "effort source"

    def __init__(self, name: str, effort: Any = 0, size: int | None = None, lanes: int = 1):
        super().__init__(name, size, lanes)
        check_finite_law("Se", name, "effort", effort)
        self.effort = effort

    def prepare(self, register_matrix):
        self.size = _source_size(self.effort, self.size, self.name)

    def law(self, size: int) -> sp.Matrix:
        return _as_column(self.effort, size, f"Se '{self.name}'")

    def symbols_used(self) -> set:
        return set(sp.Matrix(_as_column(self.effort, None, self.name)).free_symbols)


class Sf(Element):
    """Flow source."""

    kind: ClassVar[str] = "Sf"
    description: ClassVar[str] = "flow source"

    def __init__(self, name: str, flow: Any = 0, size: int | None = None, lanes: int = 1):
        super().__init__(name, size, lanes)
        check_finite_law("Sf", name, "flow", flow)
        self.flow = flow

    def prepare(self, register_matrix):
        self.size = _source_size(self.flow, self.size, self.name)

    def law(self, size: int) -> sp.Matrix:
        return _as_column(self.flow, size, f"Sf '{self.name}'")

    def symbols_used(self) -> set:
        return set(sp.Matrix(_as_column(self.flow, None, self.name)).free_symbols)


# ----------------------------------------------------------------------------------------------- storage
class _Storage(Element):
    """Common part of C and I: a linear modulus or a nonlinear law, plus the stored energy."""

    state_letter: ClassVar[str] = "q"
    modulus_word: ClassVar[str] = ""

    def __init__(self, name: str, size: int | None, lanes: int, linear: Any, law_fn: Law | None,
                 energy_fn: Law | None):
        super().__init__(name, size, lanes)
        self.linear = linear  # stiffness (C) or mass (I): scalar, sympy Matrix, or numeric matrix
        self.law_fn = law_fn  # nonlinear: output = law_fn(state)
        self.energy_fn = energy_fn  # nonlinear: H(state)
        self.modulus: Modulus | None = None

    def prepare(self, register_matrix):
        if self.linear is None:
            if self.law_fn is None and self.energy_fn is None:
                raise ModelError(f"{self.kind} '{self.name}': give a {self.modulus_word} or a nonlinear law")
            return
        if isinstance(self.linear, Modulus) or is_numeric_matrix(self.linear):
            self.modulus = (self.linear if isinstance(self.linear, Modulus)
                            else register_matrix(f"{self.name}_{self.modulus_symbol}", self.linear))
            self.lanes = self.modulus.shape[0]
            self.size = 1
        elif isinstance(self.linear, (sp.MatrixBase, list, tuple)):
            mat = sp.Matrix(self.linear)
            if mat.rows != mat.cols:
                raise ModelError(f"{self.kind} '{self.name}': {self.modulus_word} matrix must be square")
            self.modulus = MatrixModulus(mat)
            if self.size is not None and self.size != mat.rows:
                raise ModelError(f"{self.kind} '{self.name}': {self.modulus_word} is {mat.rows}x{mat.rows} "
                                 f"but size={self.size}")
            self.size = mat.rows
        else:
            self.modulus = ScalarModulus(sp.sympify(self.linear))

    modulus_symbol: ClassVar[str] = "K"

    def output(self, x: sp.Matrix) -> sp.Matrix:
        """Integral causality: the co-energy variable (e for C, f for I) from the state."""
        if self.modulus is not None:
            return self._linear_output(x)
        if self.law_fn is not None:
            return _as_column(self.law_fn(x[0] if x.rows == 1 else x), x.rows, f"{self.kind} '{self.name}' law")
        h = sp.sympify(self.energy_fn(x[0] if x.rows == 1 else x))
        return sp.Matrix([sp.diff(h, xi) for xi in x])

    def state_from_output(self, y: sp.Matrix) -> sp.Matrix:
        """Derivative causality: the state as a function of the imposed co-energy variable."""
        if self.modulus is None:
            raise CausalityError(f"{self.kind} '{self.name}' is in derivative causality but its nonlinear law "
                                 f"is a vector law or over lanes, which is not inverted; make it linear or "
                                 f"change the graph")
        if self.modulus.is_numeric:
            raise CausalityError(f"{self.kind} '{self.name}' (a block-level field) is in derivative causality; "
                                 f"this is not eliminated at block level")
        return self._linear_inverse(y)

    def energy(self, x: sp.Matrix) -> sp.Expr:
        if self.modulus is not None:
            return self._linear_energy(x)
        if self.energy_fn is not None:
            return _lane_total([sp.sympify(self.energy_fn(x[0] if x.rows == 1 else x))])
        if x.rows != 1:
            raise ModelError(f"{self.kind} '{self.name}': a vector nonlinear law needs energy=... "
                             f"(the stored energy cannot be integrated from the law)")
        s = sp.Dummy("s")
        law = sp.sympify(self.law_fn(s))
        return _lane_total([sp.integrate(law, (s, 0, x[0]))])

    def symbols_used(self) -> set:
        return self.modulus.free_symbols() if self.modulus is not None else set()


class C(_Storage):
    """Capacitor / spring: stores displacement q. Linear: ``C(name, stiffness=k)`` (e = k q) or
    ``compliance=c`` (e = q / c); a stiffness may be a sympy Matrix or a numeric (sparse) matrix for a field.
    Nonlinear: ``effort=lambda q: ...`` (energy integrated) or ``energy=lambda q: ...`` (e = dH/dq)."""

    kind: ClassVar[str] = "C"
    description: ClassVar[str] = "capacitive storage (q)"
    state_letter: ClassVar[str] = "q"
    modulus_word: ClassVar[str] = "stiffness or compliance"
    modulus_symbol: ClassVar[str] = "K"

    def __init__(self, name: str, stiffness=None, compliance=None, effort: Law | None = None,
                 energy: Law | None = None, size: int | None = None, lanes: int = 1):
        if stiffness is not None and compliance is not None:
            raise ModelError(f"C '{name}': give stiffness or compliance, not both")
        check_finite_law("C", name, "stiffness", stiffness)
        check_finite_law("C", name, "compliance", compliance)
        if compliance is not None:
            c = sp.sympify(compliance)
            if c.is_number and c == 0:
                raise ModelError(f"C '{name}': compliance is zero (it is inverted: e = q / compliance)")
            stiffness = 1 / c
        super().__init__(name, size, lanes, linear=stiffness, law_fn=effort, energy_fn=energy)
        self.compliance = compliance

    def _linear_output(self, q):
        return self.modulus.apply(q)

    def _linear_inverse(self, e):
        return self.modulus.solve(e)

    def _linear_energy(self, q):
        return self.modulus.quadratic(q) / 2


class I(_Storage):
    """Inertia / inductor: stores momentum p. Linear: ``I(name, mass=m)`` (f = p / m), m a scalar, a sympy
    Matrix, or a numeric mass matrix (solved with a factorisation cached once). Nonlinear: ``flow=`` or
    ``energy=`` as for C."""

    kind: ClassVar[str] = "I"
    description: ClassVar[str] = "inertial storage (p)"
    state_letter: ClassVar[str] = "p"
    modulus_word: ClassVar[str] = "mass"
    modulus_symbol: ClassVar[str] = "M"

    def __init__(self, name: str, mass=None, flow: Law | None = None, energy: Law | None = None,
                 size: int | None = None, lanes: int = 1):
        check_finite_law("I", name, "mass", mass)
        if mass is not None and not isinstance(mass, (list, tuple, sp.MatrixBase, np.ndarray, Modulus)) \
                and not sps.issparse(mass):
            m = sp.sympify(mass)
            if m.is_number and m == 0:
                raise ModelError(f"I '{name}': mass is zero (it is inverted: f = p / mass)")
        super().__init__(name, size, lanes, linear=mass, law_fn=flow, energy_fn=energy)

    def _linear_output(self, p):
        return self.modulus.solve(p)

    def _linear_inverse(self, f):
        return self.modulus.apply(f)

    def _linear_energy(self, p):
        return self.modulus.inverse_quadratic(p) / 2


# ----------------------------------------------------------------------------------------------- R
class R(Element):
    """Resistor / damper. Linear: ``R(name, r)`` (e = r f), r a scalar, sympy Matrix or numeric matrix;
    both causalities. Nonlinear: ``effort=lambda f: ...`` (resistance causality) and/or ``flow=lambda e: ...``
    (conductance causality)."""

    kind: ClassVar[str] = "R"
    description: ClassVar[str] = "dissipator"

    def __init__(self, name: str, r=None, effort: Law | None = None, flow: Law | None = None,
                 size: int | None = None, lanes: int = 1):
        super().__init__(name, size, lanes)
        check_finite_law("R", name, "resistance r", r)
        self.r, self.effort_fn, self.flow_fn, self.modulus = r, effort, flow, None

    def prepare(self, register_matrix):
        if self.r is None:
            if self.effort_fn is None and self.flow_fn is None:
                raise ModelError(f"R '{self.name}': give a resistance r or a nonlinear law")
            return
        if isinstance(self.r, Modulus) or is_numeric_matrix(self.r):
            self.modulus = self.r if isinstance(self.r, Modulus) else register_matrix(f"{self.name}_R", self.r)
            self.lanes, self.size = self.modulus.shape[0], 1
        elif isinstance(self.r, (sp.MatrixBase, list, tuple)):
            self.modulus = MatrixModulus(sp.Matrix(self.r))
            self.size = self.modulus.matrix.rows
        else:
            self.modulus = ScalarModulus(sp.sympify(self.r))

    @property
    def accepts_resistance(self) -> bool:
        return self.modulus is not None or self.effort_fn is not None

    @property
    def accepts_conductance(self) -> bool:
        if self.flow_fn is not None:
            return True
        if self.modulus is None:
            return False
        if self.modulus.is_numeric:
            return False
        return not (self.modulus.scalar is not None and self.modulus.scalar.is_number and self.modulus.scalar == 0)

    def effort_of(self, f: sp.Matrix) -> sp.Matrix:
        if self.modulus is not None:
            return self.modulus.apply(f)
        if self.effort_fn is None:
            raise CausalityError(f"R '{self.name}' is in resistance causality but only flow=... was given")
        return _as_column(self.effort_fn(f[0] if f.rows == 1 else f), f.rows, f"R '{self.name}' law")

    def flow_of(self, e: sp.Matrix) -> sp.Matrix:
        if self.flow_fn is not None:
            return _as_column(self.flow_fn(e[0] if e.rows == 1 else e), e.rows, f"R '{self.name}' law")
        if self.modulus is None or not self.accepts_conductance:
            raise CausalityError(f"R '{self.name}' is forced into conductance causality (flow from effort) but "
                                 f"its law cannot be inverted; give flow=... too")
        return self.modulus.solve(e)

    def symbols_used(self) -> set:
        return self.modulus.free_symbols() if self.modulus is not None else set()


# ----------------------------------------------------------------------------------------------- 2-ports
class _TwoPort(Element):
    ports: ClassVar[tuple[int, int | None]] = (2, 2)

    def __init__(self, name: str, modulus=1, size: int | None = None, lanes: int = 1):
        super().__init__(name, size, lanes)
        check_finite_law(type(self).kind, name, "modulus", modulus)
        self.modulus_value, self.modulus = modulus, None

    def prepare(self, register_matrix):
        value = self.modulus_value
        if isinstance(value, Modulus):
            self.modulus = value
        elif is_numeric_matrix(value):
            self.modulus = register_matrix(f"{self.name}_M", value)
        elif isinstance(value, (sp.MatrixBase, list, tuple)):
            self.modulus = MatrixModulus(sp.Matrix(value))
        else:
            self.modulus = ScalarModulus(sp.sympify(value))

    def port_sizes(self) -> tuple[tuple[int | None, int], tuple[int | None, int]] | None:
        """((size1, lanes1), (size2, lanes2)) fixed by a matrix modulus, else None (both ports alike)."""
        return self.modulus.port_sizes(self.lanes)

    @property
    def invertible(self) -> bool:
        return self.modulus.invertible

    def symbols_used(self) -> set:
        return self.modulus.free_symbols()


class TF(_TwoPort):
    """Transformer: ``f2 = M f1``, ``e1 = M^T e2``. A non-square or numeric M is a selection/map used in this
    direction only (flow in at port 1); a square symbolic M also works the other way round."""

    kind: ClassVar[str] = "TF"
    description: ClassVar[str] = "transformer"


class MTF(TF):
    """Modulated transformer: a TF whose modulus depends on states or time."""

    kind: ClassVar[str] = "MTF"
    description: ClassVar[str] = "modulated transformer"


class GY(_TwoPort):
    """Gyrator: ``e2 = G f1``, ``e1 = G^T f2``."""

    kind: ClassVar[str] = "GY"
    description: ClassVar[str] = "gyrator"


class MGY(GY):
    """Modulated gyrator."""

    kind: ClassVar[str] = "MGY"
    description: ClassVar[str] = "modulated gyrator"


# ----------------------------------------------------------------------------------------------- junctions
class Junction(Element):
    ports: ClassVar[tuple[int, int | None]] = (1, None)  # one bond: a free body's junction, zero net effort


class Zero(Junction):
    """0-junction: common effort, flows sum to zero."""

    kind: ClassVar[str] = "0"
    description: ClassVar[str] = "common-effort junction"


class One(Junction):
    """1-junction: common flow, efforts sum to zero."""

    kind: ClassVar[str] = "1"
    description: ClassVar[str] = "common-flow junction"


KINDS: dict[str, type[Element]] = {cls.kind: cls for cls in (Se, Sf, C, I, R, TF, MTF, GY, MGY, Zero, One)}
STORAGE = (C, I)
