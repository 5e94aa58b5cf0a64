"""The BondGraph: elements are networkx nodes, bonds are directed edges in the direction of positive power.

A bond has a size (components per lane) and a lane count; its total size is their product. A vector bond of a
few components is expanded into scalar symbols; a field's vector bond (a numeric matrix law) or a bond inside an
array of components is kept as lanes, one symbol per component standing for a whole numpy array.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any, Iterator

import networkx as nx
import numpy as np
import scipy.sparse as sps
import sympy as sp

from .display import latex_of
from .elements import KINDS, Element, Junction, Modulus, NumericModulus, _TwoPort, is_positive_int
from .errors import ModelError, ParameterError
from .events import Event
from .switches import MAX_SWITCHES, Switch, check_guard
from .names import Namer
from .symbols import placeholder_element, t


def check_name(name: Any, what: str) -> str:
    """A user-chosen name is a non-empty string (any text: it is data, see :mod:`bondgraph.language.names`)."""
    if not isinstance(name, str):
        raise ParameterError(f"a {what} name must be a string, got {type(name).__name__} {name!r}")
    if not name:
        raise ParameterError(f"a {what} name must not be empty")
    return name


def initial_array(name: str, value: Any) -> np.ndarray:
    """An initial state as a float array: numeric and finite, or refused naming the element."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"initial value of '{name}' is not numeric: {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"initial value of '{name}' is not finite: {value!r}")
    return arr


@dataclass
class Bond:
    """A (possibly vector) bond from ``src`` to ``dst``; power is positive in that direction."""

    name: str
    src: str
    dst: str
    size: int = 1  # components per lane
    lanes: int = 1

    @property
    def total_size(self) -> int:
        return self.size * self.lanes

    def label(self) -> str:
        return f"bond '{self.name}' ({self.src} -> {self.dst})"


@dataclass
class Parameter:
    """A named model parameter: a sympy symbol bound to a numeric value, overridable at run time."""

    name: str
    symbol: sp.Symbol
    value: Any
    lanes: int = 1  # > 1: a per-instance array


@dataclass
class NumericMatrix:
    """A numeric field or map kept at block level; lives in the generated module's sidecar ``.npz``."""

    name: str
    symbol: sp.Symbol
    value: Any  # scipy.sparse CSR matrix or ndarray
    symmetric: bool
    structure: str | None = None  # a known structure, e.g. "kron3" (= kron(S, I3)), for the code generator


