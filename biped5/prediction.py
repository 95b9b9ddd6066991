"""The controller's prediction model: one phase's dynamics, discretised, with sensitivities.

Each control interval dt is split into ``substeps`` semi-implicit Euler steps of
h = dt / substeps: v+ = v + h a(q, v, T), q+ = q + h v+. The state sensitivities to the
torque sequence are propagated forward by the chain rule through Pinocchio's analytical
derivatives of a (ABA derivatives in SSP, KKT derivatives in DSP).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import dynamics
from .log import PHASE_SSP
from .model import Biped


@dataclasses.dataclass(frozen=True)
class Rollout:
    """Predicted states x_i = (q_i, v_i), i = 1..n_p, and dx_i/dU (when asked for).

    Attributes:
        q, v: (n_p, 5) [rad], [rad/s].
        dq_dU, dv_dU: (n_p, 5, 5 n_c) sensitivities, or None.
        rear_normal_force: DSP, (n_p,) rear-foot lambda_z [N] at the last substep of each
            interval (zeros in SSP); rear_normal_force_dU its (n_p, 5 n_c) derivative.
    """

    q: np.ndarray
    v: np.ndarray
    dq_dU: np.ndarray | None
    dv_dU: np.ndarray | None
    rear_normal_force: np.ndarray
    rear_normal_force_dU: np.ndarray | None


def torque_index(i: int, n_c: int) -> int:
    """Which control move acts on prediction interval i (the last one is held)."""
    return min(i, n_c - 1)


class Predictor:
    """Rolls one phase's model forward over the horizon.

    Args:
        biped: the controller's model. dt: control period [s]. n_p, n_c: horizons.
        substeps: Euler steps per control period.
        baumgarte: DSP drift control used in prediction.
    """

    def __init__(self, biped: Biped, dt: float, n_p: int, n_c: int, substeps: int,
                 baumgarte: dynamics.Baumgarte = dynamics.Baumgarte()) -> None:
        self.biped, self.dt, self.n_p, self.n_c = biped, dt, n_p, n_c
        self.substeps, self.baumgarte = substeps, baumgarte

    def _acceleration(self, phase, q, v, tau, anchor, derivatives):
        """(qdd, its partials, lambda_z, its partials); partials None unless derivatives."""
        if phase == PHASE_SSP:
            if not derivatives:
                return dynamics.free_acceleration(self.biped.model, self.biped.data, q, v, tau), None, 0.0, None
            a, da_dq, da_dv, da_dtau = dynamics.free_acceleration_derivatives(
                self.biped.model, self.biped.data, q, v, tau)
            return a, (da_dq, da_dv, da_dtau), 0.0, None
        solution = dynamics.constrained_acceleration(self.biped, q, v, tau, anchor, self.baumgarte, derivatives)
        force_partials = None
        if derivatives:
            force_partials = tuple(d[1] for d in solution.rear_force_derivatives)
        return solution.qdd, solution.derivatives, solution.rear_force[1], force_partials

    def rollout(self, phase: int, q0, v0, U: np.ndarray, anchor=None, derivatives: bool = True) -> Rollout:
        """Predict from (q0, v0) under U (n_c, 5) [N m] held over each dt."""
        n_u = U.size
        h = self.dt / self.substeps
        q, v = np.array(q0, float), np.array(v0, float)
        dq = np.zeros((5, n_u))
        dv = np.zeros((5, n_u))
        qs, vs, dqs, dvs = [], [], [], []
        forces = np.zeros(self.n_p)
        forces_dU = np.zeros((self.n_p, n_u)) if derivatives else None
        for i in range(self.n_p):
            j = torque_index(i, self.n_c)
            tau = U[j]
            columns = slice(5 * j, 5 * j + 5)
            for _ in range(self.substeps):
                a, partials, forces[i], force_partials = self._acceleration(phase, q, v, tau, anchor, derivatives)
                if force_partials is not None:
                    forces_dU[i] = force_partials[0] @ dq + force_partials[1] @ dv
                    forces_dU[i, columns] += force_partials[2]
                if derivatives:
                    da_dq, da_dv, da_dtau = partials
                    da_dU = da_dq @ dq + da_dv @ dv
                    da_dU[:, columns] += da_dtau
                    dv = dv + h * da_dU
                    dq = dq + h * dv
                v = v + h * a
                q = q + h * v
            qs.append(q.copy())
            vs.append(v.copy())
            if derivatives:
                dqs.append(dq.copy())
                dvs.append(dv.copy())
        if not derivatives:
            return Rollout(np.array(qs), np.array(vs), None, None, forces, None)
        return Rollout(np.array(qs), np.array(vs), np.array(dqs), np.array(dvs), forces, forces_dU)
