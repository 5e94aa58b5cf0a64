r"""The one layer through which user-chosen text reaches generated text: identifiers, Python comments and
docstrings, Python literals, LaTeX and picture labels.

A model's names are data, never code. Each channel has one function here, and nothing else in the project
puts a user's string into generated text:

* :class:`Namer` gives collision-free ASCII identifiers (never a keyword, a builtin, a name the generated
  module defines, or a name starting with ``_``, which the generated code keeps for itself);
* :func:`escape` makes text one printable line with no quote or backslash left bare, for comments and
  docstrings (and error messages);
* :func:`literal` prints plain data as a Python literal (``nan`` and ``inf`` included); any other object
  becomes the string of its ``repr``, never its ``repr`` as code;
* :func:`tex_text` and :func:`label` escape text for LaTeX and for matplotlib pictures (SVG, PNG, PDF).

>>> print(escape('say "hi"\n'))
say \"hi\"\n
>>> literal(float("nan")), literal([1.0, float("-inf")])
("float('nan')", "[1.0, -float('inf')]")
>>> n = Namer(); n.fresh("mass.p"), n.fresh("mass_p"), n.fresh("ℌ"), n.fresh("abs")
('mass_p', 'mass_p_2', 'H', 'abs_2')
"""

from __future__ import annotations

import builtins
import keyword
import math
import re
import unicodedata
from typing import Any, Iterable

from bondgraph_runtime.source import runtime_globals

#: Module-level names of a generated module, its inlined runtime's included (``compile --standalone``): a
#: user's identifier never shadows one of them inside the module's methods.
GENERATED_GLOBALS = frozenset("""
    t x self numpy scipy Model PARAMETERS LANE_PARAMETERS STRUCTURAL_PARAMETERS SCENE TABLES ELEMENTS STATE_LAYOUT
    N_STATES GENERATOR_VERSION RUNTIME_VERSION SOURCE_HASH SIDECAR_DIGEST LANE_OUTPUTS STATIC_OUTPUTS OUTPUT_NAMES
    EVENTS
""".split()) | runtime_globals()

#: The sidecar's own key prefixes: a matrix (whose keys start with its identifier) never takes one.
SIDECAR_PREFIXES = frozenset({"param", "table", "jacobian", "x0", "bondgraph"})

#: Names no user identifier may take: the generated module's own, Python's keywords and builtins.
RESERVED = frozenset(GENERATED_GLOBALS | SIDECAR_PREFIXES | set(keyword.kwlist)
                     | set(getattr(keyword, "softkwlist", [])) | set(dir(builtins)))

_GREEK = re.compile(r"GREEK (SMALL|CAPITAL) LETTER (\w+)")


def identifier(name: str) -> str:
    """An ASCII identifier that reads like ``name`` (not unique: :class:`Namer` makes it so).

    Letters with accents lose them, Greek letters are spelled out, anything else becomes ``_``; the result
    starts with a letter."""
    out = []
    for ch in str(name):
        if ch.isascii():
            out.append(ch if (ch.isalnum() or ch == "_") else "_")
            continue
        plain = ""
        for c in unicodedata.normalize("NFKD", ch):  # é -> e + accent, µ -> μ, ² -> 2
            greek = _GREEK.fullmatch(unicodedata.name(c, ""))
            if greek:
                word = greek.group(2).lower()
                plain += word.capitalize() if greek.group(1) == "CAPITAL" else word
            elif c.isascii() and (c.isalnum() or c == "_"):
                plain += c
        out.append(plain or "_")
    ident = "".join(out)
    if not ident or not ident[0].isalpha():
        ident = "n" + ident
    return ident


class Namer:
    """Hands out identifiers that are unique among themselves and never reserved; remembers whose each is.

    Two different names never get one identifier: a clash gets a numbered suffix, so the mapping from the
    names asked for to the identifiers given is injective (``origin`` maps back, for messages)."""

    def __init__(self, taken: Iterable[str] = ()):
        self.taken: set[str] = set(taken)
        self.origin: dict[str, str] = {}

    def fresh(self, name: str) -> str:
        base = identifier(name)
        ident, k = base, 2
        while ident in self.taken or ident in RESERVED:
            ident, k = f"{base}_{k}", k + 1
        self.taken.add(ident)
        self.origin[ident] = name
        return ident

    def reserve(self, ident: str, name: str | None = None) -> None:
        """Mark ``ident`` (already chosen elsewhere) as taken."""
        self.taken.add(ident)
        self.origin.setdefault(ident, ident if name is None else name)


_SHORT = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def escape(text: Any) -> str:
    """``text`` as one printable line in which a double quote or a backslash is never bare: safe inside a Python
    comment, a (non-raw) docstring, or an ``error:`` line. In a docstring the escapes read back as the
    original characters. Injective: different texts stay different."""
    out = []
    for ch in str(text):
        if ch == "\\":
            out.append("\\\\")
        elif ch == '"':
            out.append('\\"')
        elif ch.isprintable():
            out.append(ch)
        elif ch in _SHORT:
            out.append(_SHORT[ch])
        else:
            code = ord(ch)
            out.append(f"\\x{code:02x}" if code < 0x100 else (f"\\u{code:04x}" if code < 0x10000
                                                               else f"\\U{code:08x}"))
    return "".join(out)


