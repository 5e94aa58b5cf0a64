"""The errors a generated module raises (every generated module shares these classes)."""


class ParameterError(ValueError):
    """A parameter override is unknown, structural, non-numeric or non-physical."""


class SimulationError(RuntimeError):
    """The integration failed or produced non-finite values."""


class SidecarError(ParameterError):
    """The sidecar .npz beside a module is missing, corrupt or from another compile: recompile."""
