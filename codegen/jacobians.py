"""The exact Jacobian as code, one strategy a class: none, symbolic entries (dense or sparse), block
operators of a block-level model, or the forward-mode derivative program. Each gives the template the
data of its ``jac`` (``code()``: a dict whose ``kind`` the template branches on)."""

from __future__ import annotations

from typing import Any

import sympy as sp

from bondgraph.language.limits import DENSE_JACOBIAN_MAX_STATES
from bondgraph.passes.jacobian import DerivativeProgram, JacobianSpec


def jacobian_strategy(ctx) -> "JacobianCode":
    """The strategy for the Jacobian the generator context ``ctx`` was made with."""
    spec = ctx.jac
    if spec is None:
        return NoJacobian(ctx)
    if isinstance(spec, DerivativeProgram):
        return ProgramJacobian(ctx)
    if spec.blocks or ctx.s.is_block_level:
        return BlockJacobian(ctx)
    return EntryJacobian(ctx)


class JacobianCode:
    """One way to print the exact Jacobian; ``ctx`` is the generator's context (system, printer)."""

    def __init__(self, ctx):
        self.ctx = ctx

    def code(self) -> dict[str, Any]:
        raise NotImplementedError

    def cse(self, exprs: list[sp.Expr]) -> tuple[list[str], list[str]]:
        """(temporary lines, the expressions printed through them)."""
        if not exprs:
            return [], []
        repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"), order="none")
        lines = [f"{s.name} = {self.ctx.print(e)}" for s, e in repl]
        return lines, [self.ctx.print(e) for e in reduced]


class NoJacobian(JacobianCode):
    """Compiled without the exact Jacobian: ``jac`` says so, implicit methods are refused."""

    def code(self) -> dict[str, Any]:
        return {"kind": "none", "n": self.ctx.s.n_states, "const": [], "vary": []}


class EntryJacobian(JacobianCode):
    """Symbolic entries of a scalar system: constant ones set once, varying ones after a CSE; dense up to
    DENSE_JACOBIAN_MAX_STATES states, sparse (CSC) beyond."""

    def code(self) -> dict[str, Any]:
        n = self.ctx.s.n_states
        states = set(self.ctx.s.state_symbols)
        entries = sorted(self.ctx.jac.entries.items())
        moving = states | {sp.Symbol("t", real=True)}
        is_const = [not (e.free_symbols & moving) for _, e in entries]
        const = [item for item, c in zip(entries, is_const) if c]
        vary = [item for item, c in zip(entries, is_const) if not c]
        cse_lines, vary_exprs = self.cse([e for _, e in vary])
        return {
            "kind": "dense" if n <= DENSE_JACOBIAN_MAX_STATES else "sparse",
            "n": n,
            "const": [(i, j, self.ctx.print(e)) for (i, j), e in const],
            "cse": cse_lines,
            "vary": [(i, j, code) for ((i, j), _), code in zip(vary, vary_exprs)],
            "rows": [i for (i, _), _ in entries],
            "cols": [j for (_, j), _ in entries],
            "const_index": [k for k, c in enumerate(is_const) if c],
            "vary_index": [k for k, c in enumerate(is_const) if not c],
        }


class BlockJacobian(JacobianCode):
    """A block-level model's Jacobian as a grid of sparse blocks: lane operators and scalar entries, the
    constant blocks built once."""

    def code(self) -> dict[str, Any]:
        spec: JacobianSpec = self.ctx.jac
        states = set(self.ctx.s.state_symbols)
        syms = self.ctx.s.state_symbols
        lanes = {s: b.lanes for b in self.ctx.s.states for s in b.symbols}
        offsets = self.ctx.s.offsets
        index = {s: i for i, s in enumerate(syms)}
        blocks = dict(spec.blocks)
        grid_const: dict[tuple[int, int], str] = {}
        grid_vary: dict[tuple[int, int], str] = {}
        free: dict = {}  # subexpression -> its free symbols, shared by the blocks
        for (i, j), op in sorted(blocks.items()):
            code = self.ctx.print.op(op, lanes[syms[i]], lanes[syms[j]])
            (grid_const if op.is_constant(states, free) else grid_vary)[(i, j)] = code
        for (r, c), expr in sorted(spec.entries.items()):
            i = next(index[s] for s in syms if offsets[s] == r)
            j = next(index[s] for s in syms if offsets[s] == c)
            code = f"scipy.sparse.csr_matrix([[{self.ctx.print(expr)}]])"
            is_const = not (expr.free_symbols & (states | {sp.Symbol('t', real=True)}))
            (grid_const if is_const else grid_vary)[(i, j)] = code
        return {
            "kind": "blocks",
            "n": self.ctx.s.n_states,
            "nblocks": len(syms),
            "sizes": [lanes[s] for s in syms],
            "const": sorted(grid_const.items()),
            "vary": sorted(grid_vary.items()),
            "program": [],
        }


