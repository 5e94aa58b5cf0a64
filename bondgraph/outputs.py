"""Output paths, checked before any work starts: a long run must not end in a traceback because its
``--out`` is a folder, read-only or has a suffix nothing can write.

:func:`check_file` and :func:`check_folder` only look (they create nothing); the final write still goes
through ``codegen.atomic_write``, whose failure (a race, a full disk) is an :class:`OutputError` naming the
path, and :func:`writing` adds the flag to it.
"""

from __future__ import annotations

import contextlib
import os
import stat
from pathlib import Path
from typing import Iterable, Iterator

from .language.errors import OutputError

#: Picture formats every matplotlib install writes (the Agg, PDF, PS and SVG backends).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")


def _name(flag: str, path: Path) -> str:
    return f"{flag} '{path}'" if flag else f"'{path}'"


def _writable_parent(flag: str, path: Path) -> None:
    """The nearest existing ancestor of ``path`` must be a folder we may create entries in (atomic writes
    put a temporary file beside the target, and missing folders are created)."""
    parent = path.parent
    while not parent.exists():
        if parent.is_symlink():  # a dangling link: mkdir would fail on it
            raise OutputError(f"{_name(flag, path)}: '{parent}' is a broken symbolic link")
        if parent == parent.parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{_name(flag, path)}: '{parent}' is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{_name(flag, path)}: directory '{parent}' is not writable")


def _read_only(path: Path) -> bool:
    """A file marked read-only (no write bit for anyone) is refused even where the user could replace it
    (its folder is writable, or the user is root): marking a file read-only means "keep it"."""
    mode = path.stat().st_mode
    return not os.access(path, os.W_OK) or not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def check_file(path: str | Path, flag: str, suffixes: Iterable[str] | None = None) -> Path:
    """Refuse, with one line naming ``flag`` and ``path``, a file output that cannot be written: a suffix
    outside ``suffixes`` (compared case-insensitively; None allows any), a folder or other non-file in the
    way, a read-only file, or a parent that is not a writable folder. Returns the path."""
    path = Path(path)
    if suffixes is not None:
        allowed = tuple(s.lower() for s in suffixes)
        if path.suffix.lower() not in allowed:
            got = f"'{path.suffix}'" if path.suffix else "no suffix"
            raise OutputError(f"{_name(flag, path)}: must end in {', '.join(allowed)} (got {got})")
    if path.is_dir():
        raise OutputError(f"{_name(flag, path)} is a directory")
    if path.exists():
        if not path.is_file():
            raise OutputError(f"{_name(flag, path)} exists and is not a regular file")
        if _read_only(path):
            raise OutputError(f"{_name(flag, path)} is read-only")
    elif path.is_symlink():
        raise OutputError(f"{_name(flag, path)} is a broken symbolic link")
    _writable_parent(flag, path)
    return path


def check_folder(path: str | Path, flag: str) -> Path:
    """Refuse a folder output (``--vtk DIR``) that cannot be written: a file in the way, a folder that is not
    writable, or a parent that is not a writable folder. Returns the path."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputError(f"{_name(flag, path)} exists and is not a directory")
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f"{_name(flag, path)}: directory is not writable")
        return path
    if path.is_symlink():
        raise OutputError(f"{_name(flag, path)} is a broken symbolic link")
    _writable_parent(flag, path)
    return path


def distinct(outputs: Iterable[tuple[str, str | Path | None]],
             inputs: Iterable[tuple[str, str | Path]] = ()) -> None:
    """Refuse an output that is one of the command's inputs (``run m.py --out m.npz`` would replace the
    module's sidecar) or the output of another flag (they would overwrite each other)."""
    taken = {Path(os.path.abspath(path)): f"is {label}" for label, path in inputs}
    for flag, path in outputs:
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in taken:
            raise OutputError(f"{flag} '{path}' {taken[key]}; choose another path")
        taken[key] = f"is also the output of {flag}"


@contextlib.contextmanager
def writing(flag: str, path: str | Path) -> Iterator[None]:
    """Turn a failed final write into one line naming the flag and the path."""
    try:
        yield
    except OutputError as exc:
        text = str(exc)
        raise OutputError(text if text.startswith(f"{flag} ") else f"{flag}: {text}") from None
    except OSError as exc:
        reason = exc.strerror or str(exc)
        culprit = f" ('{exc.filename}')" if exc.filename and str(exc.filename) != str(path) else ""
        raise OutputError(f"{_name(flag, Path(path))}: cannot write: {reason}{culprit}") from None
