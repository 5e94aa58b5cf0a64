"""The runtime's version, and the check a generated module makes on import."""

VERSION = "1.7.1"


def require(wanted):
    """Raise ImportError unless this runtime serves a module compiled for runtime ``wanted`` ("major.minor"):
    the same major version, and a minor version at least as new."""
    have = tuple(int(part) for part in VERSION.split(".")[:2])
    need = tuple(int(part) for part in str(wanted).split(".")[:2])
    if have[0] != need[0] or have < need:
        raise ImportError(f"this module was compiled for bondgraph runtime {wanted}, but runtime {VERSION} is "
                          f"installed: recompile it with `bondgraph compile`, or compile with --standalone")
