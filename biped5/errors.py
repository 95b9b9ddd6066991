"""Exception hierarchy of biped5 (everything raised on purpose derives from Biped5Error),
and the small predicates every config dataclass validates its fields with."""

import math
import numbers


#: exit codes of the command line: a refused input or output, Ctrl-C (128 + SIGINT), and
#: standard output closed by its reader (128 + SIGPIPE, what a shell reports for ``| head``)
EXIT_USAGE, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE = 2, 130, 141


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


def is_finite_number(value) -> bool:
    """A finite real number (Python or NumPy scalar); bool is refused although it is an int."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def is_integer(value) -> bool:
    """An integer (Python or NumPy scalar), bool refused."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def require(condition: bool, message: str) -> None:
    """Raise ConfigError(message) unless condition holds."""
    if not condition:
        raise ConfigError(message)
