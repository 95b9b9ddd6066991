"""Independent Lagrangian model of the 5-link biped, from SPEC section 1 alone (no Pinocchio).

Every point of the chain is a sum of constants times e(theta_j) = (sin theta_j, cos theta_j)
over the absolute link angles theta (SPEC section 1), so a point is described by a row of
five coefficients ``c``: p(theta) = (c . sin theta, c . cos theta), relative to the stance
ankle, in the walking plane (x forward, second component the height).

With the link CoMs written that way, the Lagrangian in absolute angles is

    T = 1/2 thetad^T D_theta thetad,   D_theta = sum_i m_i Jc_i^T Jc_i + diag(I_i),
    D_theta[j, k] = M_jk cos(theta_j - theta_k) + delta_jk I_j,  M_jk = sum_i m_i c_ij c_ik,
    V = g sum_i m_i y_i,

whose Euler-Lagrange equations are D_theta thetadd + h_theta = tau_theta with

    h_theta[j] = sum_k M_jk sin(theta_j - theta_k) thetad_k^2 + dV/dtheta_j.

Pinocchio's joint coordinates are q with theta = S q (S lower-triangular ones), hence
D_q = S^T D_theta S, h_q = S^T h_theta and tau_theta = S^-T tau_q.

Units: m, kg, s, rad; angular momentum [kg m^2/s] about the URDF's +y axis (the sense in
which a positive theta leans a link forward).
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81
LENGTHS = np.array([0.41, 0.41, 0.50, 0.41, 0.41])  # l_i [m]
MASSES = np.array([5.93, 10.9, 48.0, 10.9, 5.93])  # m_i [kg]
INERTIAS = np.array([0.69, 1.31, 18.99, 1.31, 0.69])  # I_i about the CoM [kg m^2]
COM_OFFSETS = np.array([0.258, 0.258, 0.391, 0.258, 0.258])  # d_i from the lower joint [m]
TOTAL_MASS = float(MASSES.sum())

S = np.tril(np.ones((5, 5)))  # theta = S q

l1, l2, l3, l4, l5 = LENGTHS
d1, d2, d3, d4, d5 = COM_OFFSETS

#: Coefficient rows of the chain points (log.POINT_NAMES order).
POINTS = {
    "stance_ankle": np.zeros(5),
    "stance_knee": np.array([l1, 0, 0, 0, 0]),
    "hip": np.array([l1, l2, 0, 0, 0]),
    "torso_top": np.array([l1, l2, l3, 0, 0]),
    "swing_knee": np.array([l1, l2, 0, -l4, 0]),
    "swing_ankle": np.array([l1, l2, 0, -l4, -l5]),
}
POINT_ORDER = ("stance_ankle", "stance_knee", "hip", "torso_top", "swing_knee", "swing_ankle")

#: Coefficient rows of the link CoMs: ankle1 + d1 e1, knee1 + d2 e2, hip + d3 e3,
#: knee2 + d4 e4 (= hip - (l4 - d4) e4), tip + d5 e5 (= knee2 - (l5 - d5) e5).
COMS = np.array([
    [d1, 0, 0, 0, 0],
    [l1, d2, 0, 0, 0],
    [l1, l2, d3, 0, 0],
    [l1, l2, 0, -(l4 - d4), 0],
    [l1, l2, 0, -l4, -(l5 - d5)],
])

#: M_jk = sum_i m_i c_ij c_ik.
MASS_COUPLING = COMS.T @ np.diag(MASSES) @ COMS


# ------------------------------------------------------------------ angle conversions
def theta_of(q):
    return S @ np.asarray(q, float)


def q_of(theta):
    return np.linalg.solve(S, np.asarray(theta, float))


# ------------------------------------------------------------------ point kinematics
def position(c, theta):
    """(x, height) [m] of the point with coefficients c."""
    return np.array([c @ np.sin(theta), c @ np.cos(theta)])


def jacobian_theta(c, theta):
    """d position / d theta (2, 5)."""
    return np.vstack((c * np.cos(theta), -c * np.sin(theta)))


def drift_theta(c, theta, thetad):
    """d/dt(J) thetad (2,): the acceleration at zero thetadd [m/s^2]."""
    return np.array([-(c * np.sin(theta)) @ thetad**2, -(c * np.cos(theta)) @ thetad**2])


def point(name, q):
    return position(POINTS[name], theta_of(q))


def point_jacobian_q(name, q):
    return jacobian_theta(POINTS[name], theta_of(q)) @ S


def point_drift_q(name, q, v):
    return drift_theta(POINTS[name], theta_of(q), theta_of(v))


def all_points(q):
    """(6, 2) chain points in log.POINT_NAMES order, relative to the stance ankle."""
    return np.array([point(name, q) for name in POINT_ORDER])


def link_coms(q):
    theta = theta_of(q)
    return np.array([position(c, theta) for c in COMS])


def com(q):
    return MASSES @ link_coms(q) / TOTAL_MASS


def com_jacobian_q(q):
    theta = theta_of(q)
    return sum(m * jacobian_theta(c, theta) for m, c in zip(MASSES, COMS)) @ S / TOTAL_MASS


def com_acceleration(q, v, qdd):
    theta, thetad, thetadd = theta_of(q), theta_of(v), theta_of(qdd)
    total = sum(m * (jacobian_theta(c, theta) @ thetadd + drift_theta(c, theta, thetad))
                for m, c in zip(MASSES, COMS))
    return total / TOTAL_MASS


# ------------------------------------------------------------------ dynamics
def mass_matrix_theta(theta):
    D = np.diag(INERTIAS).astype(float)
    for m, c in zip(MASSES, COMS):
        J = jacobian_theta(c, theta)
        D += m * J.T @ J
    return D


def gravity_theta(theta):
    """dV/dtheta, V = g sum m_i y_i."""
    return -GRAVITY * (MASSES @ COMS) * np.sin(theta)


def gravity_stiffness_theta(theta):
    """d^2 V / dtheta^2 (diagonal)."""
    return np.diag(-GRAVITY * (MASSES @ COMS) * np.cos(theta))


def velocity_terms_theta(theta, thetad):
    """sum_k M_jk sin(theta_j - theta_k) thetad_k^2 (Coriolis and centrifugal)."""
    return (MASS_COUPLING * np.sin(np.subtract.outer(theta, theta))) @ thetad**2


def mass_matrix_q(q):
    return S.T @ mass_matrix_theta(theta_of(q)) @ S


def gravity_q(q):
    return S.T @ gravity_theta(theta_of(q))


def gravity_stiffness_q(q):
    return S.T @ gravity_stiffness_theta(theta_of(q)) @ S


def bias_q(q, v):
    theta, thetad = theta_of(q), theta_of(v)
    return S.T @ (velocity_terms_theta(theta, thetad) + gravity_theta(theta))


def free_acceleration_q(q, v, tau):
    return np.linalg.solve(mass_matrix_q(q), np.asarray(tau, float) - bias_q(q, v))


def kinetic_energy(q, v):
    thetad = theta_of(v)
    return 0.5 * thetad @ mass_matrix_theta(theta_of(q)) @ thetad


def potential_energy(q):
    return GRAVITY * MASSES @ link_coms(q)[:, 1]


def angular_momentum(q, v):
    """About the stance ankle, along +y: sum m_i (y_i xd_i - x_i yd_i) + I_i thetad_i."""
    theta, thetad = theta_of(q), theta_of(v)
    total = INERTIAS @ thetad
    for m, c in zip(MASSES, COMS):
        p = position(c, theta)
        pd = jacobian_theta(c, theta) @ thetad
        total += m * (p[1] * pd[0] - p[0] * pd[1])
    return float(total)


def angular_momentum_rate(q, v, qdd):
    """d/dt angular_momentum = sum m_i (y_i xdd_i - x_i ydd_i) + I_i thetadd_i (the
    velocity cross terms cancel for a fixed reference point)."""
    theta, thetad, thetadd = theta_of(q), theta_of(v), theta_of(qdd)
    total = INERTIAS @ thetadd
    for m, c in zip(MASSES, COMS):
        p = position(c, theta)
        a = jacobian_theta(c, theta) @ thetadd + drift_theta(c, theta, thetad)
        total += m * (p[1] * a[0] - p[0] * a[1])
    return float(total)


def central_fd(fun, x, eps=1e-6):
    """d fun / dx by central differences, columns per component of x (test helper)."""
    columns = []
    for k in range(len(x)):
        step = np.zeros(len(x))
        step[k] = eps
        columns.append((np.asarray(fun(x + step)) - np.asarray(fun(x - step))) / (2 * eps))
    return np.stack(columns, axis=-1)
