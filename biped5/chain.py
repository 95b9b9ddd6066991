"""Closed-form kinematics of a planar chain of parallel revolute joints, vectorised over
many states at once (the horizon kernel's outputs; ``Biped.kinematics`` on Pinocchio is
the reference the tests hold it to, to round-off: tests/test_chain.py).

Every joint of the chain turns about +y and every joint placement is a pure translation
in the x-z plane, so the absolute angle of link k is theta_k = q_1 + ... + q_k and a point
fixed on link k is p = sum_{j <= k} R(theta_j) r_j, with r_j constant vectors read from the
Pinocchio model and R(theta) (x, z) = (x cos + z sin, -x sin + z cos) the rotation about
+y. Velocities, accelerations and their partial derivatives follow by differentiating
R: R' r = (-x sin + z cos, -x cos - z sin), R'' = -R.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from .errors import ModelError
from .model import PLANE_ROWS

_FLIP = np.array([1.0, -1.0])  # R' r = (z, -x) from the rows (x, z) of R r, reversed


@dataclasses.dataclass(frozen=True)
class ChainPoints:
    """Positions, velocities and accelerations of P points at N states (walking plane).

    Attributes:
        position, velocity, acceleration: (N, P, 2) [m], [m/s], [m/s^2].
        position_dq: (N, P, 2, nv) [m/rad]; velocity_dq, velocity_dv: d velocity / d(q, v);
        acceleration_dq, acceleration_dv, acceleration_da: d acceleration / d(q, v, qdd).
        Derivatives are None unless asked for; accelerations are None without qdd.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None = None
    position_dq: np.ndarray | None = None
    velocity_dq: np.ndarray | None = None
    velocity_dv: np.ndarray | None = None
    acceleration_dq: np.ndarray | None = None
    acceleration_dv: np.ndarray | None = None
    acceleration_da: np.ndarray | None = None


class PlanarChain:
    """Named points of a planar RY chain (and its centre of mass, "com").

    Args:
        model: a fixed-base Pinocchio model whose joints are all revolute about +y, with
            translation-only placements in the x-z plane.
        frames: names of frames whose origins are wanted (e.g. "hip", "swing_ankle").
    """

    def __init__(self, model: pin.Model, frames: tuple[str, ...]) -> None:
        nv = model.nv
        for j in range(1, model.njoints):
            placement = model.jointPlacements[j]
            if (model.joints[j].shortname() != "JointModelRY" or not np.allclose(placement.rotation, np.eye(3))
                    or abs(placement.translation[1]) > 0):
                raise ModelError("PlanarChain needs revolute-y joints with x-z translations only")
        rows = list(PLANE_ROWS)
        steps = [model.jointPlacements[j].translation[rows] for j in range(1, model.njoints)]

        def coefficients(joint: int, offset: np.ndarray) -> np.ndarray:
            r = np.zeros((nv, 2))  # r_j for j = 1..nv (index j - 1)
            for j in range(1, joint):
                r[j - 1] += steps[j]  # joint j+1's origin in link j
            r[joint - 1] += offset
            return r

        self.names = tuple(frames) + ("com",)
        self.root = steps[0]  # first joint's origin in the world
        points = []
        for name in frames:
            frame = model.frames[model.getFrameId(name)]
            points.append(coefficients(frame.parentJoint, frame.placement.translation[rows]))
        mass = sum(model.inertias[j].mass for j in range(1, model.njoints))
        com = sum(model.inertias[j].mass * coefficients(j, model.inertias[j].lever[rows])
                  for j in range(1, model.njoints)) / mass
        points.append(com)
        self.total_mass = float(mass)
        self._r = np.array(points)  # (P, nv, 2)
        self._theta_from_q = np.tril(np.ones((nv, nv)))
        rx, rz = self._r[..., 0], self._r[..., 1]
        # (P, 2, 2, nv): [p, 0] * cos(theta) + [p, 1] * sin(theta) = rows x, z of R(theta_k) r_k of point p
        self._point_rows = np.stack((np.stack((rx, rz), 1), np.stack((rz, -rx), 1)), 1)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def point(self, index: int, q, v) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity (..., 2) [m], [m/s] (x, z) of point ``index`` at one state
        q, v (nv,) or a stack of them (..., nv): ``evaluate``'s sums for a single point,
        without its derivatives (the rollout's touchdown search asks for the swing ankle at
        every substep)."""
        theta, omega = np.add.accumulate(q, axis=-1), np.add.accumulate(v, axis=-1)  # q @ S.T as cumulative sums
        a, b = self._point_rows[index]
        Rr = a * np.cos(theta)[..., None, :] + b * np.sin(theta)[..., None, :]  # rows x, z of R(theta_k) r_k
        sum_links = np.add.reduce  # ndarray.sum's Python wrapper is a sizeable part of this call
        # R' r_k = (z, -x)
        return sum_links(Rr, -1) + self.root, sum_links(Rr[..., ::-1, :] * omega[..., None, :], -1) * _FLIP

    def evaluate(self, q, v, qdd=None, derivatives: bool = False) -> ChainPoints:
        """Points at N states: q, v (N, nv) [rad], [rad/s]; qdd (N, nv) [rad/s^2] or None."""
        S = self._theta_from_q
        theta, omega = np.asarray(q) @ S.T, np.asarray(v) @ S.T  # (N, nv)
        a, b = self._point_rows[:, 0], self._point_rows[:, 1]  # (P, 2, nv)
        Rr = a * np.cos(theta)[:, None, None] + b * np.sin(theta)[:, None, None]  # (N, P, 2, nv): R(theta_k) r_k
        dRr = Rr[:, :, ::-1] * _FLIP[:, None]  # R'(theta_k) r_k = (z, -x)
        w = omega[:, None, None]
        position = Rr.sum(axis=3) + self.root
        velocity = (dRr * w).sum(axis=3)
        acceleration = None
        if qdd is not None:
            alpha, w2 = (np.asarray(qdd) @ S.T)[:, None, None], w**2
            acceleration = (dRr * alpha - Rr * w2).sum(axis=3)
        if not derivatives:
            return ChainPoints(position, velocity, acceleration)
        # per q_j = sum over theta_k, k >= j: d_theta @ S. d velocity / dv = d position / dq
        # (velocity = J v), as is d acceleration / d qdd, and d acceleration / dv = 2 d velocity / dq
        position_dq, velocity_dq = dRr @ S, (-Rr * w) @ S
        out = dict(position_dq=position_dq, velocity_dq=velocity_dq, velocity_dv=position_dq)
        if qdd is not None:
            out.update(acceleration_dq=(-Rr * alpha - dRr * w2) @ S, acceleration_dv=2 * velocity_dq,
                       acceleration_da=position_dq)
        return ChainPoints(position, velocity, acceleration, **out)
