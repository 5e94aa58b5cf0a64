"""LaTeX forms of a BondGraph and of its derived equations, for documents and for Jupyter (``_repr_latex_``).

Signals print as the bond-graph letters with their owner as a subscript (e_{mass}, \\dot{p}_{mass}); a vector
or a lane (a block-level vector such as an FEM field's 1620 DOFs) prints bold as one symbol, never as its
entries; numeric matrices print as sans-serif names (K1, M1 of the FEM block), their products as
juxtaposition and a cached solve as an inverse. An expression too long to read on one line is cut by common
subexpressions (auxiliaries xi_k, defined just before first use) and long sums are broken over lines, so the
sphere scene's contact law stays legible.
"""

from __future__ import annotations

import re
from typing import Any

import sympy as sp
from sympy.printing.latex import LatexPrinter
from sympy.printing.precedence import PRECEDENCE

from .language.display import register_latex
from .passes import EquationSystem
from .language.graph import BondGraph
from .language.names import tex_text
from .rows import element_groups, vector_rows

LONG = 85  # printed width (about one glyph per unit) above which an expression is cut into auxiliaries
LINE = 75  # printed width per line of a broken sum
PAGE = 95  # printed width that fits a line: wider systems are set flush left instead of aligned at "="
SHORT = 25  # an auxiliary narrower than this is put back where it is used: it would not help reading


def width(tex: str) -> int:
    """About how many glyphs wide ``tex`` prints: styling commands count nothing, a Greek letter one, a
    fraction its wider part, a matrix its widest entry."""
    tex = _stack(tex)
    s = re.sub(r"\\(mathrm|mathbf|mathsf|mathit|boldsymbol|left|right|displaystyle)(?![a-zA-Z])", "", tex)
    s = re.sub(r"\\[a-zA-Z]+", "x", s)
    return len(re.sub(r"[{}^_\\ ,&]", "", s))


def _group(tex: str, start: int) -> tuple[str, int]:
    """The brace group opening at ``tex[start]`` and the index after it."""
    depth = 0
    for i in range(start, len(tex)):
        depth += {"{": 1, "}": -1}.get(tex[i], 0)
        if depth == 0:
            return tex[start + 1:i], i + 1
    return tex[start + 1:], len(tex)


def _stack(tex: str) -> str:
    """Replace what prints stacked (fractions, matrices) by its widest part, for :func:`width`."""
    while (i := tex.find(r"\frac{")) >= 0:
        top, j = _group(tex, i + 5)
        bottom, k = _group(tex, j) if j < len(tex) and tex[j] == "{" else ("", j)
        tex = tex[:i] + "{" + max((top, bottom), key=width) + "}" + tex[k:]
    for m in re.finditer(r"\\begin\{matrix\}(.*?)\\end\{matrix\}", tex):
        widest = max(m.group(1).split(r"\\"), key=width)
        tex = tex.replace(m.group(0), widest, 1)
    return tex


def number(value: float) -> str:
    """A number for math mode: 1.75971e+06 as 1.75971 \\times 10^{6}."""
    text = f"{value:g}"
    mantissa, _, exponent = text.partition("e")
    return rf"{mantissa} \times 10^{{{int(exponent)}}}" if exponent else text


def _name(s: str) -> str:
    """An element, bond or matrix name set upright in math mode (``->`` as an arrow)."""
    parts = [r"\mathrm{%s}" % tex_text(p) for p in s.split("->")]
    return r"{\to}".join(parts)


