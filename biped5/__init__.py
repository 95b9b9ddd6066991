"""biped5: trajectory-free NMPC walking of a planar 5-link biped (adaptive foot placement)."""

from .contact import ImpactOutcome, cone_violation, ground_height
from .controller import NmpcController
from .errors import Biped5Error, ConfigError, ModelError, SolverError, StateError
from .log import WalkLog
from .model import Biped, load_model, q_from_theta, relabel, theta_from_q
from .nmpc import HorizonProblem, NmpcConfig
from .plant import Plant, PlantConfig, PlantState, Push
from .scenario import WalkConfig, WalkResult, paper_scenario, run_walk, summarize
from .config_io import config_from_log, config_to_toml, load_config
from .prediction import PredictedImpact, Predictor, Rollout
from .sqp import SqpSettings, SqpSolver

__version__ = "0.1.0"

__all__ = [
    "Biped", "Biped5Error", "ConfigError", "HorizonProblem", "ImpactOutcome", "ModelError", "NmpcConfig",
    "NmpcController", "Plant", "PlantConfig", "PlantState", "PredictedImpact", "Predictor", "Push", "Rollout",
    "SolverError", "SqpSettings", "SqpSolver", "StateError", "WalkConfig", "WalkLog", "WalkResult", "__version__",
    "cone_violation", "config_from_log", "config_to_toml", "ground_height", "load_config", "load_model", "paper_scenario", "q_from_theta", "relabel",
    "run_walk", "summarize", "theta_from_q",
]