def _number(value: float, nan: str, inf: str, minus_inf: str) -> str:
    """A float as the shortest text that reads back to it, with a language's words for the non-finite ones."""
    value = float(value)
    if math.isnan(value):
        return nan
    if math.isinf(value):
        return inf if value > 0 else minus_inf
    return repr(value)


def c_number(value: float) -> str:
    """A C double literal (NAN and INFINITY from math.h)."""
    return _number(value, "NAN", "INFINITY", "(-INFINITY)")


def xml_number(value: float) -> str:
    """An xs:double attribute value (an FMU's start values)."""
    return _number(value, "NaN", "INF", "-INF")


def literal(value: Any) -> str:
    """Python source for ``value`` that evaluates back to it: None, bools, numbers (``float('nan')``,
    ``float('inf')``), strings, bytes, and lists, tuples, dicts and numpy arrays of them. Any other object
    becomes the string of its repr (data, never code)."""
    import numpy as np

    if value is None or isinstance(value, (bool, np.bool_)):
        return repr(None if value is None else bool(value))
    if isinstance(value, (int, np.integer)):
        return repr(int(value))
    if isinstance(value, (float, np.floating)):
        return _number(value, "float('nan')", "float('inf')", "-float('inf')")
    if isinstance(value, (complex, np.complexfloating)):
        return f"complex({literal(value.real)}, {literal(value.imag)})"
    if isinstance(value, (str, bytes)):
        return repr(value)
    if isinstance(value, np.ndarray):
        return literal(value.tolist())
    if isinstance(value, list):
        return "[" + ", ".join(literal(v) for v in value) + "]"
    if isinstance(value, tuple):
        items = [literal(v) for v in value]
        return f"({items[0]},)" if len(items) == 1 else "(" + ", ".join(items) + ")"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{literal(k)}: {literal(v)}" for k, v in value.items()) + "}"
    return repr(repr(value))


_TEX = {"\\": r"\text{\textbackslash}", "_": r"\_", "&": r"\&", "%": r"\%", "#": r"\#", "$": r"\$",
        "{": r"\{", "}": r"\}", "^": r"\text{\^{}}", "~": r"\text{\~{}}"}


def tex_text(text: Any) -> str:
    r"""Plain text for LaTeX, valid in text and in math mode (amsmath's ``\text``): every special character
    escaped, anything outside printable ASCII shown by its code point (pdflatex has no glyph for most of
    them, and a control character is not text).

    >>> print(tex_text("m_2 ²%"))
    m\_2 \text{[U+00B2]}\%
    """
    out = []
    for ch in str(text):
        if ch in _TEX:
            out.append(_TEX[ch])
        elif ch.isascii() and ch.isprintable():
            out.append(ch)
        else:
            out.append(r"\text{[U+%04X]}" % ord(ch))
    return "".join(out)


def label(text: Any) -> str:
    """Text for a matplotlib label (an SVG, PNG or PDF picture): control and format characters escaped as
    in :func:`escape` (an SVG cannot hold them), ``$`` escaped so that no name turns on mathtext."""
    out = []
    for ch in str(text):
        if ch == "$":
            out.append(r"\$")
        elif ch.isprintable() or ch == "\n":
            out.append(ch)
        else:
            out.append(escape(ch))
    return "".join(out)


def one_line(text: Any) -> str:
    """A message as one printable line (names in it may hold newlines or control characters)."""
    return "".join(ch if ch.isprintable() else escape(ch) for ch in str(text))


def dot_string(text: Any, line_breaks: bool = False) -> str:
    """``text`` as a double-quoted Graphviz DOT string (a node ID or a label) that shows what :func:`one_line`
    shows: a double quote or a backslash is escaped, so no name can end the string or start a DOT escape
    (``\\N``, ``\\l``); ``line_breaks``: each newline becomes DOT's ``\\n`` line break (for labels of several
    lines made here; a newline in a name is shown as the two characters of ``\\n`` by one_line first)."""
    parts = str(text).split("\n") if line_breaks else [str(text)]
    return '"' + "\\n".join(one_line(p).replace("\\", "\\\\").replace('"', '\\"') for p in parts) + '"'


def c_comment(text: Any) -> str:
    r"""``text`` for the inside of a C block comment: :func:`escape`'s one line, with every ``*/`` broken as
    ``*\/`` so that no name can end the comment (no text escapes to one holding ``*\/``: still injective).

    >>> print(c_comment("a */ b"))
    a *\/ b
    """
    return escape(text).replace("*/", "*\\/")


def c_string(text: Any) -> str:
    """``text`` as a C string literal's contents: printable ASCII as is (``"``, ``\\`` and ``?`` escaped, the
    last against trigraphs), every other byte of its UTF-8 as a three-digit octal escape (a hex escape would
    swallow the hex digits after it).

    >>> c_string('a"b\\n??/é')
    'a\\\\"b\\\\012\\\\?\\\\?/\\\\303\\\\251'
    """
    out = []
    for byte in str(text).encode("utf-8", "surrogatepass"):
        ch = chr(byte)
        if ch in '"\\?':
            out.append("\\" + ch)
        elif 0x20 <= byte < 0x7f:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return "".join(out)


def xml_attribute(text: Any) -> str:
    """``text`` as the value of a double-quoted XML attribute (an FMU's modelDescription.xml): one line as
    :func:`one_line` shows it (XML 1.0 has no control characters), with ``&``, ``<``, ``>`` and ``"`` as
    entities."""
    return (one_line(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))
