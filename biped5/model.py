"""Robot model: the URDF in Pinocchio, angle conventions and walking-plane kinematics.

Walking-plane vectors are ``(x, height)`` [m] relative to the stance ankle (SPEC section 1:
the paper's (x, y), the URDF's (x, z)). Joint coordinates ``q`` are Pinocchio's (relative
angles, q1 = theta1, qi = theta_i - theta_(i-1)); absolute link angles ``theta`` are the
paper's. Pinocchio names stay inside this module and ``dynamics``.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ElementTree
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ConfigError, ModelError, StateError

JOINT_NAMES = ("stance_ankle", "stance_knee", "stance_hip", "swing_hip", "swing_knee")
FRAME_NAMES = ("hip", "swing_ankle")
PLANE_ROWS = (0, 2)  # x and z rows of a 3-D vector: the walking plane
#: Points where a body push can act (``Biped.body_point``).
BODY_PUSH_POINTS = ("torso", "hip")
FOOT_LENGTH = 0.15  # F_L [m]: sole from the heel (at the ankle) to the toe, SPEC section 1
GRAVITY = 9.81  # [m/s^2]

#: theta = THETA_FROM_Q @ q (absolute angles are sums of the relative ones).
THETA_FROM_Q = np.tril(np.ones((5, 5)))
Q_FROM_THETA = np.linalg.inv(THETA_FROM_Q)


def default_urdf_path() -> Path:
    """Path of the packaged ``biped5.urdf`` (wheel data, else the source tree's models/)."""
    packaged = resources.files("biped5") / "data" / "biped5.urdf"
    if packaged.is_file():
        return Path(str(packaged))
    source_tree = Path(__file__).resolve().parent.parent / "models" / "urdf" / "biped5.urdf"
    if source_tree.is_file():
        return source_tree
    raise ModelError("biped5.urdf not found in the package data nor in models/urdf/")


def theta_from_q(q: np.ndarray) -> np.ndarray:
    """Absolute link angles [rad] from Pinocchio joint angles (also for velocities)."""
    return THETA_FROM_Q @ np.asarray(q, dtype=float)


def q_from_theta(theta: np.ndarray) -> np.ndarray:
    """Pinocchio joint angles [rad] from absolute link angles (also for velocities)."""
    theta = np.asarray(theta, dtype=float)
    return np.concatenate(([theta[0]], np.diff(theta)))


def relabel(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Swap the legs' roles (new stance = old swing), SPEC section 1.

    In absolute angles this is the exact permutation theta' = theta[::-1]; the same holds for
    velocities. Returns ``(q', v')`` in joint coordinates.
    """
    return q_from_theta(theta_from_q(q)[::-1]), q_from_theta(theta_from_q(v)[::-1])


def check_state(q: np.ndarray, v: np.ndarray | None = None, nv: int = 5) -> None:
    """Raise StateError if q or v is not a finite vector of length nv."""
    for name, x in (("q", q), ("v", v)):
        if x is None:
            continue
        x = np.asarray(x)
        if x.shape != (nv,):
            raise StateError(f"{name} must have shape ({nv},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise StateError(f"{name} must be finite, got {x}")


@dataclasses.dataclass(frozen=True)
class PlaneKinematics:
    """Walking-plane kinematics at one state, relative to the stance ankle.

    Positions [m], velocities [m/s], Jacobians d(position)/dq [m/rad]. ``*_velocity_dq`` is
    d(velocity)/dq at fixed v [m/(rad s)]; ``swing_ankle_drift`` is dJ/dt v [m/s^2].
    """

    com: np.ndarray
    com_velocity: np.ndarray
    com_jacobian: np.ndarray
    hip: np.ndarray
    hip_jacobian: np.ndarray
    swing_ankle: np.ndarray
    swing_ankle_velocity: np.ndarray
    swing_ankle_jacobian: np.ndarray
    swing_ankle_drift: np.ndarray
    com_velocity_dq: np.ndarray | None = None
    swing_ankle_velocity_dq: np.ndarray | None = None


class Biped:
    """The 5-link biped loaded in Pinocchio, with the conventions of SPEC section 1.

    Args:
        model: a Pinocchio model whose joints are JOINT_NAMES (in chain order) and whose
            frames include FRAME_NAMES.
        urdf_path: where it came from (for messages).
    """

    nv = 5

    def __init__(self, model: pin.Model, urdf_path: Path | None = None) -> None:
        problems = self._structure_problems(model)
        if problems:
            raise ModelError(f"{urdf_path}: not a biped5 robot: " + "; ".join(problems))
        self.model = model
        self.data = model.createData()
        self.urdf_path = urdf_path
        self.swing_ankle_frame = model.getFrameId("swing_ankle")
        self.hip_frame = model.getFrameId("hip")
        frame = model.frames[self.swing_ankle_frame]
        self._swing_ankle_joint = frame.parentJoint
        self._swing_ankle_placement = frame.placement
        self.total_mass = float(sum(inertia.mass for inertia in model.inertias))
        self.link_lengths = self._link_lengths()

    @staticmethod
    def _structure_problems(model: pin.Model) -> list[str]:
        """What keeps ``model`` from being this biped, all at once (empty: nothing)."""
        problems = []
        names = tuple(model.names)[1:]
        if names != JOINT_NAMES:
            missing = [name for name in JOINT_NAMES if name not in names]
            unexpected = [name for name in names if name not in JOINT_NAMES]
            found = (f"missing: {', '.join(missing) or 'none'}; unexpected: {', '.join(unexpected) or 'none'}"
                     if missing or unexpected else f"they are in the order {', '.join(names)}")
            problems.append(f"the joints must be {', '.join(JOINT_NAMES)}, in chain order ({found})")
        kinds = sorted({joint.shortname() for joint in model.joints[1:]} - {"JointModelRY"})
        if kinds:
            problems.append(f"every joint must be revolute about +y, got {', '.join(kinds)}")
        missing_frames = [frame for frame in FRAME_NAMES if not model.existFrame(frame)]
        if missing_frames:
            problems.append(f"the frames {', '.join(FRAME_NAMES)} are needed (missing: {', '.join(missing_frames)})")
        return problems

    def _link_lengths(self) -> np.ndarray:
        """l1..l5 [m] read back from the joint placements (torso: to the top of its box)."""
        placements = [self.model.jointPlacements[j].translation[2] for j in range(2, 6)]
        l1, l2 = placements[0], placements[1]
        l4 = -placements[3]
        l5 = -self._swing_ankle_placement.translation[2]
        return np.array([l1, l2, 0.5, l4, l5])

    # ------------------------------------------------------------------ kinematics
    def points(self, q: np.ndarray) -> np.ndarray:
        """The six chain points of log.POINT_NAMES, (6, 2) relative to the stance ankle [m]."""
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        joints = [self.data.oMi[j].translation[list(PLANE_ROWS)] for j in range(1, 6)]
        theta3 = theta_from_q(q)[2]
        torso_top = joints[2] + self.link_lengths[2] * np.array([np.sin(theta3), np.cos(theta3)])
        tip = self.data.oMf[self.swing_ankle_frame].translation[list(PLANE_ROWS)]
        return np.array([joints[0], joints[1], joints[2], torso_top, joints[4], tip])

    def kinematics(self, q: np.ndarray, v: np.ndarray, derivatives: bool = False) -> PlaneKinematics:
        """CoM, hip and swing-ankle positions, velocities and Jacobians (SPEC section 1).

        Args:
            q: joint angles [rad]; v: joint velocities [rad/s].
            derivatives: also compute d(velocity)/dq of the CoM and swing ankle.
        """
        model, data, rows = self.model, self.data, list(PLANE_ROWS)
        zero = np.zeros(self.nv)
        pin.forwardKinematics(model, data, q, v, zero)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        com_jacobian = pin.jacobianCenterOfMass(model, data, q, False)[rows]
        pin.centerOfMass(model, data, q, v)
        frame = pin.LOCAL_WORLD_ALIGNED
        tip_jacobian = pin.getFrameJacobian(model, data, self.swing_ankle_frame, frame)[rows]
        hip_jacobian = pin.getFrameJacobian(model, data, self.hip_frame, frame)[rows]
        tip_drift = pin.getFrameClassicalAcceleration(model, data, self.swing_ankle_frame, frame).linear[rows]
        com_velocity_dq = tip_velocity_dq = None
        if derivatives:
            pin.computeForwardKinematicsDerivatives(model, data, q, v, zero)
            com_velocity_dq = pin.getCenterOfMassVelocityDerivatives(model, data)[rows]
            tip_velocity_dq = pin.getPointClassicAccelerationDerivatives(
                model, data, self._swing_ankle_joint, self._swing_ankle_placement, frame)[0][rows]
        return PlaneKinematics(
            com=data.com[0][rows].copy(),
            com_velocity=data.vcom[0][rows].copy(),
            com_jacobian=com_jacobian,
            hip=data.oMf[self.hip_frame].translation[rows].copy(),
            hip_jacobian=hip_jacobian,
            swing_ankle=data.oMf[self.swing_ankle_frame].translation[rows].copy(),
            swing_ankle_velocity=tip_jacobian @ v,
            swing_ankle_jacobian=tip_jacobian,
            swing_ankle_drift=tip_drift.copy(),
            com_velocity_dq=com_velocity_dq,
            swing_ankle_velocity_dq=tip_velocity_dq,
        )

    def body_point(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A point of the torso where a body push acts (``BODY_PUSH_POINTS``): "torso", the
        torso link's centre of mass, or "hip", the hip joint. Returns its position (x, z)
        relative to the stance ankle [m] and its Jacobian (2, 5) [m/rad], so that a force F
        (x, z) [N] there acts on the joints as J^T F [N m]."""
        if name not in BODY_PUSH_POINTS:
            raise ValueError(f"push point must be one of {', '.join(BODY_PUSH_POINTS)}, got {name!r}")
        model, data = self.model, self.data
        joint = model.getJointId("stance_hip")  # the torso's joint, at the hip
        offset = model.inertias[joint].lever if name == "torso" else np.zeros(3)  # in the joint's frame
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        jacobian = pin.getJointJacobian(model, data, joint, pin.LOCAL_WORLD_ALIGNED)  # at the joint origin
        arm = data.oMi[joint].rotation @ offset
        linear = jacobian[:3] + np.cross(jacobian[3:].T, arm).T  # v_p = v_o + omega x arm
        rows = list(PLANE_ROWS)
        return (data.oMi[joint].translation + arm)[rows], linear[rows]

    def swing_ankle_force_hessian(self, q: np.ndarray, force: np.ndarray) -> np.ndarray:
        """d(J^T f)/dq [N m/rad] for a world-fixed force f (x, z) [N] at the swing ankle.

        For a planar chain of parallel revolute joints, d J_i / d q_k = -(p - o_max(i,k)),
        with p the point and o_j joint j's origin (so the matrix is symmetric). Call after
        ``kinematics`` or ``points`` at the same q.
        """
        rows = list(PLANE_ROWS)
        tip = self.data.oMf[self.swing_ankle_frame].translation[rows]
        origins = np.array([self.data.oMi[j].translation[rows] for j in range(1, 6)])
        moments = -(tip - origins) @ force  # -f.(p - o_j), j = 0..4
        index = np.maximum.outer(np.arange(5), np.arange(5))
        return moments[index]

    def energy(self, q: np.ndarray, v: np.ndarray) -> tuple[float, float]:
        """(kinetic, potential) energy [J]; potential is zero at the stance ankle's height."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, q, v)
        potential = pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic), float(potential)


def _check_urdf_text(path: Path) -> None:
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise ModelError(f"{path}: malformed URDF ({error})") from None
    if root.tag != "robot":
        raise ModelError(f"{path}: the root element must be <robot>, got <{root.tag}>")


def load_model(urdf_path: str | Path | None = None) -> Biped:
    """Load the biped URDF into Pinocchio (fixed base at the stance ankle).

    Args:
        urdf_path: a URDF file; default: the packaged ``biped5.urdf``.

    Raises:
        ModelError: the file is missing, malformed, or not the expected chain.
    """
    path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    _check_urdf_text(path)
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as error:  # Pinocchio raises plain RuntimeError/ValueError
        raise ModelError(f"{path}: Pinocchio could not build the model ({error})") from None
    return Biped(model, path)


def _two_link_angles(vector: np.ndarray, length: float) -> tuple[float, float]:
    """Absolute angles (lower link, upper link) [rad] of two equal links spanning ``vector``
    (from lower to upper end) with the middle joint ahead (+x) of the line (phi > 0)."""
    reach = float(np.linalg.norm(vector))
    if not 0 < reach < 2 * length:
        raise ConfigError(f"leg span {reach:.3f} m must be in (0, {2 * length}) m")
    along = np.arctan2(vector[0], vector[1])
    bend = np.arccos(reach / (2 * length))
    return along + bend, along - bend


def double_support_posture(hip_x: float, hip_height: float, feet_apart: float,
                           torso_angle: float = 0.0, leg_length: float = 0.41) -> np.ndarray:
    """Joint angles q [rad] of a DSP posture: stance ankle at (0, 0), rear ankle at
    (-feet_apart, 0), hip at (hip_x, hip_height) [m], torso angle theta3 [rad], knees ahead."""
    theta1, theta2 = _two_link_angles(np.array([hip_x, hip_height]), leg_length)
    theta5, theta4 = _two_link_angles(np.array([hip_x + feet_apart, hip_height]), leg_length)
    return q_from_theta(np.array([theta1, theta2, torso_angle, theta4, theta5]))
