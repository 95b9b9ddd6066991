"""biped5.dynamics: analytical derivatives vs finite differences, DSP reaction forces vs the
momentum balance of the independent reference model, impact map properties, and the
generic single-support functions on example-robot-data's double pendulum."""

from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lagrangian_reference as ref  # noqa: E402
from lagrangian_reference import central_fd  # noqa: E402

from biped5 import dynamics  # noqa: E402
from biped5 import model as bm  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def biped():
    return bm.load_model()




def assert_close_relative(analytic, fd, rtol=1e-6):
    """Agreement relative to the matrix's scale (entries near zero are not divided by)."""
    scale = max(np.max(np.abs(fd)), 1e-12)
    np.testing.assert_allclose(analytic, fd, rtol=rtol, atol=rtol * scale)


def ssp_states(seed, n=6):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1.0, 1.0, 5), rng.normal(0, 1.5, 5), rng.normal(0, 100, 5)) for _ in range(n)]


def dsp_states(biped, seed, n=6, on_manifold=True):
    """Walking-like DSP states: a posture near the paper's, velocity tangent to the
    constraint (the rear ankle at rest) and the anchor at the rear ankle (optionally off)."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        q = bm.double_support_posture(rng.uniform(-0.2, 0.0), rng.uniform(0.66, 0.74),
                                      rng.uniform(0.2, 0.4), rng.uniform(-0.05, 0.05))
        v = rng.normal(0, 1.0, 5)
        kin = biped.kinematics(q, v)
        J = kin.swing_ankle_jacobian
        anchor = kin.swing_ankle.copy()
        if on_manifold:
            v = v - np.linalg.pinv(J) @ (J @ v)
        else:
            anchor = anchor + rng.normal(0, 1e-3, 2)
        states.append((q, v, rng.normal(0, 100, 5), anchor))
    return states


# ------------------------------------------------------------------ SSP
def test_free_acceleration_matches_reference(biped):
    for q, v, tau in ssp_states(0):
        qdd = dynamics.free_acceleration(biped.model, biped.data, q, v, tau)
        np.testing.assert_allclose(qdd, ref.free_acceleration_q(q, v, tau), rtol=1e-9, atol=1e-9)
        D = dynamics.mass_matrix(biped.model, biped.data, q)
        h = dynamics.bias_forces(biped.model, biped.data, q, v)
        np.testing.assert_allclose(D @ qdd + h, tau, atol=1e-9)


def test_free_acceleration_derivatives_match_fd(biped):
    model, data = biped.model, biped.data
    for q, v, tau in ssp_states(1):
        qdd, dq, dv, dtau = dynamics.free_acceleration_derivatives(model, data, q, v, tau)
        np.testing.assert_allclose(qdd, dynamics.free_acceleration(model, data, q, v, tau), atol=1e-10)
        fd_q = central_fd(lambda x: dynamics.free_acceleration(model, data, x, v, tau), q, 1e-6)
        fd_v = central_fd(lambda x: dynamics.free_acceleration(model, data, q, x, tau), v, 1e-6)
        fd_tau = central_fd(lambda x: dynamics.free_acceleration(model, data, q, v, x), tau, 1e-3)
        assert_close_relative(dq, fd_q)
        assert_close_relative(dv, fd_v)
        assert_close_relative(dtau, fd_tau)
        np.testing.assert_allclose(dtau, np.linalg.inv(ref.mass_matrix_q(q)), rtol=1e-9, atol=1e-12)


def test_ssp_momentum_balance(biped):
    """Single support: d/dt L_ankle = T1 + m g x_com; m a_com = F_stance + m g."""
    for q, v, tau in ssp_states(2):
        qdd = dynamics.free_acceleration(biped.model, biped.data, q, v, tau)
        rate = ref.angular_momentum_rate(q, v, qdd)
        moment = tau[0] + ref.TOTAL_MASS * G * ref.com(q)[0]
        assert rate == pytest.approx(moment, abs=1e-8 * (1 + abs(moment)))
        force, _ = dynamics.stance_foot_reaction(biped, q, v, qdd, tau[0])
        np.testing.assert_allclose(ref.TOTAL_MASS * ref.com_acceleration(q, v, qdd),
                                   force + ref.TOTAL_MASS * np.array([0, -G]), atol=1e-8)


def test_reference_angular_momentum_rate_is_its_time_derivative():
    """Guard on the reference itself: the analytic rate equals a central difference of
    L(q, v) along the motion (q' = v, v' = qdd)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, qdd = rng.uniform(-1, 1, 5), rng.normal(0, 1, 5), rng.normal(0, 5, 5)
        eps = 1e-5
        fd = (ref.angular_momentum(q + eps * v, v + eps * qdd)
              - ref.angular_momentum(q - eps * v, v - eps * qdd)) / (2 * eps)
        assert ref.angular_momentum_rate(q, v, qdd) == pytest.approx(fd, rel=1e-7, abs=1e-7)


