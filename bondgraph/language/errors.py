"""Errors a user can cause. Each carries a one-line message that names the element, bond or parameter at fault,
so the CLI can print it as ``error: ...`` without a traceback."""

from __future__ import annotations


class BondGraphError(Exception):
    """Base class of every error caused by the model or its parameters (not by a bug in the compiler)."""


class ModelError(BondGraphError):
    """The graph is ill formed: unknown kind, dangling port, size mismatch, duplicate name, bad law."""


class ParameterError(BondGraphError):
    """A parameter is unknown, non-numeric or non-physical."""


class CausalityError(BondGraphError):
    """Causal conflict, or a derivative causality / algebraic loop the compiler cannot eliminate."""


class OutputError(BondGraphError, OSError):
    """An output cannot be written where the user asked for it (a folder in the way, no permission, a full
    disk, an unknown suffix), or belongs to the user and is not the compiler's to replace. Also an OSError, so
    code that catches write failures as OSError keeps working."""
