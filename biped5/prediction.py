"""The controller's prediction model: one phase's dynamics, discretised, with sensitivities.

Each control interval dt is split into ``substeps`` semi-implicit Euler steps of
h = dt / substeps: v+ = v + h a(q, v, T), q+ = q + h v+. The state sensitivities to the
torque sequence are propagated forward by the chain rule through Pinocchio's analytical
derivatives of a (ABA derivatives in SSP, constraintDynamics derivatives in DSP).

At every substep (the measured state first) the rollout also returns the ground
reactions on both feet, which the contact-cone constraints need: the
total reaction is the whole-body momentum balance F = m (a_CoM - g) (closed form,
``chain``; ``dynamics.ground_reaction`` is its Pinocchio reference); in DSP the rear foot carries lambda and the front (stance) foot the rest.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import dynamics
from .chain import PlanarChain
from .log import PHASE_SSP
from .model import Biped

#: Columns of ``Rollout.contact_force``: stance (front) foot (x, normal), rear foot (x, normal).
CONTACT_COLUMNS = ("stance_fx", "stance_fn", "rear_fx", "rear_fn")


@dataclasses.dataclass(frozen=True)
class Rollout:
    """Predicted states x_i = (q_i, v_i), i = 1..n_p, and dx_i/dU (when asked for).

    Attributes:
        q, v: (n_p, 5) [rad], [rad/s].
        dq_dU, dv_dU: (n_p, 5, 5 n_c) sensitivities, or None.
        contact_force: (n_p substeps, 4) ground reactions [N] at the start of every
            substep (the first at the measured state), columns CONTACT_COLUMNS (rear
            columns zero in SSP); contact_force_dU: (n_p substeps, 4, 5 n_c), or None.
    """

    q: np.ndarray
    v: np.ndarray
    dq_dU: np.ndarray | None
    dv_dU: np.ndarray | None
    contact_force: np.ndarray
    contact_force_dU: np.ndarray | None

    @property
    def rear_normal_force(self) -> np.ndarray:
        """DSP rear-foot normal force lambda_z [N] at the start of each substep."""
        return self.contact_force[:, 3]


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
        self.chain = PlanarChain(biped.model, ("hip", "swing_ankle"))
        self._gravity = np.array([0.0, -biped.model.gravity.linear[2]])  # m (a - g) = m a + (0, m g)

    def _acceleration(self, phase, q, v, tau, anchor, derivatives):
        """(qdd, its partials (dq, dv, dtau), rear force (x, z), its partials); None unless
        derivatives; the rear force is zero in SSP."""
        model, data = self.biped.model, self.biped.data
        if phase == PHASE_SSP:
            if not derivatives:
                return dynamics.free_acceleration(model, data, q, v, tau), None, np.zeros(2), None
            a, da_dq, da_dv, da_dtau = dynamics.free_acceleration_derivatives(model, data, q, v, tau)
            return a, (da_dq, da_dv, da_dtau), np.zeros(2), None
        solution = dynamics.constrained_acceleration(self.biped, q, v, tau, anchor, self.baumgarte, derivatives)
        return solution.qdd, solution.derivatives, solution.rear_force, solution.rear_force_derivatives

    def rollout(self, phase: int, q0, v0, U: np.ndarray, anchor=None, derivatives: bool = True) -> Rollout:
        """Predict from (q0, v0) under U (n_c, 5) [N m] held over each dt.

        The loop over substeps holds only what must be sequential (one Pinocchio call and
        the sensitivity recursion per substep); the ground reactions at every substep are
        then computed for all substeps at once from the closed-form CoM acceleration
        (``chain.PlanarChain``): F = m (a_CoM + g), minus the rear-foot lambda in DSP.
        """
        n_u, n_p, n_sub = U.size, self.n_p, self.substeps
        n_s = n_p * n_sub
        h = self.dt / n_sub
        q, v = np.array(q0, float), np.array(v0, float)
        qs, vs = np.zeros((n_p, 5)), np.zeros((n_p, 5))
        Q, V, A, rear = np.zeros((n_s, 5)), np.zeros((n_s, 5)), np.zeros((n_s, 5)), np.zeros((n_s, 2))
        if derivatives:
            dq, dv = np.zeros((5, n_u)), np.zeros((5, n_u))
            dqs, dvs = np.zeros((n_p, 5, n_u)), np.zeros((n_p, 5, n_u))
            dQ, dV, dA, d_rear = (np.zeros((n_s, 5, n_u)), np.zeros((n_s, 5, n_u)), np.zeros((n_s, 5, n_u)),
                                  np.zeros((n_s, 2, n_u)))
        for i in range(n_p):
            j = torque_index(i, self.n_c)
            tau = U[j]
            columns = slice(5 * j, 5 * j + 5)
            for k in range(n_sub):
                n = i * n_sub + k
                a, partials, rear[n], rear_partials = self._acceleration(phase, q, v, tau, anchor, derivatives)
                Q[n], V[n], A[n] = q, v, a
                if derivatives:
                    da_dq, da_dv, da_dtau = partials
                    da_dU = da_dq @ dq + da_dv @ dv
                    da_dU[:, columns] += da_dtau
                    dQ[n], dV[n], dA[n] = dq, dv, da_dU
                    if rear_partials is not None:
                        l_dq, l_dv, l_dtau = rear_partials
                        d_rear[n] = l_dq @ dq + l_dv @ dv
                        d_rear[n][:, columns] += l_dtau
                    dv = dv + h * da_dU
                    dq = dq + h * dv
                v = v + h * a
                q = q + h * v
            qs[i], vs[i] = q, v
            if derivatives:
                dqs[i], dvs[i] = dq, dv
        points = self.chain.evaluate(Q, V, A, derivatives)
        com = self.chain.index("com")
        mass = self.chain.total_mass
        forces = np.zeros((n_s, 4))
        forces[:, :2] = mass * (points.acceleration[:, com] + self._gravity) - rear
        forces[:, 2:] = rear
        if not derivatives:
            return Rollout(qs, vs, None, None, forces, None)
        total_dU = mass * (np.einsum("ncj,nju->ncu", points.acceleration_dq[:, com], dQ)
                           + np.einsum("ncj,nju->ncu", points.acceleration_dv[:, com], dV)
                           + np.einsum("ncj,nju->ncu", points.acceleration_da[:, com], dA))
        forces_dU = np.concatenate((total_dU - d_rear, d_rear), axis=1)
        return Rollout(qs, vs, dqs, dvs, forces, forces_dU)