# ------------------------------------------------------------------ DSP
def test_constrained_acceleration_kkt_consistency(biped):
    for q, v, tau, anchor in dsp_states(biped, 4, on_manifold=False):
        baumgarte = dynamics.Baumgarte()
        sol = dynamics.constrained_acceleration(biped, q, v, tau, anchor, baumgarte)
        D = ref.mass_matrix_q(q)
        h = ref.bias_q(q, v)
        J = ref.point_jacobian_q("swing_ankle", q)
        np.testing.assert_allclose(D @ sol.qdd + h, tau + J.T @ sol.rear_force, atol=1e-8)
        # the rear ankle's acceleration follows the Baumgarte law
        phi = ref.point("swing_ankle", q) - anchor
        tip_acc = J @ sol.qdd + ref.point_drift_q("swing_ankle", q, v)
        np.testing.assert_allclose(tip_acc, -2 * baumgarte.alpha * J @ v - baumgarte.beta**2 * phi, atol=1e-9)


def test_constrained_acceleration_on_manifold_holds_the_foot(biped):
    for q, v, tau, anchor in dsp_states(biped, 5):
        sol = dynamics.constrained_acceleration(biped, q, v, tau, anchor)
        tip_acc = (ref.point_jacobian_q("swing_ankle", q) @ sol.qdd
                   + ref.point_drift_q("swing_ankle", q, v))
        np.testing.assert_allclose(tip_acc, 0, atol=1e-9)


def test_constrained_acceleration_derivatives_match_fd(biped):
    for q, v, tau, anchor in dsp_states(biped, 6, on_manifold=False):
        sol = dynamics.constrained_acceleration(biped, q, v, tau, anchor, derivatives=True)
        plain = dynamics.constrained_acceleration(biped, q, v, tau, anchor)
        np.testing.assert_allclose(sol.qdd, plain.qdd, atol=1e-10)
        np.testing.assert_allclose(sol.rear_force, plain.rear_force, atol=1e-8)
        dq, dv, dtau = sol.derivatives

        def qdd(q_, v_, tau_):
            return dynamics.constrained_acceleration(biped, q_, v_, tau_, anchor).qdd

        assert_close_relative(dq, central_fd(lambda x: qdd(x, v, tau), q, 1e-6))
        assert_close_relative(dv, central_fd(lambda x: qdd(q, x, tau), v, 1e-6))
        assert_close_relative(dtau, central_fd(lambda x: qdd(q, v, x), tau, 1e-3))

        def lam(q_, v_, tau_):
            return dynamics.constrained_acceleration(biped, q_, v_, tau_, anchor).rear_force

        assert sol.rear_force_derivatives is not None and plain.rear_force_derivatives is None
        lq, lv, ltau = sol.rear_force_derivatives
        assert_close_relative(lq, central_fd(lambda x: lam(x, v, tau), q, 1e-6))
        assert_close_relative(lv, central_fd(lambda x: lam(q, x, tau), v, 1e-6))
        assert_close_relative(ltau, central_fd(lambda x: lam(q, v, x), tau, 1e-3))