class ProgramJacobian(JacobianCode):
    """The forward-mode derivative program: the rhs assignments, then one line per derivative statement."""

    def code(self) -> dict[str, Any]:
        program: DerivativeProgram = self.ctx.jac
        syms = self.ctx.s.state_symbols
        lanes = {s: b.lanes for b in self.ctx.s.states for s in b.symbols}
        lines = [line for _, group in self.ctx.assignment_blocks() for line in group]
        statements, temporaries = self.program_cse(program.statements)
        for sym, expr in temporaries:
            lines.append(f"{sym.name} = {self.ctx.print(expr)}")
        for name, terms, rows, cols in statements:
            parts = []
            for partial, source, inner in terms:
                sparse = rows > 1 or cols > 1 or inner > 1
                if isinstance(partial, sp.Basic):  # a scalar local partial
                    code = f"({self.ctx.print(partial)})"
                    if source is not None and partial in (1, -1):  # a unit partial copies or negates
                        parts.append(("+" if partial == 1 else "-", source))
                        continue
                    if source is not None:
                        code = f"{code}*{source}"
                    elif sparse:
                        code = f"scipy.sparse.csr_matrix([[{self.ctx.print(partial)}]])"
                else:
                    code = self.ctx.print.op(partial, rows, inner)
                    if source is not None:  # a scalar-by-scalar source is a float: scale, do not multiply
                        code = f"({code}*{source})" if inner == 1 and cols == 1 else f"({code} @ {source})"
                    if rows == 1 and cols == 1:  # a 1 x 1 product through a lane: back to a float
                        code = f"{code}.toarray()[0, 0]"
                parts.append(("+", code))
            lines.append(f"{name} = " + signed_sum(parts))
        vary = []
        for (i, j), name in sorted(program.blocks.items()):
            scalar = lanes[syms[i]] == 1 and lanes[syms[j]] == 1
            vary.append(((i, j), f"scipy.sparse.csr_matrix([[{name}]])" if scalar else name))
        return {"kind": "blocks", "n": self.ctx.s.n_states, "nblocks": len(syms),
                "sizes": [lanes[s] for s in syms], "const": [], "vary": vary, "program": lines}

    def program_cse(self, statements):
        """CSE over every local partial of the derivative program (scalars and the entries of lane
        operators): the geometry of a contact (normals, distances) appears in many partials."""
        exprs: list[sp.Expr] = []
        for statement in statements:
            for term in statement.terms:
                partial = term.partial
                exprs.extend([partial] if isinstance(partial, sp.Basic) else partial.exprs())
        if not exprs:
            return statements, []
        replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_v"), order="none")
        for sym, e in replacements:
            if self.ctx.print.is_lane(e):
                self.ctx._mark_lane(sym)
        feed = iter(reduced)
        out = []
        for statement in statements:
            terms = [term._replace(partial=next(feed) if isinstance(term.partial, sp.Basic)
                                   else term.partial.rebuild(feed)) for term in statement.terms]
            out.append(statement._replace(terms=terms))
        return out, replacements


def signed_sum(parts: list[tuple[str, str]]) -> str:
    """``a - b + c`` from [("+", "a"), ("-", "b"), ("+", "c")] (each term an atom or parenthesised)."""
    (sign, first), rest = parts[0], parts[1:]
    return ("-" if sign == "-" else "") + first + "".join(f" {sign} {code}" for sign, code in rest)
