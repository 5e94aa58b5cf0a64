"""The model as C99 statements: the backend of an FMU (and of a compiled rhs), from the same prepared
expressions as the Python module (codegen/generator.py's ModelCode: hoisted constants, folded zeros, shared
subexpressions).

An expression over lanes becomes one loop over its entries ``i``; a block operator inside it (a sparse
product, a sum over lanes) is taken out first into a work array or a scalar, so that every loop body is
element-wise. Consecutive loops over as many lanes are then fused into one (Statements.lines), and an array
only that loop reads becomes a local of its body. Work arrays live in the model's struct, allocated once;
nothing is allocated per call.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from bondgraph.language.errors import ModelError
from bondgraph.language.names import c_comment, c_string, escape, one_line
from bondgraph.language.symbols import Broadcast, LaneMax, LaneMin, LaneSum, MatVec, Solve
from bondgraph.passes import EquationSystem

from .cprinter import BLOCK_OPERATORS, PREFIX, CPrinter, c_name
from .dormant import find_gate
from .optimize import Full
from .tolerances import state_scales


def _names(expr) -> set[str]:
    """The C names an expression reads (for the order of statements only: every symbol, prefixed)."""
    return {PREFIX + sym.name for sym in sp.sympify(expr).free_symbols}


@dataclass
class _Item:
    """One statement of a function body: a plain line (``kind`` "line", never moved), an element's comment,
    a scalar statement or a block operator's call ("scalar", "call": lines that may move before a loop they
    do not depend on), or one loop body over ``n`` entries ("loop": element-wise, entry i reads entry i)."""

    kind: str
    text: str
    reads: set = field(default_factory=set)
    writes: set = field(default_factory=set)
    n: int | None = None
    note: str = ""
    accumulates: set = field(default_factory=set)  # the scalars a loop sums into (complete after the loop)
    comment: str | None = None
    # a loop body's parts, for a dormant lanes' body (codegen/dormant.py): its value, the lane signal it
    # assigns (None: a rate or a reduction), "=" or the reduction's operator, and its C with {v} for the value
    expr: object = None
    target: object = None
    op: str = "="
    fmt: str | None = None
    local: bool = False  # set by render: the target is a local of its fused loop


@dataclass
class _Loop:
    n: int
    body: list = field(default_factory=list)
    reads: set = field(default_factory=set)
    writes: set = field(default_factory=set)
    accumulates: set = field(default_factory=set)


@dataclass
class Statements:
    """The statements of one function body, and its lines of C (:attr:`lines`): consecutive loops over the
    same number of entries are fused into one loop (their bodies in order, commented by element), and a
    scalar or a block operator's call that no loop before it feeds is moved above that loop, so that a
    chain of element-wise lane assignments runs as one sweep over the lanes. Each entry's arithmetic is
    unchanged: a fused body computes entry i exactly as the separate loops did."""

    items: list = field(default_factory=list)
    fuse: bool = True
    keep: bool = False  # every array stored (a function whose arrays other functions read: the constants)
    gating: object = None  # (n, the loop's statements) -> its dormant lanes' Gate or None (codegen/dormant.py)

    def add(self, line: str) -> None:
        self.items.append(_Item("line", line))

    def comment(self, text: str) -> None:
        self.items.append(_Item("comment", text))

    def scalar(self, line: str, reads: set, writes: set) -> None:
        self.items.append(_Item("scalar", line, set(reads), set(writes)))

    def call(self, line: str, reads: set, writes: set) -> None:
        self.items.append(_Item("call", line, set(reads), set(writes)))

    def loop(self, n: int, body: str, reads: set, writes: set, note: str = "", accumulates=(), expr=None,
             target=None, op: str = "=", fmt: str | None = None) -> None:
        self.items.append(_Item("loop", body, set(reads), set(writes), int(n), note, set(accumulates),
                                expr=expr, target=target, op=op, fmt=fmt))

    def prune(self, is_result) -> None:
        """Drop the statements whose values reach no result (``is_result(name)`` of what a statement writes),
        going backward: a function that needs a few signals computes those only."""
        needed: set = set()
        kept = []
        for item in reversed(self.items):
            if item.kind in ("scalar", "call", "loop") and not any(is_result(w) for w in item.writes) \
                    and not item.writes & needed:
                continue
            needed |= item.reads
            kept.append(item)
        self.items = kept[::-1]

    def _blocks(self) -> list:
        """The items in their final order, each loop joined with the loops fused into it (a _Loop)."""
        blocks: list = []
        pending: list[_Loop] = []

        def flush():
            if pending:
                blocks.append(pending.pop())

        comment = None
        for item in self.items:
            if item.kind == "comment":
                comment = item.text
                continue
            item.comment = comment
            loop = pending[0] if pending else None
            if item.kind == "loop":
                if self.fuse and loop is not None and loop.n == item.n and not item.reads & loop.accumulates:
                    loop.body.append(item)
                else:
                    flush()
                    pending.append(_Loop(item.n, [item]))
                    loop = pending[0]
                loop.reads |= item.reads
                loop.writes |= item.writes
                loop.accumulates |= item.accumulates
            else:
                if item.kind not in ("scalar", "call") or (loop is not None and (
                        item.reads & loop.writes or item.writes & (loop.reads | loop.writes))):
                    flush()
                blocks.append(item)
        flush()
        return blocks

    def render(self) -> tuple[list[str], set[str]]:
        """(the lines of C, the work arrays that became locals): an array that one fused loop writes and only
        that loop reads is a local of the loop's body, entry i's value held in a register, not stored."""
        blocks = self._blocks()
        read_by: dict[str, set[int]] = {}
        for k, block in enumerate(blocks):
            for name in block.reads:
                read_by.setdefault(name, set()).add(k)
        local: set[str] = set()
        for k, block in enumerate([] if self.keep else blocks):
            if isinstance(block, _Loop) and len(block.body) > 1:
                local |= {item.text.split("[", 1)[0] for item in block.body
                          if not item.accumulates and item.text.startswith(PREFIX) and item.writes
                          and read_by.get(next(iter(item.writes)), set()) <= {k}}
        pattern = re.compile("|".join(re.escape(n) + r"\[i\]" for n in sorted(local))) if local else None

        def localised(text: str) -> str:
            if pattern is None:
                return text
            head = text.split(" = ", 1)[0]
            if head.endswith("[i]") and head[:-3] in local:
                text = "const double " + head[:-3] + " = " + text.split(" = ", 1)[1]
            return pattern.sub(lambda m: m.group(0)[:-3], text)

        out: list[str] = []
        shown = None  # the element comment last printed at the top level
        for block in blocks:
            if not isinstance(block, _Loop):
                if block.comment is not None and block.comment != shown:
                    out.append(block.comment)
                    shown = block.comment
                out.append(block.text)
                continue
            head = f"for (i = 0; i < {block.n}; i++)"
            if len(block.body) == 1:
                item = block.body[0]
                if item.comment is not None and item.comment != shown:
                    out.append(item.comment)
                    shown = item.comment
                out.append(f"{head} {item.text}" + (f"  {item.note}" if item.note else ""))
                continue
            out.append(head + " {")
            gate = self._gate(block, local)
            if gate is None:
                self._body(out, block.body, [item.text for item in block.body], localised, "    ")
            else:
                out.append(f"    if ({gate.condition}) {{  /* a dormant lane (codegen/dormant.py) */")
                self._body(out, block.body, [gate.texts[k] for k in range(len(block.body))], localised, "        ")
                out.append("    } else {")
                self._body(out, block.body, [item.text for item in block.body], localised, "        ")
                out.append("    }")
            out.append("}")
            shown = None  # the next statement names its element again
        return out, local

    @staticmethod
    def _body(out: list, items: list, texts: list, localised, indent: str) -> None:
        """A loop's statements (``texts``; None: left out), each element's comment before its first."""
        last = None
        for item, text in zip(items, texts):
            if text is None:
                continue
            if item.comment is not None and item.comment != last:
                out.append(indent + item.comment)
                last = item.comment
            out.append(indent + localised(text) + (f"  {item.note}" if item.note else ""))

    def _gate(self, block: _Loop, local: set):
        """The dormant lanes' Gate of a fused loop, or None."""
        if self.gating is None or any(item.expr is None or item.fmt is None for item in block.body):
            return None
        for item in block.body:
            item.local = item.target is not None and c_name(item.target) in local
        return self.gating(block.n, block.body)

    @property
    def lines(self) -> list[str]:
        return self.render()[0]


