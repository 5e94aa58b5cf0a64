"""Files the compiler and its applications write: atomically (a reader never sees half a file, a failure
leaves the old one) and deterministically (the same arrays give the same bytes)."""

from __future__ import annotations

import io
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from .errors import OutputError


def atomic_write(path: Path, data: bytes) -> None:
    """Write to a temporary file in the same folder, then rename over the target. Any failure (no such
    folder, no permission, a folder in the way, a full disk) is an OutputError naming ``path``, and leaves
    the target as it was."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a written file should look like any other
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        where = f" ('{exc.filename}')" if exc.filename and str(exc.filename) not in (str(path), str(tmp)) else ""
        raise OutputError(f"cannot write '{path}': {exc.strerror or exc}{where}") from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


def zip_members(members: dict[str, bytes]) -> bytes:
    """A zip archive of ``members`` with fixed timestamps, in name order."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(members):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, members[name])
    return buffer.getvalue()


def npy_members(arrays: dict[str, np.ndarray]) -> dict[str, bytes]:
    """Each array as the bytes of its ``<name>.npy`` member, in name order."""
    members = {}
    for name in sorted(arrays):
        payload = io.BytesIO()
        np.lib.format.write_array(payload, np.ascontiguousarray(arrays[name]), allow_pickle=False)
        members[name + ".npy"] = payload.getvalue()
    return members
