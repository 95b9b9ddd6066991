"""Contact validity (SPEC section 2): the feet's contact wrench cone and the impact rules.

A flat massless foot (heel at the ankle, toe ``foot_length`` ahead) held by the ground
acts exactly like the pinned ankle of the equations of motion as long as the ground wrench
stays in its cone: normal force Fn >= 0, |Ft| <= mu Fn and centre of pressure
x_cop = -T1 / Fn in [0, foot_length] (T1 the actuator's ankle torque). The rear foot in
double support has no ankle actuator: a point contact at its ankle, Fn >= 0 and friction.

Impact (SSP -> DSP) is plastic and sticking: the landing ankle stops. Which feet take part
is decided here (see ``resolve_impact`` and docs/contact.md for the derivation):

(a) both feet on the ground (eq. 5, the old stance ankle pinned);
(b) if (a) needs the old stance foot to pull, that foot leaves the ground at impact: the
    impact is redone on a floating-base model with only the landing foot constrained and
    the walk goes straight to single support on the new foot;
(c) the landing impulse must lie in the friction cone, else the landing foot slips.

All positions are walking-plane ``(x, height)`` [m]; the ground is the curve of a
``biped5.terrain.Terrain`` (flat in the paper). Each foot's cone is written in its own
ground's frame (``in_ground_frame``): along and across the slope under it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from . import dynamics
from .model import PLANE_ROWS, Biped

CONTACT_MODES = ("physical", "ideal")

#: Relative tolerance of every cone test, for round-off only: a force component counts
#: as outside the cone when it is beyond the bound by more than ROUND_OFF times the size
#: of the quantities compared (e.g. Fn < -1e-9 |F|), never to absorb modelling error.
ROUND_OFF = 1e-9

# Fall reasons (the names of the cone conditions that fail).
STANCE_LIFTS = "stance foot lifts"
TIPS_OVER_TOE = "foot tips over the toe"
TIPS_OVER_HEEL = "foot tips over the heel"
FOOT_SLIPS = "foot slips"
REAR_SLIPS = "rear foot slips"
SLIPS_AT_IMPACT = "foot slips at impact"
BOUNCES_AT_IMPACT = "landing foot pulls at impact"
REAR_SLIPS_AT_IMPACT = "rear foot slips at impact"
NO_IMPACT_MODE = "no consistent contact mode at impact"

IMPACT_TO_DSP = "dsp"  # rule (a): both feet on the ground after the impact
IMPACT_TO_SSP = "ssp"  # rule (b): the old stance foot leaves the ground at impact


def in_ground_frame(force, slope) -> np.ndarray:
    """Forces or impulses (x, vertical) as (tangential, normal) components along and across
    a ground of slope ``slope`` [-] (d height / dx): the frame a foot's cone is written in.
    ``force`` (2, ...) with a scalar slope, or (n, 2, ...) with n slopes (one per sample);
    the trailing axes (e.g. derivatives) rotate alike. Where every slope is 0 (flat ground,
    steps) the components themselves, bit for bit."""
    force, slope = np.asarray(force, float), np.asarray(slope, float)
    if not np.any(slope):
        return force
    angle = np.arctan(slope)
    axis = angle.ndim  # the components' axis
    x, z = np.moveaxis(force, axis, 0)
    c, s = (f(angle).reshape(angle.shape + (1,) * (x.ndim - angle.ndim)) for f in (np.cos, np.sin))
    return np.moveaxis(np.stack((c * x + s * z, -s * x + c * z)), 0, axis)


# ----------------------------------------------------------------------- wrench cone
def cone_violation(stance_force, ankle_torque: float, friction_coefficient: float, foot_length: float,
                   rear_force=None) -> str | None:
    """The first condition of the contact wrench cone that fails, or None.

    Args:
        stance_force: ground reaction on the stance (in DSP: front) foot, (Ft, Fn) [N].
        ankle_torque: the actuator's ankle torque T1 [N m] (without the push: a push is
            not transmitted through the foot).
        friction_coefficient: mu [-].
        foot_length: F_L, heel (at the ankle) to toe [m].
        rear_force: DSP only, the rear foot's reaction (Ft, Fn) [N]; a point contact. Its
            lifting (Fn < 0) ends the DSP and is the caller's business, not a violation.

    Returns:
        One of STANCE_LIFTS, TIPS_OVER_TOE, TIPS_OVER_HEEL, FOOT_SLIPS, REAR_SLIPS, or None.
        The CoP tests are written as moments (Fn x_cop = -T1 in [0, F_L Fn]), so an
        unloaded foot (Fn = 0) may carry no ankle torque at all.
    """
    tangential, normal = float(stance_force[0]), float(stance_force[1])
    mu = friction_coefficient
    force_slack = ROUND_OFF * (abs(tangential) + abs(normal))
    moment_slack = ROUND_OFF * (abs(ankle_torque) + foot_length * abs(normal))
    if normal < -force_slack:
        return STANCE_LIFTS
    if -ankle_torque > foot_length * normal + moment_slack:
        return TIPS_OVER_TOE
    if ankle_torque > moment_slack:
        return TIPS_OVER_HEEL
    if abs(tangential) > mu * normal + force_slack:
        return FOOT_SLIPS
    if rear_force is not None:
        rear_tangential, rear_normal = float(rear_force[0]), float(rear_force[1])
        if rear_normal >= 0 and abs(rear_tangential) > mu * rear_normal + ROUND_OFF * (abs(rear_tangential) + rear_normal):
            return REAR_SLIPS
    return None


def friction_ratio(force) -> float:
    """|Ft| / Fn [-] of a reaction or an impulse (x, normal); inf when Fn <= 0."""
    return abs(float(force[0])) / float(force[1]) if force[1] > 0 else np.inf


# ------------------------------------------------------------------- floating base
class FloatingBiped:
    """The same robot on a planar floating base: prismatic x then z at the stance ankle.

    Coordinates (x, z, q1..q5), velocities (xd, zd, v1..v5): (x, z) is the stance ankle's
    world position [m] and q the fixed-base joint angles [rad]; the root does not rotate,
    so theta = THETA_FROM_Q q are still the absolute link angles.

    Built by appending the Biped's own Pinocchio model to a root made of
    ``JointModelComposite(JointModelPX, JointModelPZ)``, so a modified model (e.g. the
    mismatch studies' scaled inertias) keeps its changes; for the packaged URDF it equals
    ``pin.buildModelFromUrdf(path, root_joint)`` (tested).
    """

    def __init__(self, biped: Biped) -> None:
        root = pin.JointModelComposite(2)
        root.addJoint(pin.JointModelPX())
        root.addJoint(pin.JointModelPZ())
        base = pin.Model()
        joint = base.addJoint(0, root, pin.SE3.Identity(), "root_joint")
        frame = base.addFrame(pin.Frame("root", joint, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        self.model = pin.appendModel(base, biped.model, frame, pin.SE3.Identity())
        self.data = self.model.createData()
        self.swing_ankle_frame = self.model.getFrameId("swing_ankle")
        self.total_mass = biped.total_mass

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M (7 x 7) [kg, kg m, kg m^2] at fixed-base joint angles q [rad] (root at 0)."""
        upper = pin.crba(self.model, self.data, np.concatenate((np.zeros(2), q)))
        return np.triu(upper) + np.triu(upper, 1).T

    def swing_ankle_jacobian(self, q: np.ndarray) -> np.ndarray:
        """d(swing ankle world (x, z))/d(x, z, q), 2 x 7."""
        pin.computeJointJacobians(self.model, self.data, np.concatenate((np.zeros(2), q)))
        pin.updateFramePlacements(self.model, self.data)
        jacobian = pin.getFrameJacobian(self.model, self.data, self.swing_ankle_frame, pin.LOCAL_WORLD_ALIGNED)
        return jacobian[list(PLANE_ROWS)]

    @staticmethod
    def stance_ankle_jacobian() -> np.ndarray:
        """d(stance ankle world (x, z))/d(x, z, q), 2 x 7: the root's translation."""
        return np.eye(2, 7)


# --------------------------------------------------------------------------- impact
@dataclasses.dataclass(frozen=True)
class ImpactOutcome:
    """What happened at one impact (pre-impact leg labels).

    Attributes:
        rule: IMPACT_TO_DSP (a) or IMPACT_TO_SSP (b).
        joint_velocity: post-impact joint velocities [rad/s]; in both rules the landing
            ankle is at rest, so ``relabel(q, joint_velocity)`` is the fixed-base state at
            the new stance ankle.
        landing_velocity: the swing ankle's velocity just before the impact [m/s].
        landing_impulse: ground impulse on the landing foot (x, normal) [N s].
        rear_impulse: ground impulse on the old stance foot (x, normal) [N s] (0 in (b)).
        rear_velocity: the old stance ankle's velocity just after the impact [m/s] (0 in (a)).
        violation: a fall reason when the impact leaves the cone (physical mode), else None.
        landing_slope: d height / dx of the ground the foot lands on [-].
    """

    rule: str
    joint_velocity: np.ndarray
    landing_velocity: np.ndarray
    landing_impulse: np.ndarray
    rear_impulse: np.ndarray
    rear_velocity: np.ndarray
    violation: str | None = None
    landing_slope: float = 0.0

    @property
    def landing_speed(self) -> float:
        """|landing velocity| [m/s]."""
        return float(np.linalg.norm(self.landing_velocity))

    @property
    def friction_ratio(self) -> float:
        """|P_t| / P_n of the landing impulse across its ground [-] (inf if it does not push)."""
        return friction_ratio(in_ground_frame(self.landing_impulse, self.landing_slope))


def double_support_impact(biped: Biped, q, v):
    """Rule (a), eq. 5: both feet stick; returns (v+, landing impulse, rear impulse) [rad/s, N s].

    The old stance foot's impulse follows from the momentum balance over the impact,
    m (v_com+ - v_com-) = P_land + P_rear (gravity and actuators give no impulse).
    """
    v_plus, landing = dynamics.impact_velocity(biped, q, v)
    com_velocity_jump = biped.kinematics(q, v_plus).com_velocity - biped.kinematics(q, v).com_velocity
    rear = biped.total_mass * com_velocity_jump - landing
    return v_plus, landing, rear


def single_support_impact(floating: FloatingBiped, q, v):
    """Rule (b): only the landing foot sticks, the old stance foot is free.

    With the stance ankle at rest before the impact, the floating-base velocity is
    (0, 0, v); the landing impulse is ``dynamics.plastic_impulse`` with the landing Jacobian only.

    Returns:
        (joint velocities after [rad/s], landing impulse [N s], old stance ankle velocity
        after [m/s]).
    """
    velocity = np.concatenate((np.zeros(2), v))
    v_plus, landing = dynamics.plastic_impulse(floating.mass_matrix(q), floating.swing_ankle_jacobian(q), velocity)
    return v_plus[2:], landing, v_plus[:2]


def resolve_impact(biped: Biped, floating: FloatingBiped | None, q, v, friction_coefficient: float,
                   physical: bool = True, rear_preload=(0.0, 0.0), landing_slope: float = 0.0,
                   rear_slope: float = 0.0) -> ImpactOutcome:
    """Apply the impact rules (a)-(c) at the instant the swing ankle touches the ground.

    Args:
        biped: the fixed-base model (stance ankle pinned before the impact).
        floating: its floating-base twin (needed in physical mode only).
        q [rad], v [rad/s]: the pre-impact state, pre-impact labels.
        friction_coefficient: mu [-].
        physical: False for the "ideal" plant: always rule (a), nothing is a violation.
        rear_preload: the old stance foot's finite ground reaction just before the impact
            times the impact's duration (x, normal) [N s] (``PlantConfig.impact_duration``).
            Over a contact lasting tau the foot receives P_rear + F_pre tau; rule (a) holds
            while that total pushes and lies in the friction cone. tau = 0 is the rigid
            5-link model, in which the rear foot leaves at any pulling impulse.
        landing_slope, rear_slope: d height / dx of the ground under the landing and the
            old stance foot [-]: their impulses' cones are written across those grounds.
    """
    landing_velocity = biped.kinematics(q, v).swing_ankle_velocity
    v_plus, landing, rear = double_support_impact(biped, q, v)
    zero = np.zeros(2)
    if not physical:
        return ImpactOutcome(IMPACT_TO_DSP, v_plus, landing_velocity, landing, rear, zero, None, landing_slope)
    rule, rear_velocity = IMPACT_TO_DSP, zero
    rear_total = rear + np.asarray(rear_preload, float)  # what the rear foot receives over the impact
    rear_local = in_ground_frame(rear_total, rear_slope)
    if rear_local[1] < -ROUND_OFF * np.linalg.norm(rear):  # (b): the old stance foot would pull
        rule = IMPACT_TO_SSP
        v_plus, landing, rear_velocity = single_support_impact(floating, q, v)
        rear = zero
    violation = None
    landing_local = in_ground_frame(landing, landing_slope)
    if rule == IMPACT_TO_SSP and in_ground_frame(rear_velocity, rear_slope)[1] < -ROUND_OFF * np.linalg.norm(landing_velocity):
        violation = NO_IMPACT_MODE  # neither both feet nor the landing foot alone is consistent
    elif landing_local[1] < -ROUND_OFF * np.linalg.norm(landing):
        violation = BOUNCES_AT_IMPACT
    elif abs(landing_local[0]) > friction_coefficient * landing_local[1] + ROUND_OFF * np.linalg.norm(landing):
        violation = SLIPS_AT_IMPACT  # (c)
    elif rule == IMPACT_TO_DSP and (abs(rear_local[0]) > friction_coefficient * rear_local[1]
                                    + ROUND_OFF * np.linalg.norm(rear_total)):
        violation = REAR_SLIPS_AT_IMPACT
    return ImpactOutcome(rule, v_plus, landing_velocity, landing, rear, rear_velocity, violation, landing_slope)
