"""Equations of motion of SPEC section 2: single support, double support, impact.

The single-support functions take any fixed-base Pinocchio model (they are tested on
example-robot-data's double pendulum too); double support and impact act on a ``Biped``,
whose swing ankle is the contact point. All torques are generalized forces on q [N m].
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from .model import Biped


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """D(q) [kg m^2] from CRBA (symmetrised: Pinocchio fills the upper triangle)."""
    upper = pin.crba(model, data, q)
    return np.triu(upper) + np.triu(upper, 1).T


def bias_forces(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h(q, v) = C(q, v) v + G(q) [N m] from RNEA."""
    return pin.nonLinearEffects(model, data, q, v)


def free_acceleration(model: pin.Model, data: pin.Data, q, v, tau) -> np.ndarray:
    """SSP forward dynamics qdd = D^-1 (tau - h) [rad/s^2] (ABA)."""
    return pin.aba(model, data, q, v, tau)


def free_acceleration_derivatives(model: pin.Model, data: pin.Data, q, v, tau):
    """SSP forward dynamics and its analytical derivatives (Pinocchio ABA derivatives).

    Returns:
        (qdd, dqdd_dq, dqdd_dv, dqdd_dtau) with shapes (nv,), (nv, nv) x 3.
    """
    da_dq, da_dv, da_dtau = pin.computeABADerivatives(model, data, q, v, tau)
    da_dtau = np.triu(da_dtau) + np.triu(da_dtau, 1).T
    return data.ddq.copy(), da_dq.copy(), da_dv.copy(), da_dtau


@dataclasses.dataclass(frozen=True)
class Baumgarte:
    """Drift control of the DSP constraint: Phi'' + 2 alpha Phi' + beta^2 Phi = 0.

    Attributes:
        alpha: velocity gain [1/s]; beta: position gain [1/s].
    """

    alpha: float = 20.0
    beta: float = 20.0


@dataclasses.dataclass(frozen=True)
class ConstrainedAcceleration:
    """Solution of the DSP KKT system (SPEC section 2).

    Attributes:
        qdd: joint accelerations [rad/s^2].
        rear_force: lambda, the ground reaction on the rear foot (x, vertical) [N].
        derivatives: (dqdd_dq, dqdd_dv, dqdd_dtau) when asked for, else None.
        rear_force_derivatives: (dlambda_dq, dlambda_dv, dlambda_dtau), or None.
    """

    qdd: np.ndarray
    rear_force: np.ndarray
    derivatives: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    rear_force_derivatives: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def constrained_acceleration(biped: Biped, q, v, tau, anchor, baumgarte=Baumgarte(),
                             derivatives: bool = False) -> ConstrainedAcceleration:
    """DSP dynamics: the swing ankle (rear foot) held at ``anchor`` (x, z) [m].

    Solves [D -J^T; J 0] [qdd; lambda] = [tau - h; -Jd v - 2 alpha J v - beta^2 Phi],
    i.e. D qdd + h = tau + J^T lambda with the tip's acceleration following the Baumgarte
    law. With ``derivatives``, differentiates the KKT system: the q-derivative of RNEA and
    of the tip's classical acceleration come from Pinocchio, d(J^T lambda)/dq from
    ``Biped.swing_ankle_force_hessian``.
    """
    model, data = biped.model, biped.data
    kin = biped.kinematics(q, v, derivatives=derivatives)
    J = kin.swing_ankle_jacobian
    D = mass_matrix(model, data, q)
    h = bias_forces(model, data, q, v)
    alpha, beta = baumgarte.alpha, baumgarte.beta
    phi = kin.swing_ankle - np.asarray(anchor)
    phi_dot = kin.swing_ankle_velocity
    gamma = kin.swing_ankle_drift + 2 * alpha * phi_dot + beta**2 * phi
    nv = biped.nv
    kkt = np.zeros((nv + 2, nv + 2))
    kkt[:nv, :nv] = D
    kkt[:nv, nv:] = -J.T
    kkt[nv:, :nv] = J
    kkt_lu = np.linalg.inv(kkt)
    solution = kkt_lu @ np.concatenate((tau - h, -gamma))
    qdd, lam = solution[:nv], solution[nv:]
    if not derivatives:
        return ConstrainedAcceleration(qdd, lam)
    # Residuals r1 = RNEA(q, v, qdd) - J^T lam - tau, r2 = J qdd + gamma(q, v).
    drnea_dq, drnea_dv, _ = pin.computeRNEADerivatives(model, data, q, v, qdd)
    pin.computeForwardKinematicsDerivatives(model, data, q, v, qdd)
    _, acc_dq, acc_dv, _ = pin.getPointClassicAccelerationDerivatives(
        model, data, biped._swing_ankle_joint, biped._swing_ankle_placement, pin.LOCAL_WORLD_ALIGNED)
    rows = [0, 2]
    r1_dq = drnea_dq - biped.swing_ankle_force_hessian(q, lam)
    r2_dq = acc_dq[rows] + 2 * alpha * kin.swing_ankle_velocity_dq + beta**2 * J
    r2_dv = acc_dv[rows] + 2 * alpha * J
    sensitivity = -kkt_lu @ np.vstack((np.hstack((r1_dq, drnea_dv)), np.hstack((r2_dq, r2_dv))))
    return ConstrainedAcceleration(
        qdd, lam, (sensitivity[:nv, :nv], sensitivity[:nv, nv:], kkt_lu[:nv, :nv]),
        (sensitivity[nv:, :nv], sensitivity[nv:, nv:], kkt_lu[nv:, :nv]))


def impact_velocity(biped: Biped, q, v) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (5): velocity just after the swing ankle strikes the ground (pre-relabel labels).

    qd+ = qd- - D^-1 J^T (J D^-1 J^T)^-1 J qd-. Returns (qd+ [rad/s], impulse [N s] on the
    striking foot, (x, vertical)).
    """
    D = mass_matrix(biped.model, biped.data, q)
    J = biped.kinematics(q, v).swing_ankle_jacobian
    Dinv_JT = np.linalg.solve(D, J.T)
    impulse = -np.linalg.solve(J @ Dinv_JT, J @ v)
    return v + Dinv_JT @ impulse, impulse


def stance_foot_reaction(biped: Biped, q, v, qdd, ankle_torque: float, rear_force=(0.0, 0.0)):
    """Ground reaction on the stance foot from the momentum balance [N], and its CoP.

    m a_com = F_stance + F_rear + m g; the massless foot transmits the ankle torque T1, so the
    CoP sits at x = -T1 / F_z from the ankle (SPEC's flat sole, heel at the ankle).

    Returns:
        (force (x, vertical) [N], cop_x relative to the stance ankle [m]).
    """
    model, data = biped.model, biped.data
    pin.centerOfMass(model, data, q, v, qdd)
    com_acceleration = data.acom[0][[0, 2]]
    force = biped.total_mass * (com_acceleration + np.array([0.0, 9.81])) - np.asarray(rear_force)
    cop_x = -ankle_torque / force[1] if abs(force[1]) > 1e-9 else np.nan
    return force, cop_x