class BondGraph:
    """A multibond graph under construction. Build it with :meth:`add` and :meth:`connect`, then compile."""

    def __init__(self, name: str):
        self.name = check_name(name, "bond graph")
        self.namer = Namer()  # identifiers of parameters and matrices (the equations layer continues it)
        self.nx = nx.MultiDiGraph()
        self.bonds: dict[str, Bond] = {}
        self._bonds_at: dict[str, list[Bond]] = {}
        self.parameters: dict[str, Parameter] = {}
        self.matrices: dict[str, NumericMatrix] = {}
        self.outputs: dict[str, Any] = {}
        self.scene: dict[str, Any] = {}
        self.initial: dict[str, Any] = {}
        self.tables: dict[str, dict[str, Any]] = {}
        self.static_outputs: list[str] = []
        self.requirements: list[tuple[Any, str, str]] = []  # (parameter expression, ">"|">="|"!=", message)
        self.kinematic: dict[str, tuple[np.ndarray, list]] = {}  # name -> (initial, rates)  # named numeric tables for the generated module
        self.events: dict[str, Event] = {}  # name -> guard and jump (switched bond graphs)
        self.switches: dict[str, Switch] = {}  # junction -> its guards (modes, each with its own causality)
        self._prefix: list[str] = []
        self._lanes: list[int] = []

    # ------------------------------------------------------------------------------------ parameters
    def parameter(self, name: str, value: Any) -> sp.Symbol:
        """Register a parameter and return its symbol; its value can be overridden in ``Model(**overrides)``."""
        if name in self.parameters:
            raise ParameterError(f"parameter '{name}' is declared twice")
        check_name(name, "parameter")
        arr = np.asarray(value)
        if arr.dtype.kind not in "biuf":
            raise ParameterError(f"parameter '{name}' = {value!r} is not numeric")
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"parameter '{name}' = {value!r} is not finite")
        sym = sp.Symbol(self.namer.fresh(name), real=True)
        lanes = arr.size if arr.ndim == 1 else 1
        if arr.ndim > 1:
            raise ParameterError(f"parameter '{name}' must be a scalar or a 1-D array")
        stored = float(arr) if arr.ndim == 0 else arr.astype(float)
        self.parameters[name] = Parameter(name, sym, stored, lanes)
        return sym

    def parameters_from(self, /, **values: Any) -> list[sp.Symbol]:
        """Register several parameters at once: ``m, k = g.parameters_from(m=m, k=k)``."""
        return [self.parameter(name, value) for name, value in values.items()]

    def matrix(self, name: str, value: Any, *, symmetric: bool | None = None, structure: str | None = None
               ) -> Modulus:
        """Register a numeric matrix (dense or sparse) and return it as a block-level operator. A caller that
        knows the matrix is symmetric, or has a structure such as "kron3", may say so (it is not re-checked)."""
        check_name(name, "matrix")
        if name in self.matrices:
            raise ModelError(f"matrix '{name}' is declared twice")
        mat = sps.csr_matrix(value, dtype=float) if (sps.issparse(value) or np.asarray(value).size > 0) else None
        if mat is None or mat.ndim != 2:
            raise ModelError(f"matrix '{name}' must be 2-D")
        mat.sort_indices()
        if not np.all(np.isfinite(mat.data)):
            raise ModelError(f"matrix '{name}' has non-finite entries")
        if symmetric is None:
            symmetric = mat.shape[0] == mat.shape[1] and abs(mat - mat.T).max() <= 1e-12 * max(abs(mat).max(), 1e-300)
        sym = sp.Symbol(self.namer.fresh(name))
        self.matrices[name] = NumericMatrix(name, sym, mat, bool(symmetric), structure)
        sym_T = sym
        if not symmetric:
            name_T = name + "_T"
            if name_T in self.matrices:
                raise ModelError(f"matrix '{name_T}' is declared twice (the transpose of '{name}' is named so)")
            sym_T = sp.Symbol(self.namer.fresh(name_T))
            self.matrices[name_T] = NumericMatrix(name_T, sym_T, mat.T.tocsr(), False)
        return NumericModulus(((sp.S.One, sym, sym_T),), mat.shape)

    # ------------------------------------------------------------------------------------ structure
    def add(self, element: Element) -> Element:
        """Add an element (inside :meth:`array` it becomes one array of components)."""
        if not isinstance(element, Element) or type(element).kind not in KINDS:
            raise ModelError(f"unknown element kind {type(element).__name__!r} for {element!r}")
        if not isinstance(element.name, str):
            raise ModelError(f"an element name must be a string, got {type(element.name).__name__} "
                             f"{element.name!r} ({element.kind} element)")
        if self._prefix:
            element.name = ".".join(self._prefix + [element.name])
            element.lanes = self._lanes[-1]
        if not element.name:
            raise ModelError(f"an element needs a non-empty name ({element.kind} element)")
        if element.name in self.nx:
            raise ModelError(f"duplicate element name '{element.name}'")
        element.prepare(self.matrix)
        modulus = getattr(element, "modulus", None)
        if element.kind in ("C", "I") and modulus is not None and modulus.terms:
            for _, op, _ in modulus.terms:
                if not next(m for m in self.matrices.values() if m.symbol == op).symmetric:
                    raise ModelError(f"{element.kind} '{element.name}': a storage field's matrix must be "
                                     f"symmetric (its energy is q.K q / 2)")
        self.nx.add_node(element.name, element=element)
        return element

    def connect(self, src: str | Element, dst: str | Element, size: int | None = None,
                name: str | None = None) -> Bond:
        """Add a bond from ``src`` to ``dst`` (power positive that way)."""
        src_name = self._resolve(src)
        dst_name = self._resolve(dst)
        if size is not None and not is_positive_int(size):
            raise ModelError(f"bond {src_name} -> {dst_name}: size must be a positive integer, got {size!r}")
        for end in (src_name, dst_name):
            if end not in self.nx:
                raise ModelError(f"bond {src_name} -> {dst_name}: no element named '{end}'")
        if src_name == dst_name:
            raise ModelError(f"bond {src_name} -> {dst_name} joins an element to itself")
        if name is None:
            name = f"{src_name}->{dst_name}"
            k = 2
            while name in self.bonds:
                name, k = f"{src_name}->{dst_name}#{k}", k + 1
        if name in self.bonds:
            raise ModelError(f"duplicate bond name '{name}'")
        bond = Bond(name, src_name, dst_name, size or 0, 0)
        self.bonds[name] = bond
        self._bonds_at.setdefault(src_name, []).append(bond)
        self._bonds_at.setdefault(dst_name, []).append(bond)
        self.nx.add_edge(src_name, dst_name, key=name, bond=bond)
        return bond

    def chain(self, *elements: str | Element, size: int | None = None) -> list[Bond]:
        """Connect a path of elements in order: ``g.chain('a', 'j', 'b')`` adds a->j and j->b."""
        return [self.connect(a, b, size=size) for a, b in zip(elements, elements[1:])]

    @contextlib.contextmanager
    def array(self, name: str, count: int) -> Iterator[BondGraph]:
        """Declare an array of ``count`` identical components: elements added inside are named
        ``<name>.<element>`` and are evaluated vectorized over the index set (one lane per instance)."""
        if not isinstance(count, (int, np.integer)) or count < 1:
            raise ModelError(f"array '{name}': count must be a positive integer, got {count!r}")
        self._prefix.append(name)
        self._lanes.append(int(count))
        try:
            yield self
        finally:
            self._prefix.pop()
            self._lanes.pop()

    def _resolve(self, ref: str | Element) -> str:
        name = ref.name if isinstance(ref, Element) else ref
        if self._prefix and isinstance(ref, str) and name not in self.nx:
            scoped = ".".join(self._prefix + [name])
            if scoped in self.nx:
                return scoped
        return name

    def kinematic_state(self, name: str, initial: Any, rate: Any) -> None:
        """A state that stores no energy and has no bond: its rate is an expression of other states (through
        ``state(...)`` placeholders), parameters and time, e.g. a body's position or its orientation
        quaternion. ``state(name, size)`` refers to it in laws and moduli."""
        if name in self.kinematic or name in self.nx:
            raise ModelError(f"kinematic state '{name}' clashes with an element or another state")
        rate = list(rate) if isinstance(rate, (list, tuple, sp.MatrixBase)) else [rate]
        init = np.atleast_1d(np.asarray(initial, dtype=float))
        if init.size != len(rate):
            raise ModelError(f"kinematic state '{name}': {init.size} initial values for {len(rate)} rates")
        self.kinematic[name] = (init, [sp.sympify(r) for r in rate])

    def event(self, name: str, element: str | Element, guard: Any, jump: dict[str, Any]) -> Event:
        """A state event of ``element``: when ``guard`` (relations of ``state(...)`` placeholders, parameters
        and time, joined by ``&``) becomes true, each state named in ``jump`` takes its new value, an expression
        of the state just before (e.g. an impact: ``{"ball": -e * state("ball")}``)."""
        name = check_name(name, "event")
        if name in self.events:
            raise ModelError(f"event '{name}' is declared twice")
        owner = self._resolve(element)
        if not isinstance(owner, str) or (owner not in self.nx and owner not in self.kinematic):
            raise ModelError(f"event '{name}': no element named {owner!r}")
        if not isinstance(jump, dict) or not jump:
            raise ModelError(f"event '{name}' ({owner}): jump must be a dict of state name -> new value")
        event = Event(name, owner, sp.sympify(guard), {self._resolve(k): sp.sympify(v) for k, v in jump.items()})
        event.conditions()
        self.events[name] = event
        return event

    def switch(self, junction: str | Element, *, on: Any, off: Any, initially: bool = True) -> Switch:
        """Make the 0- or 1-junction ``junction`` switched: it turns off when ``off`` becomes true and on when
        ``on`` does (each one relation of ``effort(bond)``, ``flow(bond)``, ``state(...)``, parameters and
        time, read in the mode it is evaluated in). Off, a 1-junction holds every bond's flow at zero and a
        0-junction every bond's effort; the compiler derives each mode, and the jump into a mode that
        constrains a storage element (derivative causality) keeps the momenta and charges that mode conserves."""
        name = self._resolve(junction)
        if not isinstance(name, str) or name not in self.nx:
            raise ModelError(f"switch: no element named {name!r}")
        el = self.element(name)
        if not isinstance(el, Junction):
            raise ModelError(f"switch '{name}': {el.kind} '{name}' is not a 0- or 1-junction")
        if el.lanes != 1:
            raise ModelError(f"switch '{name}': a junction inside an array cannot be switched yet")
        if name in self.switches:
            raise ModelError(f"switch '{name}' is declared twice")
        if len(self.switches) >= MAX_SWITCHES:
            raise ModelError(f"switch '{name}': at most {MAX_SWITCHES} switched junctions (2^n modes are derived)")
        if not isinstance(initially, bool):
            raise ModelError(f"switch '{name}': initially must be True (on) or False (off), got {initially!r}")
        made = Switch(name, el.kind, check_guard(name, "on", on), check_guard(name, "off", off), initially)
        self.switches[name] = made
        return made

    def set_initial(self, element: str | Element, value: Any) -> None:
        """Initial state of a storage element (default zero). An element added later is checked by
        :meth:`validate`; one that exists is checked now."""
        name = self._resolve(element)
        if not isinstance(name, str):
            raise ModelError(f"set_initial: an element name must be a string, got {type(name).__name__} {name!r}")
        initial_array(name, value)
        if name in self.nx:
            self._check_initial(name)
        self.initial[name] = value

    def _check_initial(self, name: str) -> None:
        from .elements import STORAGE

        if name not in self.nx:
            hint = " (a kinematic state takes its initial value in kinematic_state)" if name in self.kinematic else ""
            raise ModelError(f"set_initial('{name}'): no element named '{name}'{hint}")
        el = self.element(name)
        if not isinstance(el, STORAGE):
            raise ModelError(f"set_initial('{name}'): {el.kind} '{name}' has no state (only C and I elements do)")

    def output(self, name: str, expr: Any) -> None:
        """A named output computed alongside the simulation: a sympy expression (or list of them) of states,
        time, and the ``effort``/``flow`` placeholders of bonds."""
        if name in self.static_outputs:
            raise ModelError(f"output '{name}': the name is already a static output")
        self.outputs[name] = expr

    def require(self, expr: Any, relation: str, message: str) -> None:
        """A condition on parameters (``expr relation 0``), checked at compile time and in ``Model(...)``:
        a violating value is refused with ``message``."""
        if relation not in (">", ">=", "!="):
            raise ModelError(f"require: relation must be '>', '>=' or '!=', got {relation!r}")
        known = {p.symbol for p in self.parameters.values()}
        stray = sorted(str(s) for s in sp.sympify(expr).free_symbols if s not in known)
        if stray:
            raise ModelError(f"require({message!r}): {', '.join(stray)} not a parameter of this graph "
                             f"(declare it with g.parameter first)")
        self.requirements.append((expr, relation, message))

    def static_output(self, name: str, table: dict[str, Any]) -> None:
        """A constant output (e.g. node coordinates): the table's columns side by side, (n_rows, n_columns)."""
        if name in self.outputs or name in self.tables:
            raise ModelError(f"static output '{name}': the name is already an output or a table")
        self.tables[name] = table
        self.static_outputs.append(name)

    # ------------------------------------------------------------------------------------ queries
    def element(self, name: str) -> Element:
        return self.nx.nodes[name]["element"]

    @property
    def elements(self) -> list[Element]:
        return [data["element"] for _, data in self.nx.nodes(data=True)]

    def bonds_of(self, name: str) -> list[Bond]:
        """Bonds at an element, in insertion order."""
        return list(self._bonds_at.get(name, ()))

    # ------------------------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Check ports, sizes and parameters; raise ModelError/ParameterError with a one-line message."""
        for el in self.elements:
            bonds = self.bonds_of(el.name)
            low, high = type(el).ports
            if len(bonds) < low:
                what = "is not connected" if not bonds else f"has {len(bonds)} bond(s) but needs {low}"
                raise ModelError(f"{el.kind} '{el.name}' {what} (dangling port)")
            if high is not None and len(bonds) > high:
                raise ModelError(f"{el.kind} '{el.name}' has {len(bonds)} bonds but takes {high} "
                                 f"(over-connected port)")
            if isinstance(el, _TwoPort):
                ins = [b for b in bonds if b.dst == el.name]
                if len(ins) != 1:
                    raise ModelError(f"{el.kind} '{el.name}' needs one bond in (port 1) and one out (port 2); "
                                     f"it has {len(ins)} in")
        for name in self.initial:
            self._check_initial(name)
        self._infer_sizes()
        self._check_symbols()

    def _infer_sizes(self) -> None:
        """Propagate bond sizes and lane counts through junctions and 2-ports; report mismatches."""
        spec: dict[str, tuple[int | None, int | None]] = {}  # bond -> (size, lanes), None = unknown

        def merge(bond: Bond, size: int | None, lanes: int | None, why: str) -> bool:
            old_size, old_lanes = spec.get(bond.name, (bond.size or None, None))
            for old, new, word in ((old_size, size, "size"), (old_lanes, lanes, "lane count")):
                if old is not None and new is not None and old != new:
                    raise ModelError(f"{word} mismatch on {bond.label()}: {old} from one end, {new} from {why}")
            merged = (old_size if old_size is not None else size, old_lanes if old_lanes is not None else lanes)
            changed = merged != spec.get(bond.name)
            spec[bond.name] = merged
            return changed

        for bond in self.bonds.values():
            spec[bond.name] = (bond.size or None, None)
        # Elements fix their own bonds' sizes; junctions and scalar 2-ports pass them through.
        for el in self.elements:
            sizes = el.port_sizes() if isinstance(el, _TwoPort) else None
            for bond in self.bonds_of(el.name):
                if sizes is not None:
                    size, lanes = sizes[0] if bond.dst == el.name else sizes[1]
                    if size is None:  # a broadcast: the size comes from the neighbours
                        merge(bond, None, lanes, f"{el.kind} '{el.name}'")
                        continue
                    merge(bond, size, lanes, f"{el.kind} '{el.name}'")
                elif not isinstance(el, Junction):
                    merge(bond, el.size, el.lanes, f"{el.kind} '{el.name}'")
        changed = True
        while changed:
            changed = False
            for el in self.elements:
                if isinstance(el, Junction) or (isinstance(el, _TwoPort) and el.port_sizes() is None):
                    shared = (0, 1)  # size and lane count are the same on all its bonds
                elif isinstance(el, _TwoPort) and el.modulus.broadcast:
                    shared = (0,)  # a broadcast keeps the size and changes the lane count
                else:
                    continue
                bonds = self.bonds_of(el.name)
                for attr in shared:
                    known = {spec[b.name][attr] for b in bonds} - {None}
                    if len(known) > 1:
                        word = "size" if attr == 0 else "lane count"
                        detail = ", ".join(f"{b.name}={spec[b.name][attr]}" for b in bonds
                                           if spec[b.name][attr] is not None)
                        raise ModelError(f"{word} mismatch at {el.kind} '{el.name}': {detail}")
                    if known:
                        value = known.pop()
                        for b in bonds:
                            new = (value, spec[b.name][1]) if attr == 0 else (spec[b.name][0], value)
                            if spec[b.name] != new:
                                spec[b.name] = new
                                changed = True
        for bond in self.bonds.values():
            size, lanes = spec[bond.name]
            bond.size, bond.lanes = size or 1, lanes or 1
        for el in self.elements:
            if isinstance(el, (Junction, _TwoPort)):
                continue
            bond = self.bonds_of(el.name)[0]
            el.size = el.size or bond.size
            if el.lanes != bond.lanes:
                raise ModelError(f"lane count mismatch on {bond.label()}: {el.kind} '{el.name}' has {el.lanes}")

    def _check_symbols(self) -> None:
        known = {p.symbol for p in self.parameters.values()} | {m.symbol for m in self.matrices.values()} | {t}
        for name, (_, rates) in self.kinematic.items():
            for sym in set().union(*[r.free_symbols for r in rates]):
                if sym not in known and placeholder_element(sym) is None:
                    raise ParameterError(f"kinematic state '{name}' uses '{sym}', which is not a declared "
                                         f"parameter")
        for el in self.elements:
            for sym in el.symbols_used():
                if sym in known or placeholder_element(sym) is not None:
                    continue
                raise ParameterError(f"{el.kind} '{el.name}' uses '{sym}', which is not a declared parameter "
                                     f"(declare it with g.parameter)")

    def summary(self) -> str:
        kinds: dict[str, int] = {}
        for el in self.elements:
            kinds[el.kind] = kinds.get(el.kind, 0) + 1
        # junction kinds are the digits 0 and 1: "2 1" would read as a number
        parts = ", ".join(f"{n} {k + '-junction' if k in ('0', '1') else k}" for k, n in sorted(kinds.items()))
        return f"BondGraph '{self.name}': {len(self.elements)} elements ({parts}), {len(self.bonds)} bonds"

    def __repr__(self) -> str:
        return f"<{self.summary()}>"

    def _repr_latex_(self) -> str | None:
        """Jupyter shows a graph as a table of its elements, their sizes and bonds, and its parameters."""
        return latex_of(self)
