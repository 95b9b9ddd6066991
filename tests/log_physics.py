"""Physical facts recomputed from a walk log's own samples, independent of the plant's verdicts.

The plant logs the ground reactions it computed and ends a run whose reactions leave the
contact cone; a test that re-reads those reactions against the cone only repeats the plant's
check. Here the total ground reaction is recomputed from the logged CoM motion, F = m (a_CoM + g)
(the whole-body momentum balance), and the centre of pressure from the logged ankle torque.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from biped5.model import GRAVITY


@dataclasses.dataclass(frozen=True)
class GroundForce:
    """The ground reaction over each 1 ms plant interval [t_k, t_k+1] where it is smooth.

    Attributes:
        from_com: m (a_CoM + g), a_CoM the interval's mean CoM acceleration (x, vertical) [N].
        logged: the mean of the logged stance + rear reactions at the interval's ends [N].
        phase: the interval's phase (Phase ints).
        ankle_torque: the stance ankle's torque held over it [N m].
    """

    from_com: np.ndarray
    logged: np.ndarray
    phase: np.ndarray
    ankle_torque: np.ndarray

    @property
    def residual(self) -> np.ndarray:
        """|from_com - logged| per interval and axis [N]."""
        return np.abs(self.from_com - self.logged)


def ground_force(log, total_mass: float) -> GroundForce:
    """The reactions over the intervals whose torque and disturbance are held and which
    hold no event (lift-off, impact, push edge) and no phase change: there the CoM's
    acceleration is smooth, so its mean over the interval matches the mean of the end
    samples' reactions to the integrator's accuracy."""
    t, velocity = log.t, log.com_velocity
    held = (np.all(log.torque[:-1] == log.torque[1:], axis=1)
            & np.all(log.disturbance[:-1] == log.disturbance[1:], axis=1)
            & (log.phase[:-1] == log.phase[1:]))
    for time in log.arrays["event_time"]:
        held &= ~((t[:-1] <= time + 1e-9) & (t[1:] >= time - 1e-9))
    acceleration = np.diff(velocity, axis=0) / np.diff(t)[:, None]
    from_com = total_mass * (acceleration + np.array([0.0, GRAVITY]))
    total = log.stance_force + log.rear_force
    logged = 0.5 * (total[:-1] + total[1:])
    return GroundForce(from_com[held], logged[held], log.phase[:-1][held], log.torque[:-1, 0][held])
