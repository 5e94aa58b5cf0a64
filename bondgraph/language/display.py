"""How Jupyter shows the compiler's objects. The LaTeX forms live in an application module
(``bondgraph.latex``), which registers them here: the language and the passes need not import it."""

from __future__ import annotations

from typing import Any, Callable

_LATEX: dict[type, Callable[[Any], str]] = {}


def register_latex(cls: type, form: Callable[[Any], str]) -> None:
    """Show instances of ``cls`` in Jupyter as ``form(instance)`` (LaTeX)."""
    _LATEX[cls] = form


def latex_of(obj: Any) -> str | None:
    """The registered LaTeX form of ``obj``; None (Jupyter then shows its text form) if there is none."""
    for cls in type(obj).__mro__:
        if cls in _LATEX:
            return _LATEX[cls](obj)
    return None
