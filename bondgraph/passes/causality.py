"""Sequential causality assignment (SCAP) with integral-causality preference.

Order of seeding: sources (required), fixed-direction transformers (a non-square or numeric modulus maps
flow one way only), storage in integral causality (preferred), resistors (arbitrary: where a resistor's
causality has to be chosen, an algebraic loop may follow), and finally any bond still open. After each seed,
the constraint of every junction and 2-port is propagated. A storage element that propagation forces into the
other causality is in derivative causality; the equations layer eliminates it or reports it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from ..language.elements import GY, R, Junction, One, Se, Sf, Zero, _Storage, _TwoPort
from ..language.errors import CausalityError
from ..language.graph import Bond, BondGraph


@dataclass
class CausalityResult:
    """Who sets the effort on each bond (the other end sets the flow), and what that means per element."""

    effort_by: dict[str, str]  # bond name -> element name that sets its effort
    origin: dict[str, str]  # bond name -> the seed element whose choice fixed it
    storage: dict[str, str] = field(default_factory=dict)  # element -> "integral" | "derivative"
    resistors: dict[str, str] = field(default_factory=dict)  # element -> "resistance" | "conductance"
    arbitrary: list[str] = field(default_factory=list)  # resistors whose causality was chosen freely

    @property
    def derivative(self) -> list[str]:
        return [name for name, kind in self.storage.items() if kind == "derivative"]

    def report(self, graph: BondGraph) -> str:
        """Per-bond causality report (the ``check`` command prints it)."""
        lines = [graph.summary(), "", "Bond causality (stroke at the end that receives effort):"]
        width = max((len(b.name) for b in graph.bonds.values()), default=4)
        for bond in graph.bonds.values():
            setter = self.effort_by[bond.name]
            stroke = bond.dst if setter == bond.src else bond.src
            size = f"{bond.size}" + (f"x{bond.lanes} lanes" if bond.lanes > 1 else "")
            lines.append(f"  {bond.name:<{width}}  size {size:<10} effort by {setter:<16} stroke at {stroke}"
                         f"  (fixed by {self.origin[bond.name]})")
        lines.append("")
        lines.append("Storage: " + (", ".join(f"{k} {v}" for k, v in self.storage.items()) or "none"))
        lines.append("Resistors: " + (", ".join(f"{k} {v}" for k, v in self.resistors.items()) or "none"))
        if self.derivative:
            lines.append("Derivative causality (dependent storage, eliminated): " + ", ".join(self.derivative))
        if self.arbitrary:
            lines.append("Resistor causality chosen arbitrarily (possible algebraic loop): "
                         + ", ".join(self.arbitrary))
        return "\n".join(lines)


class _Assigner:
    def __init__(self, graph: BondGraph):
        self.g = graph
        self.effort_by: dict[str, str] = {}
        self.origin: dict[str, str] = {}
        self.bonds_at = {el.name: graph.bonds_of(el.name) for el in graph.elements}
        self.queue: deque[str] = deque()
        self.seed = ""

    @staticmethod
    def other(bond: Bond, name: str) -> str:
        return bond.dst if bond.src == name else bond.src

    def describe(self, bond: Bond) -> str:
        return f"{bond.label()}, fixed by '{self.origin[bond.name]}'"

    def assign(self, bond: Bond, setter: str, why: str) -> None:
        current = self.effort_by.get(bond.name)
        if current == setter:
            return
        if current is not None:
            raise CausalityError(f"causal conflict on {bond.label()}: {why} needs its effort set by '{setter}', "
                                 f"but '{self.origin[bond.name]}' already made '{current}' set it")
        self.effort_by[bond.name] = setter
        self.origin[bond.name] = self.seed
        for end in (bond.src, bond.dst):
            el = self.g.element(end)
            if isinstance(el, (Junction, _TwoPort)):
                self.queue.append(end)

    def run_queue(self) -> None:
        while self.queue:
            self.propagate(self.queue.popleft())

    def propagate(self, name: str) -> None:
        el = self.g.element(name)
        bonds = self.bonds_at[name]
        done = [b for b in bonds if b.name in self.effort_by]
        open_ = [b for b in bonds if b.name not in self.effort_by]
        if isinstance(el, Zero):
            # exactly one bond brings the effort in (its effort set by the neighbour)
            inward = [b for b in done if self.effort_by[b.name] != name]
            if len(inward) > 1:
                a, b = inward[:2]
                raise CausalityError(f"causal conflict at 0-junction '{name}': efforts imposed through both "
                                     f"{self.describe(a)} and {self.describe(b)}")
            if inward:
                for b in open_:
                    self.assign(b, name, f"0-junction '{name}'")
            elif len(open_) == 1:
                self.assign(open_[0], self.other(open_[0], name), f"0-junction '{name}'")
            elif not open_:
                raise CausalityError(f"causal conflict at 0-junction '{name}': no bond imposes its effort")
        elif isinstance(el, One):
            # exactly one bond brings the flow in: on it the junction sets the effort
            strong = [b for b in done if self.effort_by[b.name] == name]
            if len(strong) > 1:
                a, b = strong[:2]
                raise CausalityError(f"causal conflict at 1-junction '{name}': flows imposed through both "
                                     f"{self.describe(a)} and {self.describe(b)}")
            if strong:
                for b in open_:
                    self.assign(b, self.other(b, name), f"1-junction '{name}'")
            elif len(open_) == 1:
                self.assign(open_[0], name, f"1-junction '{name}'")
            elif not open_:
                raise CausalityError(f"causal conflict at 1-junction '{name}': no bond imposes its flow")
        elif isinstance(el, _TwoPort):
            port1 = next(b for b in bonds if b.dst == name)
            port2 = next(b for b in bonds if b.src == name)
            gyrator = isinstance(el, GY)
            if port1.name in self.effort_by and port2.name in self.effort_by:
                sets1 = self.effort_by[port1.name] == name
                sets2 = self.effort_by[port2.name] == name
                if (sets1 != sets2) if gyrator else (sets1 == sets2):
                    rule = ("sets the efforts on both ports or on neither" if gyrator
                            else "sets the effort on exactly one port")
                    raise CausalityError(f"causal conflict at {el.kind} '{name}': it {rule}, but "
                                         f"{self.describe(port1)} and {self.describe(port2)} disagree")
            for known, unknown in ((port1, port2), (port2, port1)):
                if known.name in self.effort_by and unknown.name not in self.effort_by:
                    sets_known = self.effort_by[known.name] == name
                    sets_unknown = sets_known if gyrator else not sets_known
                    self.assign(unknown, name if sets_unknown else self.other(unknown, name),
                                f"{el.kind} '{name}'")
            if not gyrator and not el.invertible and port1.name in self.effort_by:
                if self.effort_by[port1.name] != name:
                    raise CausalityError(f"causal conflict at {el.kind} '{name}': its modulus only maps flow from "
                                         f"port 1 ({port1.name}) to port 2, but {self.describe(port1)} "
                                         f"imposes effort on port 1")


def assign_causality(graph: BondGraph) -> CausalityResult:
    """Run SCAP on a validated graph; raise CausalityError naming the elements in a conflict."""
    a = _Assigner(graph)
    elements = graph.elements
    result = CausalityResult(a.effort_by, a.origin)

    def seed(name: str, bond: Bond, setter: str, why: str) -> None:
        if bond.name in a.effort_by:
            return
        a.seed = name
        a.assign(bond, setter, why)
        a.run_queue()

    for el in elements:  # sources: required causality
        if isinstance(el, (Se, Sf)):
            bond = a.bonds_at[el.name][0]
            setter = el.name if isinstance(el, Se) else a.other(bond, el.name)
            if bond.name in a.effort_by and a.effort_by[bond.name] != setter:
                other = graph.element(a.other(bond, el.name))
                raise CausalityError(f"causal conflict at {other.kind} '{other.name}': {el.kind} '{el.name}' "
                                     f"cannot impose its {'effort' if isinstance(el, Se) else 'flow'} on "
                                     f"{bond.label()}, because '{a.origin[bond.name]}' already does")
            seed(el.name, bond, setter, f"{el.kind} '{el.name}'")
    for el in elements:  # maps that work one way only
        if isinstance(el, _TwoPort) and not isinstance(el, GY) and not el.invertible:
            port1 = next(b for b in a.bonds_at[el.name] if b.dst == el.name)
            seed(el.name, port1, el.name, f"{el.kind} '{el.name}'")
    for el in elements:  # storage: integral causality preferred
        if isinstance(el, _Storage):
            bond = a.bonds_at[el.name][0]
            integral_setter = el.name if el.kind == "C" else a.other(bond, el.name)
            seed(el.name, bond, integral_setter, f"{el.kind} '{el.name}'")
    # resistors: those whose law works one way only first, so a free choice never takes their causality away
    resistors = [el for el in elements if isinstance(el, R)]
    resistors.sort(key=lambda el: el.accepts_resistance and el.accepts_conductance)
    for el in resistors:
        bond = a.bonds_at[el.name][0]
        if bond.name not in a.effort_by:
            result.arbitrary.append(el.name)
            prefer_resistance = el.accepts_resistance
            seed(el.name, bond, el.name if prefer_resistance else a.other(bond, el.name), f"R '{el.name}'")
        mode = "resistance" if a.effort_by[bond.name] == el.name else "conductance"
        if mode == "resistance" and not el.accepts_resistance:
            raise CausalityError(f"R '{el.name}' is forced into resistance causality (effort from flow) "
                                 f"but only flow=... was given")
        if mode == "conductance" and not el.accepts_conductance:
            raise CausalityError(f"R '{el.name}' is forced into conductance causality (flow from effort) "
                                 f"but its law cannot be inverted; give flow=... too")
        result.resistors[el.name] = mode
    for bond in graph.bonds.values():  # what is left: junction structure between junctions
        if bond.name not in a.effort_by:
            seed(bond.src, bond, bond.src, f"open {bond.label()}")
    # storage causality must be read after all propagation
    for el in elements:
        if isinstance(el, _Storage):
            bond = a.bonds_at[el.name][0]
            integral_setter = el.name if el.kind == "C" else a.other(bond, el.name)
            result.storage[el.name] = "integral" if a.effort_by[bond.name] == integral_setter else "derivative"
    return result