class Printer(LatexPrinter):
    """sympy's LaTeX printer, taught the project's symbols and block-level operators."""

    def __init__(self, names: dict[str, str] | None = None):
        super().__init__({"mul_symbol": r"\,"})  # a thin space, so that "mass radius" is not "massradius"
        self.names = names or {}
        self.aux_count = 0  # auxiliaries xi_k named so far: one numbering per printer (per document)

    def _print_Symbol(self, expr, style="plain"):
        known = self.names.get(expr.name)
        return known if known is not None else super()._print_Symbol(expr, style)

    def _arg(self, x) -> str:
        return self.parenthesize(x, PRECEDENCE["Mul"], strict=True)

    def _print_MatVec(self, expr):
        matrix, x = expr.args
        return rf"{self._print(matrix)}\,{self._arg(x)}"

    def _print_Solve(self, expr):
        matrix, x = expr.args
        return rf"{self._print(matrix)}^{{-1}}{self._arg(x)}"

    def _print_LaneSum(self, expr):
        return rf"\sum_{{\mathrm{{lanes}}}} {self._arg(expr.args[0])}"

    def _print_LaneMax(self, expr):
        return rf"\max_{{\mathrm{{lanes}}}} {self._arg(expr.args[0])}"

    def _print_LaneMin(self, expr):
        return rf"\min_{{\mathrm{{lanes}}}} {self._arg(expr.args[0])}"

    def _print_Broadcast(self, expr):
        value, n = expr.args
        return rf"\mathbf{{1}}_{{{self._print(n)}}}\,{self._arg(value)}"

    def _print_Heaviside(self, expr, exp=None):  # the step's value at 0 is a numerical detail, not shown
        text = rf"\theta\left({self._print(expr.args[0])}\right)"
        return rf"{text}^{{{exp}}}" if exp else text


GREEK = frozenset("""alpha beta gamma delta epsilon zeta eta theta iota kappa lambda mu nu xi omicron pi rho sigma
    tau upsilon phi chi psi omega Gamma Delta Theta Lambda Xi Pi Sigma Upsilon Phi Psi Omega""".split())


def _parameter_name(name: str) -> str | None:
    """sympy's own form for a letter with a subscript (k_n, g_acc, tau_m, alpha); a word set as one
    (mass, pd_kp, contact_Xy) otherwise, so that it does not read as a product of letters."""
    head, _, tail = name.partition("_")
    if (len(head) == 1 or head in GREEK) and "_" not in tail:
        return None
    return r"\mathit{%s}" % tex_text(name)


def system_names(system: EquationSystem) -> dict[str, str]:
    """Symbol name -> LaTeX for every signal, state, parameter and numeric matrix of ``system``."""
    lane_names = {s.name for s in system.lanes}
    vectors = {v for v, _, _ in system.components.values()}
    names: dict[str, str] = {}
    for sym_name, (letter, owner, k) in system.signal_labels.items():
        bold = sym_name in lane_names or (k is None and sym_name in vectors)
        base = r"\mathbf{%s}" % letter if bold else letter
        sub = _name(owner) + (f",{k}" if k is not None else "")
        names[sym_name] = f"{base}_{{{sub}}}"
    for p in system.parameters.values():
        custom = _parameter_name(p.name)
        if p.lanes > 1:
            custom = r"\boldsymbol{%s}" % (custom or sp.latex(p.symbol))
        if custom:
            names[p.symbol.name] = custom
    for m in system.matrices.values():
        if m.name.endswith("_T") and m.name[:-2] in system.matrices:
            names[m.symbol.name] = r"\mathsf{%s}^{T}" % tex_text(m.name[:-2])
        else:
            names[m.symbol.name] = r"\mathsf{%s}" % tex_text(m.name)
    return names


