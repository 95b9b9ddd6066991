"""biped5: trajectory-free NMPC walking of a planar 5-link biped (adaptive foot placement).

The names below are imported on first use (PEP 562), so ``import biped5`` and the
``biped5`` command start without loading Pinocchio: a Ctrl-C while the command starts
up is then caught by ``biped5.entry`` like any other (one line, exit 130).
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING

from . import numerics as _numerics

_numerics.pin_kernels()  # before anything imports numpy: the same last bits on every x86-64 CPU

__version__ = "0.1.0"

#: public name -> the submodule that defines it
_EXPORTS = {
    "ImpactOutcome": "contact", "cone_violation": "contact", "Terrain": "terrain",
    "NmpcController": "controller",
    "Biped5Error": "errors", "ConfigError": "errors", "ModelError": "errors", "SolverError": "errors",
    "StateError": "errors",
    "WalkLog": "log",
    "Biped": "model", "load_model": "model", "q_from_theta": "model", "relabel": "model", "theta_from_q": "model",
    "HorizonProblem": "nmpc", "NmpcConfig": "nmpc",
    "Plant": "plant", "PlantConfig": "plant", "Push": "plant",
    "WalkConfig": "scenario", "WalkResult": "scenario", "paper_scenario": "scenario", "run_walk": "scenario",
    "PlantState": "state",
    "summarize": "summary",
    "config_from_log": "config_io", "config_to_toml": "config_io", "load_config": "config_io",
    "PredictedImpact": "prediction", "Predictor": "prediction", "Rollout": "prediction",
    "SqpSettings": "sqp", "SqpSolver": "sqp",
}

__all__ = [  # (a literal list, so linters see the re-exports below; a test holds it to _EXPORTS)
    "Biped", "Biped5Error", "ConfigError", "HorizonProblem", "ImpactOutcome", "ModelError", "NmpcConfig",
    "NmpcController", "Plant", "PlantConfig", "PlantState", "PredictedImpact", "Predictor", "Push", "Rollout",
    "SolverError", "SqpSettings", "SqpSolver", "StateError", "Terrain", "WalkConfig", "WalkLog", "WalkResult", "__version__",
    "cone_violation", "config_from_log", "config_to_toml", "load_config", "load_model",
    "paper_scenario", "q_from_theta", "relabel", "run_walk", "summarize", "theta_from_q",
]


def __getattr__(name: str):
    """A public name, or a submodule (``biped5.log`` after ``import biped5``), on first use."""
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'biped5' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


if TYPE_CHECKING:  # the eager imports, for type checkers and editors
    from .config_io import config_from_log, config_to_toml, load_config
    from .contact import ImpactOutcome, cone_violation
    from .controller import NmpcController
    from .errors import Biped5Error, ConfigError, ModelError, SolverError, StateError
    from .log import WalkLog
    from .model import Biped, load_model, q_from_theta, relabel, theta_from_q
    from .nmpc import HorizonProblem, NmpcConfig
    from .plant import Plant, PlantConfig, Push
    from .prediction import PredictedImpact, Predictor, Rollout
    from .scenario import WalkConfig, WalkResult, paper_scenario, run_walk
    from .sqp import SqpSettings, SqpSolver
    from .terrain import Terrain
    from .state import PlantState
    from .summary import summarize
