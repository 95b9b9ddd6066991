"""The support phase and the measured state of the robot: the types the plant, the
controller, the prediction and the log all speak (SPEC section 2).

Defined here, below all of them, so none of them imports another for a type.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from .errors import StateError
from .model import check_state


class Phase(enum.IntEnum):
    """Support phase of a plant state. The int is what a log stores (``phase``,
    ``nmpc_phase``), so logs written before this enum existed read the same."""

    DSP = 0  # double support: both feet on the ground
    SSP = 1  # single support: the swing foot in the air


@dataclasses.dataclass(frozen=True)
class PlantState:
    """What the controller measures at time t.

    Attributes:
        t: time [s]. phase: Phase.DSP or Phase.SSP. q [rad], v [rad/s]: joint state.
        stance_ankle_x: x_b, world x of the stance ankle [m].
        rear_anchor: DSP only, the rear ankle relative to the stance ankle (x, z) [m].
        stance_leg: physical leg (0 = A, 1 = B) that is the model's stance leg.
    """

    t: float
    phase: int
    q: np.ndarray
    v: np.ndarray
    stance_ankle_x: float = 0.0
    rear_anchor: np.ndarray | None = None
    stance_leg: int = 0

    def __post_init__(self) -> None:
        check_state(self.q, self.v)
        if self.phase not in (Phase.DSP, Phase.SSP):
            raise StateError(f"phase must be Phase.DSP (0) or Phase.SSP (1), got {self.phase}")
        if self.phase == Phase.DSP and self.rear_anchor is None:
            raise StateError("a DSP state needs rear_anchor (the rear ankle position)")
