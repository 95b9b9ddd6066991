"""A push observer: the unmeasured external torque on joint 1, from the prediction error.

The controller measures the state, not the push. Over one control period the torque it
held and the state it started from predict the next state (the prediction model,
``Predictor.rollout``, with the current estimate d); the measured velocity differs by

    e = v_measured - v_predicted  ~  dt (d qdd / d tau_1) (T_ext,1 - d),

so the estimate is corrected by the least-squares solution of that line,
d += (r . e) / (dt r . r), r = d qdd / d tau_1 at the state the prediction started from
(``Predictor.push_response``). One correction per control period: a constant push is
found in one period, and its end is seen one period later. The estimate acts on joint 1
only, the push's input (SPEC section 4): in double support a generalized torque is seen
only through its effect in the 3 free directions, and joint 1 is the prior that makes the
answer unique (choice C33). Any phase change in between (lift-off, impact, relabelling),
and a control call off the period's grid (the plant calls the controller at a lift-off),
resets the estimate to zero: the prediction did not model it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .plant import PlantState
from .prediction import Predictor


@dataclasses.dataclass(frozen=True)
class _Expectation:
    t: float  # when the prediction is due: one control period after it was made [s]
    phase: int
    stance_leg: int
    stance_ankle_x: float
    v: np.ndarray  # predicted velocity one control period ahead [rad/s]
    response: np.ndarray  # d qdd / d tau_1 at the state the prediction started from


class PushObserver:
    """Estimate of the external generalized torque on joint 1 [N m] (``estimate``), from
    what the previous control step predicted (``expect``).

    Args:
        predictor: the controller's prediction model. dt: control period [s].
        limit: the estimate is clipped to +-limit [N m] (a failed prediction is no push).
    """

    def __init__(self, predictor: Predictor, dt: float, limit: float = 1000.0) -> None:
        self.predictor, self.dt, self.limit = predictor, dt, limit
        self.value = 0.0
        self._expected: _Expectation | None = None

    def disturbance(self) -> np.ndarray:
        """The estimate as a generalized torque (5,) [N m]."""
        return np.array([self.value, 0.0, 0.0, 0.0, 0.0])

    def estimate(self, state: PlantState) -> np.ndarray:
        """Correct the estimate with the state measured now; returns ``disturbance()``."""
        expected, self._expected = self._expected, None
        if expected is None or abs(state.t - expected.t) > 1e-9 or (
                expected.phase, expected.stance_leg, expected.stance_ankle_x) != (
                state.phase, state.stance_leg, state.stance_ankle_x):
            self.value = 0.0
            return self.disturbance()
        r = expected.response
        correction = float(r @ (np.asarray(state.v, float) - expected.v)) / (self.dt * float(r @ r))
        self.value = float(np.clip(self.value + correction, -self.limit, self.limit))
        return self.disturbance()

    def expect(self, state: PlantState, plan: np.ndarray, response: np.ndarray) -> None:
        """Record what the torque about to be held (the plan's first move) should lead to;
        ``response``: d qdd / d tau_1 at the state (``Predictor.push_response``)."""
        rollout = self.predictor.rollout(state.phase, state.q, state.v, plan, state.rear_anchor, derivatives=False,
                                         through_impact=False, disturbance=self.disturbance())
        if rollout.phase[0] != state.phase:
            self._expected = None
            return
        self._expected = _Expectation(state.t + self.dt, state.phase, state.stance_leg, state.stance_ankle_x,
                                      rollout.v[0], response)