def test_dsp_momentum_balance(biped):
    """Double support, independent check of lambda with the reference model:
    d/dt L_ankle = T1 + m g x_com + (y_e lambda_x - x_e lambda_z), and
    m a_com = F_stance + lambda + m g."""
    for q, v, tau, anchor in dsp_states(biped, 7):
        sol = dynamics.constrained_acceleration(biped, q, v, tau, anchor)
        lam = sol.rear_force
        tip = ref.point("swing_ankle", q)
        rate = ref.angular_momentum_rate(q, v, sol.qdd)
        moment = tau[0] + ref.TOTAL_MASS * G * ref.com(q)[0] + (tip[1] * lam[0] - tip[0] * lam[1])
        assert rate == pytest.approx(moment, abs=1e-8 * (1 + abs(moment)))
        force, cop = dynamics.stance_foot_reaction(biped, q, v, sol.qdd, tau[0], lam)
        np.testing.assert_allclose(ref.TOTAL_MASS * ref.com_acceleration(q, v, sol.qdd),
                                   force + lam + ref.TOTAL_MASS * np.array([0, -G]), atol=1e-8)
        # massless foot: the ground's moment about the ankle balances the actuator's
        assert cop * force[1] == pytest.approx(-tau[0], abs=1e-9)


def test_dsp_static_posture_carries_the_weight(biped):
    """At rest with gravity-compensating torques the two feet together carry m g."""
    q = bm.double_support_posture(-0.15, 0.70, 0.3)
    anchor = biped.kinematics(q, np.zeros(5)).swing_ankle
    rng = np.random.default_rng(8)
    J = ref.point_jacobian_q("swing_ankle", q)
    for _ in range(3):
        lam_wanted = np.array([rng.normal(0, 50), rng.uniform(0, 400)])
        tau = ref.gravity_q(q) - J.T @ lam_wanted  # the rear foot pushes with lam_wanted
        sol = dynamics.constrained_acceleration(biped, q, np.zeros(5), tau, anchor)
        np.testing.assert_allclose(sol.qdd, 0, atol=1e-9)
        np.testing.assert_allclose(sol.rear_force, lam_wanted, atol=1e-7)
        force, _ = dynamics.stance_foot_reaction(biped, q, np.zeros(5), sol.qdd, tau[0], sol.rear_force)
        np.testing.assert_allclose(force + sol.rear_force, (0, ref.TOTAL_MASS * G), atol=1e-7)


# ------------------------------------------------------------------ impact
def impact_states(biped, seed, n=8):
    """Just before a strike: a DSP-like posture, the swing ankle moving down."""
    rng = np.random.default_rng(seed)
    states = []
    while len(states) < n:
        q = bm.double_support_posture(rng.uniform(0.0, 0.2), rng.uniform(0.66, 0.74),
                                      -rng.uniform(0.25, 0.45), rng.uniform(-0.05, 0.05))
        v = rng.normal(0, 1.5, 5)
        if biped.kinematics(q, v).swing_ankle_velocity[1] < -0.05:
            states.append((q, v))
    return states


def test_impact_map(biped):
    for q, v in impact_states(biped, 9):
        v_plus, impulse = dynamics.impact_velocity(biped, q, v)
        J = ref.point_jacobian_q("swing_ankle", q)
        D = ref.mass_matrix_q(q)
        np.testing.assert_allclose(J @ v_plus, 0, atol=1e-12)
        kinetic_minus, kinetic_plus = ref.kinetic_energy(q, v), ref.kinetic_energy(q, v_plus)
        assert kinetic_plus <= kinetic_minus
        jump = v_plus - v
        # the jump is generated by the foot impulse: D dv = J^T P, i.e. dv in range(D^-1 J^T)
        np.testing.assert_allclose(D @ jump, J.T @ impulse, atol=1e-9)
        basis = np.linalg.solve(D, J.T)
        coefficients, *_ = np.linalg.lstsq(basis, jump, rcond=None)
        np.testing.assert_allclose(basis @ coefficients, jump, atol=1e-12)
        # plastic impact (Carnot): the energy lost is the kinetic energy of the jump
        assert kinetic_minus - kinetic_plus == pytest.approx(0.5 * jump @ D @ jump, rel=1e-9, abs=1e-12)
        # the ground pushes the descending foot up
        assert impulse[1] > 0
        # the stance pin's impulse has no moment about the stance ankle: the change of
        # L_ankle is the moment of the foot impulse
        tip = ref.point("swing_ankle", q)
        delta_l = ref.angular_momentum(q, v_plus) - ref.angular_momentum(q, v)
        assert delta_l == pytest.approx(tip[1] * impulse[0] - tip[0] * impulse[1], abs=1e-9)


