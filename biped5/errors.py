"""Exception hierarchy of biped5: everything raised on purpose derives from Biped5Error."""


class Biped5Error(Exception):
    """Root of every error biped5 raises on purpose."""


class ModelError(Biped5Error):
    """The robot description (URDF) is missing, malformed or has the wrong structure."""


class ConfigError(Biped5Error, ValueError):
    """A parameter is out of its allowed range; the message names it and the range."""


class StateError(Biped5Error, ValueError):
    """A state (q, v, time) is non-finite or of the wrong shape."""


class SolverError(Biped5Error):
    """An optimisation subproblem failed (wrapped, never leaked from the engine)."""
