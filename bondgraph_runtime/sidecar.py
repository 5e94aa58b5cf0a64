"""The sidecar .npz and the proof that it is a module's own (numpy only): one more array, ``bondgraph.sidecar``,
holds JSON with the sha256 of the other members. The compiler's ownership checks (codegen/ownership.py)
and every generated module's loader use the same digest.
"""

import hashlib
import io
import json
import zipfile

import numpy

SIDECAR_KEY = "bondgraph.sidecar"


def read_members(path):
    """Every member of the zip archive at ``path``, as bytes (a corrupt member raises zipfile.BadZipFile)."""
    with zipfile.ZipFile(path) as archive:
        return {info.filename: archive.read(info) for info in archive.infolist()}


def members_digest(members):
    """sha256 over the members (name and content) other than the ownership key, in name order."""
    digest = hashlib.sha256()
    for name in sorted(members):
        if name != SIDECAR_KEY + ".npy":
            digest.update(name.encode() + b"\0" + hashlib.sha256(members[name]).digest())
    return digest.hexdigest()


def claimed_digest(members):
    """The digest the key member claims; KeyError without a key, ValueError for a malformed one."""
    raw = members[SIDECAR_KEY + ".npy"]
    try:
        return json.loads(str(numpy.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)[()]))["digest"]
    except (TypeError, KeyError, IndexError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise ValueError(f"malformed '{SIDECAR_KEY}' array ({type(exc).__name__})") from None


def load_sidecar(path, expected, error):
    """The arrays of the sidecar at ``path``, once its key proves they are the ones digested as ``expected``;
    otherwise ``error`` (an exception class) with one line: missing, corrupt or stale, and what to do."""
    fix = "recompile the model with `bondgraph compile`"
    try:
        members = read_members(path)
        arrays = {name[:-4]: numpy.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
                  for name, raw in members.items() if name.endswith(".npy")}
    except FileNotFoundError:
        raise error(f"sidecar '{path}' is missing; {fix}") from None
    except Exception as exc:  # not a zip, a bad CRC or deflate stream, a bad .npy header, unreadable
        raise error(f"sidecar '{path}' is corrupt or unreadable ({type(exc).__name__}: {exc}); {fix}") from None
    try:
        claimed = claimed_digest(members)
    except KeyError:
        raise error(f"sidecar '{path}' has no '{SIDECAR_KEY}' key (not written by this version of "
                    f"bondgraph); {fix}") from None
    except ValueError:
        raise error(f"sidecar '{path}' is corrupt (its '{SIDECAR_KEY}' key is malformed); {fix}") from None
    if members_digest(members) != claimed:
        raise error(f"sidecar '{path}' is corrupt (its arrays do not match its digest); {fix}")
    if claimed != expected:
        raise error(f"sidecar '{path}' is stale (written by another compile than this module); {fix}")
    del arrays[SIDECAR_KEY]
    return arrays