def test_impact_on_resting_foot_changes_nothing(biped):
    for q, v in impact_states(biped, 10, 3):
        J = ref.point_jacobian_q("swing_ankle", q)
        v_rest = v - np.linalg.pinv(J) @ (J @ v)
        v_plus, impulse = dynamics.impact_velocity(biped, q, v_rest)
        np.testing.assert_allclose(v_plus, v_rest, atol=1e-12)
        np.testing.assert_allclose(impulse, 0, atol=1e-10)


# ------------------------------------------------------------------ double pendulum
@pytest.fixture(scope="module")
def pendulum():
    files = importlib.metadata.files("example-robot-data")
    path = next(f for f in files if str(f).endswith("double_pendulum_description/urdf/double_pendulum.urdf"))
    model = pin.buildModelFromUrdf(str(path.locate()))
    return model, model.createData()


def pendulum_energy(model, data, q, v):
    return pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)


def rk4_energy_drift(model, data, q, v, h, duration):
    tau = np.zeros(model.nv)

    def acc(q_, v_):
        return dynamics.free_acceleration(model, data, q_, v_, tau)

    e0 = pendulum_energy(model, data, q, v)
    drift = 0.0
    for _ in range(round(duration / h)):
        k1q, k1v = v, acc(q, v)
        k2q = v + 0.5 * h * k1v
        k2v = acc(q + 0.5 * h * k1q, k2q)
        k3q = v + 0.5 * h * k2v
        k3v = acc(q + 0.5 * h * k2q, k3q)
        k4q = v + h * k3v
        k4v = acc(q + h * k3q, k4q)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        drift = max(drift, abs(pendulum_energy(model, data, q, v) - e0))
    return drift, e0


def test_pendulum_conserves_energy_under_rk4(pendulum):
    model, data = pendulum
    assert model.nv == 2
    q0, v0 = np.array([1.0, -0.5]), np.zeros(2)
    drift_coarse, e0 = rk4_energy_drift(model, data, q0, v0, 2e-3, 2.0)
    drift_fine, _ = rk4_energy_drift(model, data, q0, v0, 1e-3, 2.0)
    assert drift_fine < 1e-5 * abs(e0)
    assert 10 < drift_coarse / drift_fine < 22  # 4th order: halving h divides by ~16


def test_pendulum_generic_functions(pendulum):
    model, data = pendulum
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, v, tau = rng.uniform(-2, 2, 2), rng.normal(0, 2, 2), rng.normal(0, 0.1, 2)
        D = dynamics.mass_matrix(model, data, q)
        np.testing.assert_array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0
        h = dynamics.bias_forces(model, data, q, v)
        qdd = dynamics.free_acceleration(model, data, q, v, tau)
        np.testing.assert_allclose(D @ qdd + h, tau, atol=1e-12)
        # gravity is the gradient of the potential energy
        gravity = dynamics.bias_forces(model, data, q, np.zeros(2))
        fd = central_fd(lambda x: np.array([pin.computePotentialEnergy(model, data, x)]), q, 1e-6)[0]
        np.testing.assert_allclose(gravity, fd, rtol=1e-7, atol=1e-10)
        qdd2, dq, dv, dtau = dynamics.free_acceleration_derivatives(model, data, q, v, tau)
        np.testing.assert_allclose(qdd2, qdd, atol=1e-10)
        assert_close_relative(dq, central_fd(lambda x: dynamics.free_acceleration(model, data, x, v, tau), q, 1e-6))
        assert_close_relative(dv, central_fd(lambda x: dynamics.free_acceleration(model, data, q, x, tau), v, 1e-6))
        assert_close_relative(dtau, central_fd(lambda x: dynamics.free_acceleration(model, data, q, v, x), tau, 1e-4))
        np.testing.assert_allclose(dtau, np.linalg.inv(D), rtol=1e-9)