# ----------------------------------------------------------------------------------------------- rows
class _Rows:
    """Equation rows for an ``aligned``/``align*`` body, with long expressions cut into auxiliaries."""

    def __init__(self, printer: Printer):
        self.p = printer
        self.lines: list[tuple[str | None, str, str]] = []  # (left-hand side or None: a continuation, rhs, tag)
        self.aux: dict[sp.Symbol, sp.Expr] = {}
        self.aux_order: list[sp.Symbol] = []
        self.emitted: set[sp.Symbol] = set()

    def prepare(self, exprs: list[Any]) -> list[Any]:
        """Cut the long expressions of ``exprs`` into auxiliaries (all rows at once, so that a part they
        share is named once); an auxiliary that is short, or used once and not long, is put back."""
        flat = []
        for e in exprs:
            flat.extend(list(e) if isinstance(e, sp.MatrixBase) else [e])
        long = [e for e in flat if width(self.p.doprint(e)) > LONG]
        if not long:
            return exprs
        temporary = (sp.Symbol(f"_cse{k}") for k in range(10 ** 9))
        replacements, reduced = sp.cse(long, symbols=temporary, order="none")
        uses: dict[sp.Symbol, int] = {}
        for e in [v for _, v in replacements] + reduced:
            for sym in e.free_symbols:
                uses[sym] = uses.get(sym, 0) + 1
        inline: dict[sp.Symbol, sp.Expr] = {}
        kept: list[tuple[sp.Symbol, sp.Expr]] = []
        for sym, value in replacements:
            value = value.xreplace(inline)
            size = width(self.p.doprint(value))
            if size < SHORT or (uses.get(sym, 0) <= 1 and size <= LONG):
                inline[sym] = value
            else:
                kept.append((sym, value))
        rename: dict[sp.Symbol, sp.Symbol] = {}
        for sym, value in kept:
            rename[sym] = self._name(self._shrink(value.xreplace(rename)))
        swap = {e: self._shrink(r.xreplace(inline).xreplace(rename)) for e, r in zip(long, reduced)}

        def cut(e):
            return swap.get(e, e)

        return [e.applyfunc(cut) if isinstance(e, sp.MatrixBase) else cut(e) for e in exprs]

    def _name(self, value: sp.Expr) -> sp.Symbol:
        """A new auxiliary xi_k standing for ``value``."""
        self.p.aux_count += 1
        k = self.p.aux_count
        sym = sp.Symbol(f"_xi{k}")
        self.p.names[sym.name] = rf"\xi_{{{k}}}"
        self.aux[sym] = value
        self.aux_order.append(sym)
        return sym

    def _shrink(self, expr: sp.Expr) -> sp.Expr:
        """Name the widest parts of a still too wide expression until it fits (a sum is left to be broken
        over lines, only its wide terms are cut)."""
        if width(self.p.doprint(expr)) <= LONG or not expr.args:
            return expr
        if isinstance(expr, sp.Add):
            return sp.Add(*[self._shrink(term) for term in expr.args], evaluate=False)
        args = list(expr.args)
        while width(self.p.doprint(expr.func(*args))) > LONG:
            sizes = [(width(self.p.doprint(a)), i) for i, a in enumerate(args) if a.args]
            if not sizes or max(sizes)[0] < SHORT:
                break
            i = max(sizes)[1]
            args[i] = self._name(self._shrink(args[i]))
        return expr.func(*args)

    def _needs(self, expr) -> list[sp.Symbol]:
        """Auxiliaries ``expr`` needs that are not yet written, dependencies first."""
        out: list[sp.Symbol] = []

        def visit(e):
            for s in sorted(e.free_symbols & set(self.aux), key=self.aux_order.index):
                if s not in self.emitted and s not in out:
                    visit(self.aux[s])
                    out.append(s)

        visit(expr if not isinstance(expr, sp.MatrixBase) else sp.Add(*[x for x in expr]))
        return out

    def add(self, lhs: str, expr: Any, note: str = "", parts: list[str] | None = None) -> None:
        """A row ``lhs = expr``; a vector of long entries becomes one row per component (``parts``: their
        left-hand sides)."""
        for s in self._needs(expr):
            self.emitted.add(s)
            self._line(self.p.names[s.name], self.aux[s], "")
        if isinstance(expr, sp.MatrixBase) and max(width(self.p.doprint(x)) for x in expr) > LINE:
            parts = parts or [rf"\left({lhs}\right)_{{{k}}}" for k in range(len(expr))]
            for k, (part, x) in enumerate(zip(parts, expr)):
                self._line(part, x, note if k == 0 else "")
            return
        self._line(lhs, expr, note)

    def _line(self, lhs: str, expr: Any, note: str) -> None:
        pieces = self._pieces(expr, LINE - min(width(lhs), LINE // 2))
        self.lines.append((lhs, pieces[0], note))
        for piece in pieces[1:]:
            self.lines.append((None, piece, ""))

    def _pieces(self, expr: Any, first: int) -> list[str]:
        """The right-hand side as one piece, or a long sum as several lines of terms (the first line has
        ``first`` of room, beside its left-hand side)."""
        text = self.p.doprint(expr)
        if width(text) <= first or not isinstance(expr, sp.Add):
            return [text]
        pieces, current = [], ""
        for i, term in enumerate(sp.Add.make_args(expr)):
            if term.could_extract_minus_sign():
                piece = "- " + self.p.parenthesize(-term, PRECEDENCE["Add"])
            else:
                piece = ("+ " if i else "") + self.p.parenthesize(term, PRECEDENCE["Add"])
            if current and width(current) + width(piece) > (first if not pieces else LINE):
                pieces.append(current)
                current = piece
            else:
                current = f"{current} {piece}".strip()
        pieces.append(current)
        return pieces

    def body(self, empty: str, tags: bool = True) -> str:
        """The rows, aligned at "=" when the widest left side and the widest right side fit a line together,
        else flush left (each row then needs only its own width). ``tags``: notes as \\tag* (not in
        ``aligned``)."""
        if not self.lines:
            return rf"&\text{{{empty}}}"
        widest_lhs = max(width(lhs) for lhs, _, _ in self.lines if lhs is not None)
        widest_rhs = max(width(rhs) for _, rhs, _ in self.lines)
        aligned = widest_lhs + widest_rhs <= PAGE
        out = []
        for lhs, rhs, note in self.lines:
            tag = rf" \tag*{{\small {note}}}" if note and tags else ""
            if lhs is None:
                out.append(rf"&\quad {rhs}" if aligned else rf"&\qquad {rhs}")
            else:
                out.append(f"{lhs} &= {rhs}{tag}" if aligned else f"&{lhs} = {rhs}{tag}")
        return " \\\\\n".join(out)


def _assignment_rows(system: EquationSystem, p: Printer) -> _Rows:
    rows = _Rows(p)
    entries = []
    for element, kind, items in element_groups(system.assignments):
        for target, expr, form in vector_rows(system, [a.target for a in items], [a.expr for a in items]):
            entries.append((target, expr, form, f"{element} ({kind})"))
    exprs = rows.prepare([e for _, e, _, _ in entries])
    for (target, _, _, note), expr in zip(entries, exprs):
        rows.add(p.doprint(target), expr, tex_text(note), _parts(system, p, target))
    return rows


def _derivative_rows(system: EquationSystem, p: Printer, substituted: bool) -> _Rows:
    rows = _Rows(p)
    syms = [s for s, _, _ in system.derivatives]
    exprs = [system.full_derivatives[s] if substituted else e for s, e, _ in system.derivatives]
    entries = vector_rows(system, syms, exprs)
    prepared = rows.prepare([e for _, e, _ in entries])
    for (target, _, _), expr in zip(entries, prepared):
        parts = _parts(system, p, target)
        rows.add(dot(p.doprint(target)), expr, parts=parts and [dot(x) for x in parts])
    return rows


def _parts(system: EquationSystem, p: Printer, vector) -> list[str] | None:
    """The printed components of a vector symbol (as grouped by the report), or None for a scalar."""
    comps = sorted(((k, s) for s, (v, k, _) in system.components.items() if v == vector.name),
                   key=lambda item: item[0])
    return [p.doprint(s) for _, s in comps] or None


def dot(symbol_tex: str) -> str:
    """``p_{mass}`` -> ``\\dot{p}_{mass}``: the dot on the letter, not on the subscript."""
    match = re.fullmatch(r"(\\mathbf\{\w\}|\w)(_\{.*\})", symbol_tex)
    return rf"\dot{{{match.group(1)}}}{match.group(2)}" if match else rf"\dot{{{symbol_tex}}}"


def _substituted_is_short(system: EquationSystem, p: Printer, limit: int = 2500) -> bool:
    total = 0
    for expr in system.full_derivatives.values():
        total += len(p.doprint(expr))
        if total > limit:
            return False
    return True


# ----------------------------------------------------------------------------------------------- outputs
def equations_latex(system: EquationSystem) -> str:
    """The state equations for Jupyter: in the states themselves when that is short, else with the causal
    assignments they are computed from (as the generated module computes them)."""
    p = Printer(system_names(system))
    if _substituted_is_short(system, p):
        body = _derivative_rows(system, p, substituted=True).body("no states")
    else:
        rows = _assignment_rows(system, p)
        rows.lines += _derivative_rows(system, p, substituted=False).lines
        body = rows.body("no states", tags=False)
    return "$\\displaystyle\n\\begin{aligned}\n" + body + "\n\\end{aligned}$"


def document(system: EquationSystem) -> str:
    """A standalone LaTeX document (article, amsmath): states, parameters, causality, the causal
    assignments in the order they are computed, and the state equations."""
    p = Printer(system_names(system))
    out = [r"\documentclass[10pt]{article}", r"\usepackage{amsmath,amssymb}",
           r"\usepackage[a4paper,margin=1.8cm]{geometry}", r"\allowdisplaybreaks", r"\setcounter{MaxMatrixCols}{20}",
           r"\begin{document}", r"\raggedright", r"\section*{Bond graph \texttt{%s}}" % tex_text(system.name)]
    out.append(r"\paragraph{Notation.} $e$ effort, $f$ flow, $q$ displacement (C), $p$ momentum (I), $x$ a "
               r"kinematic state, subscripted by their element or bond; bold: a vector, or a lane (one entry "
               r"per field DOF or array instance) kept at block level; $\mathsf{A}$: a numeric matrix, "
               r"$\mathsf{A}\,x$ its product; $\theta$: the unit step; $\xi_k$: a common subexpression.")
    out.append(r"\paragraph{States} (%d): " % system.n_states + ", ".join(
        f"${p.doprint(_block_symbol(system, b))}$ ({len(b.symbols)}"
        + (rf"$\times${b.lanes}" if b.lanes > 1 else "") + ")" for b in system.states) + ".")
    if system.parameters:
        items = []
        for prm in system.parameters.values():
            value = number(prm.value) if prm.lanes == 1 else rf"\text{{({prm.lanes} values)}}"
            items.append(f"${p.doprint(prm.symbol)} = {value}$")
        out.append(r"\paragraph{Parameters.} " + ", ".join(items) + ".")
    if system.matrices:
        out.append(r"\paragraph{Numeric matrices} (in the sidecar): " + ", ".join(
            rf"${p.doprint(m.symbol)}$ ({m.value.shape[0]}$\times${m.value.shape[1]})"
            for m in system.matrices.values() if not (m.name.endswith("_T") and m.name[:-2] in system.matrices))
            + ".")
    causality = system.causality
    storage = ", ".join(f"{tex_text(k)} {v}" for k, v in causality.storage.items())
    resistors = ", ".join(f"{tex_text(k)} {v}" for k, v in causality.resistors.items())
    out.append(r"\paragraph{Causality.} Storage: " + (storage or "none") + ". Resistors: " + (resistors or "none")
               + ".")
    if system.eliminated:
        out.append(r"Derivative causality eliminated: " + tex_text(", ".join(system.eliminated)) + ".")
    for loop in system.loops:
        out.append(r"Algebraic loop solved through: " + tex_text(", ".join(loop)) + ".")
    for nl in system.nonlinear_loops:
        what = tex_text(nl.describe()[0].upper() + nl.describe()[1:])
        out.append(what + r": solved by Newton in the module on the root of the residual "
                   + ", ".join(f"$0 = {p.doprint(r)}$" for r in nl.residual) + ".")
    out += [r"\section*{Causal assignments}", r"\begin{align*}", _assignment_rows(system, p).body("(none)"),
            r"\end{align*}", r"\section*{State equations}", r"\begin{align*}",
            _derivative_rows(system, p, substituted=False).body("(no states)"), r"\end{align*}"]
    if system.assignments and _substituted_is_short(system, p):
        out += [r"\section*{State equations in the states}", r"\begin{align*}",
                _derivative_rows(system, p, substituted=True).body("(no states)"), r"\end{align*}"]
    if system.events:
        out.append(r"\section*{Events}")
        for ev in system.events:
            guard = r" \wedge ".join(p.doprint(rel) for rel, _ in ev.conditions)
            jumps = ", ".join(rf"{p.doprint(sym)} \mapsto {p.doprint(expr)}" for sym, expr, _ in ev.jumps)
            out.append(rf"\paragraph{{{tex_text(ev.name)}}} ({tex_text(ev.element)}): when ${guard}$, ${jumps}$ "
                       r"(read from the state before the event).")
    if system.switched is not None:
        out += _modes_latex(system, p)
    out.append(r"\end{document}")
    return "\n".join(out) + "\n"


def _modes_latex(system: EquationSystem, p) -> list[str]:
    """A switched graph's modes: each one's state equations in the states, the guards that leave it (as
    margins, >= 0 where they hold) and the jump into it. The sections above are the initial mode's."""
    sw = system.switched
    out = [r"\section*{Modes of the switched junctions}",
           "The sections above are the initial mode's (" + tex_text(sw.modes[sw.initial].name) + ")."]
    for mode in sw.modes:
        out.append(rf"\paragraph{{Mode {mode.index}: {tex_text(mode.name)}.}}")
        if mode.system is None:
            out.append("Causal conflict (a run that enters it stops there): " + tex_text(mode.conflict) + ".")
            continue
        out += [r"\begin{align*}", _derivative_rows(mode.system, p, substituted=True).body("(no states)"),
                r"\end{align*}"]
        leaves = [f"{tex_text(s.junction)} turns {'off' if on else 'on'} when ${p.doprint(m)} \\geq 0$"
                  for s, on, (_, m) in zip(sw.switches, mode.setting, mode.guards)]
        jumps = ", ".join(rf"{p.doprint(sym)} \mapsto {p.doprint(expr)}" for sym, expr, _ in mode.enter)
        out.append("Leaves: " + "; ".join(leaves) + ". Entering it: $" + jumps + "$.")
    return out


def _block_symbol(system: EquationSystem, block) -> sp.Symbol:
    if len(block.symbols) == 1:
        return block.symbols[0]
    info = system.components.get(block.symbols[0])
    return sp.Symbol(info[0]) if info else block.symbols[0]


def graph_latex(graph: BondGraph) -> str:
    """A table of a graph's elements (type, name, size, bonds) and its parameters, in math mode for Jupyter."""
    try:
        graph.validate()
        problem = None
    except Exception as exc:  # a repr must not raise: show what is wrong instead
        problem = str(exc)
    rows = []
    for el in graph.elements:
        bonds = graph.bonds_of(el.name)
        size = "?" if problem else _size(bonds)
        ins = [b.src for b in bonds if b.dst == el.name]
        outs = [b.dst for b in bonds if b.src == el.name]
        link = ", ".join([_name(n) + r"\to" for n in ins] + [r"\to " + _name(n) for n in outs])
        rows.append(rf"\mathrm{{{tex_text(el.kind)}}} & {_name(el.name)} & {size} & {link}")
    head = (rf"\text{{bond graph }}{_name(graph.name)}: \text{{ {len(graph.elements)} elements, "
            rf"{len(graph.bonds)} bonds}}")
    table = (r"\begin{array}{llll}" + r"\text{type} & \text{name} & \text{size} & \text{bonds} \\ \hline "
             + r" \\ ".join(rows) + r"\end{array}")
    parts = [head, table]
    if graph.parameters:
        shown = {prm.name: _parameter_name(prm.name) or sp.latex(prm.symbol) for prm in graph.parameters.values()}
        parts.append(r"\text{parameters: }" + ",\\ ".join(
            f"{shown[prm.name]} = {number(prm.value)}" if prm.lanes == 1
            else rf"{shown[prm.name]} = \text{{({prm.lanes} values)}}" for prm in graph.parameters.values()))
    if problem:
        parts.append(r"\text{not valid: %s}" % tex_text(problem))
    return "$\\displaystyle\n\\begin{array}{l}\n" + " \\\\\n".join(parts) + "\n\\end{array}$"


def _size(bonds) -> str:
    """A bond's size as n, n x lanes or lanes; an element whose bonds differ (a TF that picks components
    out of a field) lists each."""
    sizes = []
    for b in bonds:
        text = (rf"{b.size}\times{b.lanes}" if b.size > 1 else str(b.lanes)) if b.lanes > 1 else str(b.size)
        if text not in sizes:
            sizes.append(text)
    return r",\ ".join(sizes) or "-"


register_latex(BondGraph, graph_latex)
register_latex(EquationSystem, equations_latex)
