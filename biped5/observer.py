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
answer unique (choice C33).

Where the prediction did not model what happened, there is no correction: a lift-off in
between, or a control call off the period's grid (the plant calls the controller at a
lift-off), keeps the estimate as it is (joint 1 is still the same stance ankle); an
impact (another stance leg or stance foot) resets it to zero.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import is_finite_number, require
from .prediction import Predictor
from .state import PlantState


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
        predictor: the controller's prediction model (its biped, substeps, integrator and
            Baumgarte gains; the observer predicts one control period with them). dt: control period [s].
        limit: the estimate is clipped to +-limit [N m] (a failed prediction is no push).
    """

    def __init__(self, predictor: Predictor, dt: float, limit: float = 1000.0) -> None:
        require(is_finite_number(dt) and dt > 0, f"PushObserver dt must be a finite number > 0 [s], got {dt!r}")
        require(is_finite_number(limit) and limit > 0,
                f"PushObserver limit must be a finite number > 0 [N m], got {limit!r}")
        self.predictor = Predictor(predictor.biped, dt, 1, 1, predictor.substeps, predictor.baumgarte,
                                   integrator=predictor.integrator)
        self.dt, self.limit = dt, limit
        self.value = 0.0
        self._expected: _Expectation | None = None

    def disturbance(self) -> np.ndarray:
        """The estimate as a generalized torque (5,) [N m]."""
        return np.array([self.value, 0.0, 0.0, 0.0, 0.0])

    def estimate(self, state: PlantState) -> np.ndarray:
        """Correct the estimate with the state measured now; returns ``disturbance()``."""
        expected, self._expected = self._expected, None
        if expected is None:
            return self.disturbance()
        if (expected.stance_leg, expected.stance_ankle_x) != (state.stance_leg, state.stance_ankle_x):
            self.value = 0.0  # an impact: another stance ankle
            return self.disturbance()
        if abs(state.t - expected.t) > 1e-9 or expected.phase != state.phase:
            return self.disturbance()  # a lift-off or an off-grid call: not what was predicted
        r = expected.response
        correction = float(r @ (np.asarray(state.v, float) - expected.v)) / (self.dt * float(r @ r))
        self.value = float(np.clip(self.value + correction, -self.limit, self.limit))
        return self.disturbance()

    def expect(self, state: PlantState, plan: np.ndarray, response: np.ndarray) -> None:
        """Record what the torque about to be held (the plan's first move) should lead to;
        ``response``: d qdd / d tau_1 at the state (``Predictor.push_response``)."""
        first_move = np.append(np.asarray(plan, float)[:5], np.zeros(self.predictor.n_u - 5))  # one interval, no impact
        rollout = self.predictor.rollout(state.phase, state.q, state.v, first_move, state.rear_anchor,
                                         derivatives=False, through_impact=False, disturbance=self.disturbance(),
                                         stance_ankle_x=state.stance_ankle_x)
        self._expected = _Expectation(state.t + self.dt, state.phase, state.stance_leg, state.stance_ankle_x,
                                      rollout.v[0], response)