def test_constraint_dynamics_equals_the_kkt_reference(biped):
    """The fast path (Pinocchio's constraintDynamics and its derivatives) against the numpy
    KKT reference, on and off the constraint manifold, for two Baumgarte settings."""
    for baumgarte in (dynamics.Baumgarte(), dynamics.Baumgarte(5.0, 30.0)):
        for q, v, tau, anchor in dsp_states(biped, 8, on_manifold=False):
            fast = dynamics.constrained_acceleration(biped, q, v, tau, anchor, baumgarte, derivatives=True)
            slow = dynamics.constrained_acceleration_kkt(biped, q, v, tau, anchor, baumgarte, derivatives=True)
            np.testing.assert_allclose(fast.qdd, slow.qdd, rtol=0, atol=1e-10)
            np.testing.assert_allclose(fast.rear_force, slow.rear_force, rtol=0, atol=1e-8)
            for a, b in zip(fast.derivatives + fast.rear_force_derivatives,
                            slow.derivatives + slow.rear_force_derivatives):
                assert_close_relative(a, b, rtol=1e-9)


def test_ground_reaction_is_the_momentum_balance_and_its_derivatives_match_fd(biped):
    for q, v, tau, anchor in dsp_states(biped, 9, on_manifold=False):
        sol = dynamics.constrained_acceleration(biped, q, v, tau, anchor)
        force, partials = dynamics.ground_reaction(biped, q, v, sol.qdd, derivatives=True)
        np.testing.assert_allclose(force, ref.TOTAL_MASS * (ref.com_acceleration(q, v, sol.qdd) + [0, G]), atol=1e-8)
        stance, _ = dynamics.stance_foot_reaction(biped, q, v, sol.qdd, tau[0], sol.rear_force)
        np.testing.assert_allclose(force - sol.rear_force, stance, atol=1e-9)
        dq, dv, da = partials

        def f(q_, v_, a_):
            return dynamics.ground_reaction(biped, q_, v_, a_)[0]

        assert_close_relative(dq, central_fd(lambda x: f(x, v, sol.qdd), q, 1e-6))
        assert_close_relative(dv, central_fd(lambda x: f(q, x, sol.qdd), v, 1e-6))
        assert_close_relative(da, central_fd(lambda x: f(q, v, x), sol.qdd, 1e-3))


def test_impact_impulse_maps_equal_the_impact(biped):
    """P_land = L v_e and P_rear = R v_e (the NMPC's landing rows) against eq. (5) and the
    momentum balance over the impact computed from the post-impact velocity."""
    for q, v, _ in ssp_states(21):
        landing, rear = dynamics.impact_impulse_maps(biped, q)
        v_plus, impulse = dynamics.impact_velocity(biped, q, v)
        tip_velocity = biped.kinematics(q, v).swing_ankle_velocity
        np.testing.assert_allclose(landing @ tip_velocity, impulse, rtol=1e-9, atol=1e-9)
        momentum_jump = ref.TOTAL_MASS * (ref.com_jacobian_q(q) @ (v_plus - v))
        np.testing.assert_allclose(rear @ tip_velocity, momentum_jump - impulse, rtol=1e-9, atol=1e-9)


def test_impact_map_equals_eq5_and_its_derivatives_match_fd(biped):
    for q, v, _ in ssp_states(31):
        out = dynamics.impact_map(biped, q, v, derivatives=True)
        v_plus, impulse = dynamics.impact_velocity(biped, q, v)
        np.testing.assert_allclose(out.v_plus, v_plus, atol=1e-9)
        np.testing.assert_allclose(out.impulse, impulse, atol=1e-8)
        assert_close_relative(out.v_plus_dq, central_fd(lambda x: dynamics.impact_velocity(biped, x, v)[0], q, 1e-6))
        assert_close_relative(out.v_plus_dv, central_fd(lambda x: dynamics.impact_velocity(biped, q, x)[0], v, 1e-6))
        assert_close_relative(out.impulse_dq, central_fd(lambda x: dynamics.impact_velocity(biped, x, v)[1], q, 1e-6))
        assert_close_relative(out.impulse_dv, central_fd(lambda x: dynamics.impact_velocity(biped, q, x)[1], v, 1e-6))