class CKernel:
    """C code of one model: struct members, constants, rhs and outputs (see templates/model.c.j2)."""

    def __init__(self, system: EquationSystem, code):
        if system.switched is not None:  # the C integrators switch no modes yet
            junction = system.switched.switches[0].junction
            raise ModelError(f"the C backend has no switched junctions yet: switch '{one_line(junction)}' is "
                             "handled by the Python module only (FMU export and --kernel c take models without one)")
        if system.events:  # the C integrators locate no events yet
            ev = system.events[0]
            raise ModelError(f"the C backend has no events yet: event '{one_line(ev.name)}' ({one_line(ev.element)}) "
                             "is located by the Python module only (FMU export and --kernel c take models without one)")
        self.s = system
        self.code = code
        self.lanes: set = set()  # the symbols that are arrays: exactly those with a size, kept so below
        self.shapes = {m.symbol.name: m.value.shape for m in system.matrices.values()}
        self.matrices = {m.symbol.name: m for m in system.matrices.values()}
        self.sizes: dict[sp.Symbol, int] = dict(system.lanes)
        self.scalar_params = [p for p in system.parameters.values() if p.lanes == 1]
        self.lane_params = [p for p in system.parameters.values() if p.lanes > 1]
        for p in self.lane_params:
            self.sizes[p.symbol] = p.lanes
        self.state_refs: dict[sp.Symbol, tuple[int, int]] = {}  # symbol -> (offset, lanes)
        for block in system.states:
            for sym in block.symbols:
                self.state_refs[sym] = (system.offsets[sym], block.lanes)
                if block.lanes > 1:
                    self.sizes[sym] = block.lanes
        self.lanes.update(self.sizes)
        self.buffers: dict[str, int] = {}  # struct work arrays: C name -> length
        self.scalar_constants: list[str] = []  # struct scalars (hoisted constants)
        self._count = 0
        self.printer = CPrinter(self.lanes)
        self.constants = self._constants()

    # ---------------------------------------------------------------- sizes
    def size_of(self, expr) -> int | None:
        """Entries of a lane expression (None: a scalar), from its structure: a sum over lanes is a scalar
        whatever it sums."""
        expr = sp.sympify(expr)
        if isinstance(expr, sp.Symbol):
            return self.sizes.get(expr)
        if isinstance(expr, (MatVec, Solve)):
            return int(self.shapes[expr.args[0].name][0])
        if isinstance(expr, Broadcast):
            return int(expr.args[1])
        if isinstance(expr, Full):
            return int(expr.args[0])
        if isinstance(expr, (LaneSum, LaneMax, LaneMin)):
            return None
        for arg in expr.args:
            n = self.size_of(arg)
            if n is not None:
                return n
        return None

    def _fresh(self, stem: str) -> sp.Symbol:
        self._count += 1
        return sp.Symbol(f"_c{stem}{self._count}")

    def _buffer(self, sym: sp.Symbol, n: int) -> None:
        self.lanes.add(sym)
        self.sizes[sym] = n
        self.buffers[c_name(sym)] = n

    # ---------------------------------------------------------------- printing
    def expr(self, expr) -> str:
        return self.printer.doprint(expr)

    def lower(self, expr, out: Statements):
        """``expr`` with every block operator computed first (into ``out``) and replaced by its result."""
        expr = sp.sympify(expr)
        if not expr.has(*BLOCK_OPERATORS):
            return expr
        if isinstance(expr, BLOCK_OPERATORS):
            args = [self.lower(a, out) for a in expr.args]
            return self._block(expr, args, out)
        return expr.func(*[self.lower(a, out) for a in expr.args])

    def _block(self, node, args, out: Statements):
        if isinstance(node, (Broadcast,)):
            return args[0]  # a scalar: every loop over lanes spreads it
        if isinstance(node, Full):
            return args[1]
        if isinstance(node, Solve):
            raise ModelError(f"the C backend does not solve with the numeric matrix '{escape(node.args[0])}' "
                             "(a consistent mass matrix) yet: use a lumped mass")
        if isinstance(node, MatVec):
            name = node.args[0].name
            rows, cols = self.shapes[name]
            arg = args[1]
            if not (isinstance(arg, sp.Symbol) and self.sizes.get(arg) == cols):
                tmp = self._fresh("a")
                self._buffer(tmp, cols)
                self.loop(tmp, arg, cols, out)
                arg = tmp
            result = self._fresh("m")
            self._buffer(result, rows)
            out.call(f"bg_mv_{name}({self.array(arg)}, {self.array(result)});", {self.array(arg)}, {self.array(result)})
            return result
        # a reduction over lanes
        arg = args[0]
        n = self.size_of(arg)
        if n is None:
            spread = self.size_of(node.args[0])  # a scalar spread over lanes (lowering made it the scalar)
            if spread is not None and isinstance(node, LaneSum):
                return sp.Integer(spread) * arg
            return arg  # of a scalar: the scalar (as the Python printer)
        result = self._fresh("s")
        start, step = {LaneSum: ("0.0", "{r} += {v};"), LaneMax: ("-INFINITY", "{r} = bg_max({r}, {v});"),
                       LaneMin: ("INFINITY", "{r} = bg_min({r}, {v});")}[type(node)]
        r = c_name(result)
        out.scalar(f"double {r} = {start};", set(), {r})
        out.loop(n, step.format(r=r, v=self.expr(arg)), _names(arg) | {r}, {r}, accumulates={r},
                 expr=sp.sympify(arg), op="+=" if isinstance(node, LaneSum) else type(node).__name__,
                 fmt=step.format(r=r, v="{v}"))
        return result

    def array(self, sym: sp.Symbol) -> str:
        """The C array a lane symbol is bound to in a function body."""
        return c_name(sym)

    def loop(self, target: sp.Symbol, expr, n: int, out: Statements) -> None:
        out.loop(n, f"{c_name(target)}[i] = {self.expr(expr)};", _names(expr), {c_name(target)}, expr=expr,
                 target=target, fmt=f"{c_name(target)}[i] = {{v}};")

    def assign(self, target: sp.Symbol, expr, out: Statements) -> None:
        """One assignment: a loop into the target's work array, or a scalar declaration."""
        lowered = self.lower(expr, out)
        n = self.s.lanes.get(target) or self.size_of(expr)
        if n is not None:
            self._buffer(target, n)
            self.loop(target, lowered, n, out)
        else:
            out.scalar(f"const double {c_name(target)} = {self.expr(lowered)};", _names(lowered), {c_name(target)})

    # ---------------------------------------------------------------- the model's parts
    def _constants(self) -> Statements:
        """The hoisted parameter-only subexpressions, computed when parameters are set."""
        out = Statements(keep=True)  # rhs and the outputs read them
        for sym, expr in self.code.hoist.order:
            lowered = self.lower(expr, out)
            n = self.size_of(expr)
            if n is not None:
                self._buffer(sym, n)
                self.loop(sym, lowered, n, out)
            else:  # a local too: a later constant may read it
                self.scalar_constants.append(c_name(sym))
                out.add(f"const double {c_name(sym)} = {self.expr(lowered)};")
                out.add(f"M->{c_name(sym)} = {c_name(sym)};")
        return out

    def signal_statements(self, fusion=None) -> Statements:
        """Every causal assignment, grouped and commented by element; ``fusion``: rhs's plan (products with one
        matrix fused, what no state derivative reads left out: codegen/fusion.py)."""
        out = Statements()
        current = None
        for index, (a, expr) in enumerate(self.code.assignments):
            if a.element != current:
                out.comment(f"/* {c_comment(a.element)} ({a.kind}) */")
                current = a.element
            for sym, e in self.code.temporaries.get(index, []):
                if fusion is None or sym not in fusion.dead_temporaries:
                    self.assign(sym, e, out)
            if fusion is not None and (index in fusion.absorbed or index in fusion.dead):
                continue
            if fusion is not None:
                expr = fusion.replaced.get(index, expr)
            self.assign(a.target, expr, out)
        return out

    def derivative_statements(self, out: Statements) -> None:
        start = len(self.code.assignments)
        for k, (sym, expr, element) in enumerate(self.code.derivative_exprs):
            for w, e in self.code.temporaries.get(start + k, []):
                self.assign(w, e, out)
            offset, lanes = self.state_refs[sym]
            lowered = self.lower(expr, out)
            note = f"/* d{sym.name}/dt ({c_comment(element)}) */"
            if lanes > 1:
                out.loop(lanes, f"dx[{offset} + i] = {self.expr(lowered)};", _names(lowered), {f"dx@{offset}"}, note,
                         expr=sp.sympify(lowered), fmt=f"dx[{offset} + i] = {{v}};")
            else:
                out.scalar(f"dx[{offset}] = {self.expr(lowered)};  {note}", _names(lowered), {f"dx@{offset}"})

    def rhs(self) -> Statements:
        out = self.signal_statements(self.code.rhs_fusion([]))
        self.derivative_statements(out)
        out.gating = self._dormant_gate
        return out

    def _dormant_gate(self, n: int, items: list):
        """The dormant lanes of a loop of the rhs over ``n`` lanes (codegen/dormant.py)."""
        states = {sym for sym, (_, lanes) in self.state_refs.items() if lanes == n}
        if not states:
            return None
        rates = {sym: sp.sympify(expr) for sym, expr, _ in self.code.derivative_exprs if sym in states}
        return find_gate(items, states, rates, n, self.expr)

    def scalar_outputs(self) -> list[tuple[str, sp.Expr]]:
        """(FMI name, expression) of each output that is one number or a short vector of numbers; outputs
        over lanes (fields over nodes) are left out."""
        out = []
        for name, expr in self.s.outputs.items():
            items = list(expr) if isinstance(expr, sp.MatrixBase) else [expr]
            if any(self.size_of(e) is not None for e in items):
                continue
            if len(items) == 1 and not isinstance(expr, sp.MatrixBase):
                out.append((name, items[0]))
            else:
                out += [(f"{name}[{k}]", e) for k, e in enumerate(items)]
        return out

    def outputs(self) -> Statements:
        outputs = self.scalar_outputs()
        assigned = {a.target for a in self.s.assignments}
        reads = any(sp.sympify(e).free_symbols & assigned for _, e in outputs)
        out = self.signal_statements() if reads else Statements()
        for k, (name, expr) in enumerate(outputs):
            lowered = self.lower(expr, out)
            out.scalar(f"y[{k}] = {self.expr(lowered)};  /* {c_comment(name)} */", _names(lowered), {f"y@{k}"})
        return out

    def sampled_outputs(self) -> tuple[Statements, int]:
        """Every time-varying output, in the module's order (its OUTPUT_NAMES), flattened as numpy lays it out:
        a scalar, a vector's entries, a field's lanes, a field of vectors lane by lane (entry ``k i + c``); and
        how many numbers that is. What a compiled rhs samples outputs with (bondgraph_runtime/ckernel.py)."""
        assigned = {a.target for a in self.s.assignments}
        items = {name: list(e) if isinstance(e, sp.MatrixBase) else [e] for name, e in self.s.outputs.items()}
        reads = any(sp.sympify(e).free_symbols & assigned for entries in items.values() for e in entries)
        out = self.signal_statements() if reads else Statements()
        offset = 0
        for name, expr in self.s.outputs.items():
            entries = items[name]
            sizes = [self.size_of(e) for e in entries]
            lanes = next((n for n in sizes if n is not None), None)
            note = f"/* {c_comment(name)} */"
            for c, entry in enumerate(entries):
                lowered = self.lower(entry, out)
                value = self.expr(lowered)
                if lanes is None:
                    out.scalar(f"y[{offset + c}] = {value};  {note}", _names(lowered), {f"y@{offset + c}"})
                    continue
                slot = f"{offset} + i" if len(entries) == 1 and not isinstance(expr, sp.MatrixBase) else \
                    f"{offset} + {len(entries)}*i + {c}"
                out.loop(lanes, f"y[{slot}] = {value};", _names(lowered), {f"y@{offset}.{c}"}, note)
            offset += len(entries) * (lanes or 1)
        out.prune(lambda name: name.startswith("y@"))
        return out, offset

    def atol_scale(self) -> Statements:
        """The scale of each state's absolute tolerance (codegen/tolerances.py), for the embedded integrator."""
        out = Statements()
        for offset, size, element, scale in state_scales(self.s):
            if scale is None or any(s.name.startswith("_diag_") for s in scale.free_symbols):
                continue
            lowered = self.lower(scale, out)
            n = self.size_of(scale)
            value = f"fabs({self.expr(lowered)})"
            if n is None and size > 1:
                out.add(f"for (i = 0; i < {size}; i++) scale[{offset} + i] = {value};  /* {c_comment(element)} */")
            elif n is None:
                out.add(f"scale[{offset}] = {value};  /* {c_comment(element)} */")
            else:
                out.add(f"for (i = 0; i < {n}; i++) scale[{offset} + i] = {value};  /* {c_comment(element)} */")
        return out

    def constraints(self) -> list[tuple[str, str]]:
        """(C condition that holds when the parameters are valid, message) for each physical condition."""
        out = []
        for c in self.s.constraints:
            if self.size_of(c.expr) is not None or c.expr.has(*BLOCK_OPERATORS):
                continue  # a condition over lanes is checked at export (the arrays are fixed data)
            out.append((f"({self.expr(c.expr)}) {c.relation} 0", c_string(c.message)))
        return out

    # ---------------------------------------------------------------- bindings
    def parameter_bindings(self) -> list[str]:
        lines = [f"const double {c_name(p.symbol)} = M->p[{k}];" for k, p in enumerate(self.scalar_params)]
        lines += [f"const double *{c_name(p.symbol)} = M->lp[{k}];" for k, p in enumerate(self.lane_params)]
        return lines

    def constant_bindings(self) -> list[str]:
        lines = [f"const double {name} = M->{name};" for name in self.scalar_constants]
        lines += [f"const double *{name} = M->{name};" for name in self._constant_buffers()]
        return lines

    def _constant_buffers(self) -> list[str]:
        names = {c_name(sym) for sym, _ in self.code.hoist.order}
        return [name for name in self.buffers if name in names]

    def writable_bindings(self) -> list[str]:
        """bg_constants' bindings: every work array, the constants' own included, writable."""
        return [f"double *{name} = M->{name};" for name in self.buffers]

    def work_bindings(self, local=frozenset()) -> list[str]:
        """The work arrays' bindings, less the constants' and those of ``local`` (a function's loop locals)."""
        constants = set(self._constant_buffers())
        return [f"double *{name} = M->{name};" for name in self.buffers if name not in constants | set(local)]

    def state_bindings(self) -> list[str]:
        lines = []
        for sym, (offset, lanes) in self.state_refs.items():
            if lanes > 1:
                lines.append(f"const double *{c_name(sym)} = x + {offset};")
            else:
                lines.append(f"const double {c_name(sym)} = x[{offset}];")
        return lines

    def lane_parameter_data(self) -> list[tuple[str, np.ndarray]]:
        return [(f"bg_lp_{p.symbol.name}", np.asarray(p.value, dtype=float).ravel()) for p in self.lane_params]

    def matrix_data(self) -> list[tuple[str, object]]:
        return [(name, m.value.tocsr()) for name, m in self.matrices.items()]

