"""Equations of motion of SPEC section 2: single support, double support, impact.

The single-support functions take any fixed-base Pinocchio model (they are tested on
example-robot-data's double pendulum too); double support and impact act on a ``Biped``,
whose swing ankle is the contact point. All torques are generalized forces on q [N m].
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np
import pinocchio as pin

from .model import GRAVITY, Biped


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
    return data.ddq.copy(), da_dq.copy(), da_dv.copy(), da_dtau.copy()  # Pinocchio 4 fills all of Minv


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


class _RearFootConstraint:
    """Pinocchio's rigid point contact of the swing ankle with the world, for one Biped and
    one Baumgarte setting (built once; ``set_anchor`` moves its world point).

    A 3-D point contact on a planar chain: its lateral row is identically zero, which
    Pinocchio's proximal Cholesky (mu = 1e-8, a few iterations) handles exactly (the result
    equals the reduced 2-row KKT system to round-off: tests/test_dynamics.py). Baumgarte's law
    Phi'' + 2 alpha Phi' + beta^2 Phi = 0 is Pinocchio's corrector with Kd = 2 alpha,
    Kp = beta^2.
    """

    def __init__(self, biped: Biped, baumgarte: Baumgarte) -> None:
        model = biped.model
        frame = model.frames[biped.swing_ankle_frame]
        self.constraint = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, frame.parentJoint,
                                                   frame.placement, 0, pin.SE3.Identity(),
                                                   pin.LOCAL_WORLD_ALIGNED)
        gains = self.constraint.m_baumgarte_parameters
        gains.Kp, gains.Kd = baumgarte.beta**2, 2.0 * baumgarte.alpha
        self.constraint.setBaumgarteCorrectorParameters(gains)
        self.models = pin.StdVec_RigidConstraintModel()
        self.models.append(self.constraint)
        self.datas = pin.StdVec_RigidConstraintData()
        self.datas.append(self.constraint.createData())
        self.settings = pin.ProximalSettings(1e-14, 1e-8, 10)
        pin.initConstraintDynamics(model, biped.data, self.models, self.datas)
        self._anchor = None

    def set_anchor(self, anchor) -> None:
        anchor = (float(anchor[0]), float(anchor[1]))
        if anchor != self._anchor:
            self.models[0].joint2_placement = pin.SE3(np.eye(3), np.array([anchor[0], 0.0, anchor[1]]))
            self._anchor = anchor


_REAR_FOOT_CONSTRAINTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _rear_foot_constraint(biped: Biped, baumgarte: Baumgarte) -> _RearFootConstraint:
    per_biped = _REAR_FOOT_CONSTRAINTS.get(biped)  # (setdefault would build a dict and a weakref per call)
    if per_biped is None:
        per_biped = _REAR_FOOT_CONSTRAINTS[biped] = {}
    contact = per_biped.get(baumgarte)
    if contact is None:
        contact = per_biped[baumgarte] = _RearFootConstraint(biped, baumgarte)
    return contact


#: Rows x, vertical of a 3-D contact quantity (a slice, a view: fancy indexing of Pinocchio's
#: arrays copies them, and the rollout does it every substep).
_XZ = slice(0, 3, 2)


def constrained_acceleration(biped: Biped, q, v, tau, anchor, baumgarte=Baumgarte(),
                             derivatives: bool = False) -> ConstrainedAcceleration:
    """DSP dynamics: the swing ankle (rear foot) held at ``anchor`` (x, z) [m].

    D qdd + h = tau + J^T lambda with the tip's acceleration following the Baumgarte law
    (SPEC section 2), by Pinocchio's ``constraintDynamics`` and, with ``derivatives``,
    ``computeConstraintDynamicsDerivatives`` (the analytical derivatives of qdd and lambda
    w.r.t. q, v, tau). ``constrained_acceleration_kkt`` is the numpy reference.
    """
    model, data = biped.model, biped.data
    qdd, partials, lam, lam_partials = rear_foot_dynamics(biped, anchor, baumgarte)(q, v, tau, derivatives)
    return ConstrainedAcceleration(qdd, lam, partials, lam_partials)


def rear_foot_dynamics(biped: Biped, anchor, baumgarte=Baumgarte()):
    """``constrained_acceleration`` at one anchor (x, z) [m] as a function
    (q, v, tau, derivatives) -> (qdd, its partials (dq, dv, dtau) or None, lambda, lambda's
    partials or None), without the per-call set-up (the rollout calls it every substep).
    Valid until the next call for another anchor or Baumgarte setting on this Biped."""
    model, data = biped.model, biped.data
    contact = _rear_foot_constraint(biped, baumgarte)
    contact.set_anchor(anchor)
    models, datas, settings = contact.models, contact.datas, contact.settings

    def solve(q, v, tau, derivatives: bool = False):
        qdd = pin.constraintDynamics(model, data, q, v, tau, models, datas, settings).copy()
        lam = data.lambda_c[_XZ].copy()
        if not derivatives:
            return qdd, None, lam, None
        a_dq, a_dv, a_dtau, l_dq, l_dv, l_dtau = pin.computeConstraintDynamicsDerivatives(model, data, models, datas,
                                                                                           settings)
        return (qdd, (a_dq.copy(), a_dv.copy(), a_dtau.copy()), lam,
                (l_dq[_XZ].copy(), l_dv[_XZ].copy(), l_dtau[_XZ].copy()))

    return solve


def constrained_acceleration_kkt(biped: Biped, q, v, tau, anchor, baumgarte=Baumgarte(),
                             derivatives: bool = False) -> ConstrainedAcceleration:
    """Reference DSP dynamics (the KKT system in numpy; ``constrained_acceleration`` is the
    fast path, Pinocchio's constraintDynamics, and the tests hold the two together).

    The swing ankle (rear foot) is held at ``anchor`` (x, z) [m].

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


def plastic_impulse(M: np.ndarray, J: np.ndarray, v: np.ndarray):
    """Impulse that stops the contact points of Jacobian J (plastic, no slip), for any model
    (mass matrix M [kg m^2], e.g. a floating base) at velocity v.

    P = -(J M^-1 J^T)^-1 J v and v+ = v + M^-1 J^T P, so J v+ = 0 (eq. 5 in general form).

    Returns:
        (v+ , P [N s], stacked as the rows of J).
    """
    Minv_JT = np.linalg.solve(M, J.T)
    impulse = -np.linalg.solve(J @ Minv_JT, J @ v)
    return v + Minv_JT @ impulse, impulse


def impact_velocity(biped: Biped, q, v) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (5): velocity just after the swing ankle strikes the ground (pre-relabel labels).

    qd+ = qd- - D^-1 J^T (J D^-1 J^T)^-1 J qd-. Returns (qd+ [rad/s], impulse [N s] on the
    striking foot, (x, vertical)).
    """
    J = biped.kinematics(q, v).swing_ankle_jacobian
    return plastic_impulse(mass_matrix(biped.model, biped.data, q), J, v)


def stance_foot_reaction(biped: Biped, q, v, qdd, ankle_torque: float, rear_force=(0.0, 0.0),
                         external_force=(0.0, 0.0)):
    """Ground reaction on the stance foot from the momentum balance [N], and its CoP.

    m a_com = F_stance + F_rear + F_ext + m g (F_ext: a body push, (x, vertical) [N]); the
    massless foot transmits the ankle torque T1, so the CoP sits at x = -T1 / F_z from the
    ankle (SPEC's flat sole, heel at the ankle).

    Returns:
        (force (x, vertical) [N], cop_x relative to the stance ankle [m]).
    """
    model, data = biped.model, biped.data
    pin.centerOfMass(model, data, q, v, qdd)
    com_acceleration = data.acom[0][[0, 2]]
    force = (biped.total_mass * (com_acceleration + np.array([0.0, GRAVITY])) - np.asarray(rear_force)
             - np.asarray(external_force))
    cop_x = -ankle_torque / force[1] if abs(force[1]) > 1e-9 else np.nan
    return force, cop_x


def ground_reaction(biped: Biped, q, v, qdd, derivatives: bool = False):
    """Total ground reaction on the robot (x, vertical) [N]: F = m (a_CoM - g).

    The whole-body momentum balance (feet massless): the rate of linear momentum minus
    gravity, from Pinocchio's centroidal dynamics. A pure external moment (the push) adds
    no force. With ``derivatives``, also its partials w.r.t. q, v and qdd (2 x nv each)
    from ``computeCentroidalDynamicsDerivatives``; chain them with qdd's own partials.
    """
    model, data = biped.model, biped.data
    weight = np.array([0.0, biped.total_mass * -model.gravity.linear[2]])
    if not derivatives:
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, qdd)
        return data.dhg.linear[[0, 2]] + weight, None
    _, dhdot_dq, dhdot_dv, dhdot_da = pin.computeCentroidalDynamicsDerivatives(model, data, q, v, qdd)
    rows = [0, 2]
    return data.dhg.linear[rows] + weight, (dhdot_dq[rows], dhdot_dv[rows], dhdot_da[rows])


def impact_impulse_maps(biped: Biped, q) -> tuple[np.ndarray, np.ndarray]:
    """(L, R), 2 x 2 each [kg]: the ground impulses of an eq. (5) impact as linear maps of
    the landing (swing) ankle's velocity v_land = J v [m/s]: P_land = L v_land on the
    landing foot, P_rear = R v_land on the old stance foot (x, vertical) [N s].

    Eq. (5) gives P_land = -(J D^-1 J^T)^-1 v_land and the velocity jump D^-1 J^T P_land;
    the momentum balance over the impact, m dv_CoM = P_land + P_rear, gives
    P_rear = (m J_CoM D^-1 J^T - I) P_land.
    """
    D = mass_matrix(biped.model, biped.data, q)
    kin = biped.kinematics(q, np.zeros(biped.nv))
    J = kin.swing_ankle_jacobian
    Dinv_JT = np.linalg.solve(D, J.T)
    landing = -np.linalg.inv(J @ Dinv_JT)
    return landing, (biped.total_mass * kin.com_jacobian @ Dinv_JT - np.eye(2)) @ landing


@dataclasses.dataclass(frozen=True)
class ImpactMap:
    """Eq. (5) at one state by Pinocchio's impulse dynamics, with its derivatives.

    Attributes:
        v_plus: post-impact joint velocities [rad/s] (pre-impact labels).
        impulse: ground impulse on the striking foot (x, vertical) [N s].
        v_plus_dq, v_plus_dv: d v_plus / d(q, v) (nv x nv) or None.
        impulse_dq, impulse_dv: d impulse / d(q, v) (2 x nv) or None.
    """

    v_plus: np.ndarray
    impulse: np.ndarray
    v_plus_dq: np.ndarray | None = None
    v_plus_dv: np.ndarray | None = None
    impulse_dq: np.ndarray | None = None
    impulse_dv: np.ndarray | None = None


_IMPULSE_SETTINGS = pin.ProximalSettings(1e-14, 1e-12, 1)  # mu: exact to the tests' tolerance


def impact_map(biped: Biped, q, v, derivatives: bool = False) -> ImpactMap:
    """Eq. (5), qd+ = qd- - D^-1 J^T (J D^-1 J^T)^-1 J qd-, and its analytical derivatives
    (``pin.impulseDynamics`` / ``computeImpulseDynamicsDerivatives`` on the swing-ankle
    point contact); ``impact_velocity`` is the numpy reference."""
    model, data = biped.model, biped.data
    contact = _rear_foot_constraint(biped, Baumgarte(0.0, 0.0))
    v_plus = pin.impulseDynamics(model, data, q, v, contact.models, contact.datas, 0.0, _IMPULSE_SETTINGS).copy()
    impulse = data.impulse_c[[0, 2]].copy()
    if not derivatives:
        return ImpactMap(v_plus, impulse)
    pin.computeImpulseDynamicsDerivatives(model, data, contact.models, contact.datas, 0.0, _IMPULSE_SETTINGS)
    rows = [0, 2]
    # Pinocchio's ddq_dv is d(v+ - v)/dv
    return ImpactMap(v_plus, impulse, data.ddq_dq.copy(), data.ddq_dv + np.eye(biped.nv),
                     data.dlambda_dq[rows].copy(), data.dlambda_dv[rows].copy())
